"""Lerobot side of the real-lerobot check: load what demosift wrote with lerobot 0.4.4 itself.

Run by ``scripts/check_lerobot.sh`` with the Python of the venv built by
``shared/checks/lerobot-venv`` (``HF_HUB_OFFLINE=1``):

    check_lerobot_verify.py convert WORK SRC   lerobot writes a video dataset from image fixture SRC
    check_lerobot_verify.py verify WORK        checks every dataset listed in WORK/datasets.json

For each dataset: ``LeRobotDataset`` loads it; every item's action, state, timestamp, frame and
episode index equal demosift's arrays (images: equal for copied video, close otherwise); the
episode bounds are demosift's; ``delta_timestamps`` windows equal demosift's windows, pads
included, and never show frames that were not consecutive in the original; the DataLoader
batches; ``delete_episodes`` (episode 0), ``split_dataset`` (two halves by episode),
``merge_datasets`` (the halves merged back) and ``convert_image_to_video_dataset`` (image
datasets) run and their results load with the right values; ``modify_tasks`` runs in place on a
copy. Writes WORK/results.json.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import sys
import traceback
from pathlib import Path

import numpy as np

logging.disable(logging.WARNING)


def _dataset(root: Path, **kwargs):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(f"local/{root.name}", root=root, **kwargs)


def convert(work: Path, source: Path) -> None:
    """A video dataset written by lerobot: its own conversion of an image dataset."""
    from lerobot.datasets.dataset_tools import convert_image_to_video_dataset

    out = work / "lerobot_video"
    shutil.rmtree(out, ignore_errors=True)
    convert_image_to_video_dataset(_dataset(source), out, num_workers=1)
    print(out)


def _item_arrays(ds, key: str) -> np.ndarray:
    return np.stack([np.asarray(ds[i][key]) for i in range(len(ds))])


def check(work: Path, name: str) -> dict:
    import torch
    from lerobot.datasets.dataset_tools import (
        convert_image_to_video_dataset,
        delete_episodes,
        modify_tasks,
    )

    root = work / name
    exp = dict(np.load(work / f"{name}.expected.npz"))
    row: dict = {"dataset": name}
    ds = _dataset(root)
    row["loads"] = len(ds) == len(exp["actions"])
    fps = ds.meta.fps
    row["fps"] = fps
    items = [ds[i] for i in range(len(ds))]
    actions = np.stack([np.asarray(it["action"]) for it in items])
    values = bool(np.array_equal(actions, exp["actions"]))
    if "state" in exp:
        state = np.stack([np.asarray(it["observation.state"]) for it in items])
        values &= bool(np.array_equal(state, exp["state"]))
    ends = np.asarray(exp["episode_ends"])
    starts = np.r_[0, ends[:-1]]
    episode = np.repeat(np.arange(len(ends)), ends - starts)
    frame = np.arange(len(actions)) - starts[episode]
    got_ep = np.array([int(it["episode_index"]) for it in items])
    got_frame = np.array([int(it["frame_index"]) for it in items])
    got_t = np.array([float(it["timestamp"]) for it in items])
    row["values"] = values
    row["timestamps"] = bool(np.allclose(got_t, frame / fps, atol=1e-4))
    bounds = [
        (
            int(ds.meta.episodes[e]["dataset_from_index"]),
            int(ds.meta.episodes[e]["dataset_to_index"]),
        )
        for e in range(ds.meta.total_episodes)
    ]
    row["episode_bounds"] = bool(
        np.array_equal(got_ep, episode)
        and np.array_equal(got_frame, frame)
        and bounds == list(zip(starts.tolist(), ends.tolist()))
    )
    images = [k for k in exp if k.startswith("image:")]
    for key in images:
        feature = "observation." + key.split(":", 1)[1]
        got = np.stack([(np.asarray(it[feature]) * 255).round() for it in items])
        got = got.transpose(0, 2, 3, 1).astype(int)
        error = np.abs(got - exp[key].astype(int)).mean()
        row["image_error"] = round(float(error), 3)  # lerobot's pixels vs demosift's, 0-255
    if "cv_error" in exp:
        cv = np.array([float(it["cv_error"]) for it in items])
        valid = np.array([bool(it["cv_error.valid"]) for it in items])
        row["nan_masked"] = bool(
            np.array_equal(valid, ~np.isnan(exp["cv_error"]))
            and np.allclose(cv[valid], exp["cv_error"][valid])
            and not np.isnan(cv).any()
        )
    # delta_timestamps windows: equal to demosift's, and never across a gap
    deltas = [d / fps for d in range(-3, 7)]
    windowed = _dataset(root, delta_timestamps={"action": deltas, "demosift.frame_id": deltas})
    rows, pad = exp["window_rows"], exp["window_pad"]
    same, crossing = True, 0
    # the sources' frame ids are their flat rows (arange), so frames consecutive in the
    # original have consecutive ids within one original episode
    original_episode = dict(zip(exp["frame_ids"].tolist(), exp["original_episode"].tolist()))
    for i in range(len(windowed)):
        it = windowed[i]
        same &= bool(np.array_equal(np.asarray(it["action"]), exp["actions"][rows[i]]))
        same &= bool(np.array_equal(np.asarray(it["action_is_pad"]), pad[i]))
        ids = np.asarray(it["demosift.frame_id"])[~pad[i]].astype(np.int64)
        episodes = {original_episode[int(j)] for j in ids}
        if np.any(np.diff(ids) != 1) or len(episodes) != 1:
            crossing += 1
    row["windows"] = same
    row["windows_across_gaps"] = crossing
    loader = torch.utils.data.DataLoader(ds, batch_size=16, shuffle=True, num_workers=0)
    batch = next(iter(loader))
    row["dataloader"] = tuple(batch["action"].shape) == (min(16, len(ds)), actions.shape[1])
    # lerobot's tools
    edited = work / "edited"
    edited.mkdir(exist_ok=True)
    try:
        out = edited / f"{name}-deleted"
        shutil.rmtree(out, ignore_errors=True)
        deleted = delete_episodes(ds, [0], output_dir=out, repo_id=f"local/{name}-deleted")
        keep = slice(int(ends[0]), None)
        got = np.stack([np.asarray(deleted[i]["action"]) for i in range(len(deleted))])
        row["delete_episodes"] = bool(np.array_equal(got, exp["actions"][keep]))
    except Exception as exc:  # report, do not stop: the table says what failed
        row["delete_episodes"] = f"{type(exc).__name__}: {exc}"[:160]
    try:  # split in two halves by episode, then merged back: the original, in order
        from lerobot.datasets.dataset_tools import merge_datasets, split_dataset

        half = max(1, len(ends) // 2)
        splits = {"first": list(range(half)), "second": list(range(half, len(ends)))}
        out = edited / f"{name}-split"
        shutil.rmtree(out, ignore_errors=True)
        parts = split_dataset(ds, splits, output_dir=out)
        cut = int(ends[half - 1])
        ok = True
        for part, rows in (("first", slice(0, cut)), ("second", slice(cut, None))):
            got = _item_arrays(parts[part], "action")
            ok &= bool(np.array_equal(got, exp["actions"][rows]))
        row["split_dataset"] = ok
        merged_dir = edited / f"{name}-merged"
        shutil.rmtree(merged_dir, ignore_errors=True)
        merged = merge_datasets(
            [parts["first"], parts["second"]], f"local/{name}-merged", output_dir=merged_dir
        )
        merged = _dataset(merged_dir)
        got_ep = np.array([int(merged[i]["episode_index"]) for i in range(len(merged))])
        row["merge_datasets"] = bool(
            np.array_equal(_item_arrays(merged, "action"), exp["actions"])
            and np.array_equal(got_ep, episode)
        )
    except Exception as exc:
        row.setdefault("split_dataset", f"{type(exc).__name__}: {exc}"[:160])
        row["merge_datasets"] = f"{type(exc).__name__}: {exc}"[:160]
    if ds.meta.image_keys:
        try:
            out = edited / f"{name}-video"
            shutil.rmtree(out, ignore_errors=True)
            video = convert_image_to_video_dataset(
                ds, out, repo_id=f"local/{name}-video", num_workers=1
            )
            video = _dataset(out)
            key = ds.meta.image_keys[0]
            got = np.stack([np.asarray(video[i][key]) for i in range(len(video))])
            ref = np.stack([np.asarray(it[key]) for it in items])
            error = float(np.abs(got - ref).mean() * 255)
            row["video_conversion"] = f"ok, {len(video)} frames, error {error:.2f}/255"
        except Exception as exc:
            row["video_conversion"] = f"{type(exc).__name__}: {exc}"[:160]
    else:
        row["video_conversion"] = "video already" if ds.meta.video_keys else "no images"
    commands = work / f"{name}.commands.txt"
    if commands.exists():  # the keep list's command, run as a user would
        import shlex
        import subprocess

        line = next(x for x in commands.read_text().splitlines() if "lerobot-edit" in x)
        assignment, *args = shlex.split(line)
        home = Path(assignment.split("=", 1)[1])
        made = home / args[args.index("--new_repo_id") + 1]
        shutil.rmtree(made, ignore_errors=True)
        tool = Path(sys.executable).with_name(args[0])
        env = {**os.environ, "HF_LEROBOT_HOME": str(home)}
        done = subprocess.run([str(tool), *args[1:]], capture_output=True, text=True, env=env)
        try:
            result = _dataset(made)
            got = np.stack([np.asarray(result[i]["action"]) for i in range(len(result))])
            row["keep_list_command"] = bool(np.array_equal(got, exp["actions"]))
        except Exception as exc:
            row["keep_list_command"] = f"{type(exc).__name__}: {exc} {done.stderr[-300:]}"[:300]
        shutil.rmtree(made, ignore_errors=True)
    try:
        out = edited / f"{name}-tasks"
        shutil.rmtree(out, ignore_errors=True)
        shutil.copytree(root, out)
        modify_tasks(_dataset(out), new_task="push the part out, renamed")
        again = _dataset(out)
        again[len(again) - 1]
        row["modify_tasks"] = True
    except Exception as exc:
        row["modify_tasks"] = f"{type(exc).__name__}: {exc}"[:160]
    return row


def verify(work: Path) -> None:
    names = sorted(json.loads((work / "datasets.json").read_text()))
    results = []
    for name in names:
        try:
            results.append(check(work, name))
        except Exception as exc:
            traceback.print_exc()
            results.append({"dataset": name, "loads": f"{type(exc).__name__}: {exc}"[:200]})
        print(json.dumps(results[-1]))
    (work / "results.json").write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    command, work = sys.argv[1], Path(sys.argv[2])
    if command == "convert":
        convert(work, Path(sys.argv[3]))
    else:
        verify(work)
