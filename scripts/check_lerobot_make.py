"""Demosift side of the real-lerobot check: write every kind of dataset demosift writes.

Run by ``scripts/check_lerobot.sh`` with demosift's Python: ``check_lerobot_make.py WORK
[VIDEO_SOURCE]``. Writes, under ``WORK``, one LeRobot v3 directory per kind and beside each an
``<name>.expected.npz`` (what lerobot must return: actions, state, images, episode bounds, the
stable frame ids and the original episode of every frame, the windows ``delta_timestamps``
must give) and ``datasets.json`` listing them. ``VIDEO_SOURCE``, if given, is a video dataset
that lerobot itself wrote (``convert_image_to_video_dataset``); demosift rewrites it unchanged
and with frames removed. Part two (``check_lerobot_verify.py``) runs in lerobot's venv.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

import demosift  # noqa: E402
from demosift.clean import IdleTrim, JitterCorrection  # noqa: E402
from demosift.data.gaps import remove_frames, window_rows  # noqa: E402

SHARED = Path(os.environ.get("DEMOSIFT_SHARED", Path(__file__).resolve().parents[2] / "shared"))
FIXTURES = SHARED / "fixtures" / "lerobot"
DELTAS = list(range(-3, 7))  # frames: 3 of history, 6 ahead (an ACT-like chunk)


def _inner_removal(demos, seed: int, runs: int = 4, width: int = 3) -> np.ndarray:
    """Runs of ``width`` frames removed from the middle of ``runs`` episodes."""
    rng = np.random.default_rng(seed)
    remove = np.zeros(demos.n_frames, dtype=bool)
    long = np.flatnonzero(demos.episode_lengths > 3 * width)
    for e in rng.choice(long, size=min(runs, len(long)), replace=False):
        s, n = int(demos.episode_starts[e]), int(demos.episode_lengths[e])
        at = int(rng.integers(width, n - 2 * width))
        remove[s + at : s + at + width] = True
    return remove


def _expected(demos, original, path: Path) -> None:
    """What lerobot must give back for ``demos`` (a dataset derived from ``original``)."""
    rows, pad = window_rows(demos, DELTAS)
    arrays = {
        "actions": demos.actions,
        "episode_ends": demos.episode_ends,
        "frame_ids": demos.frame_ids,
        "original_episode": original.episode_index[original.rows_of(demos.frame_ids)],
        "window_rows": rows,
        "window_pad": pad,
    }
    if "state" in demos.observations:
        arrays["state"] = np.asarray(demos.observations["state"])
    for key in demos.observations:
        if np.asarray(demos.observations[key][:1]).ndim == 4:
            arrays["image:" + key] = np.asarray(demos.observations[key])
    for key in ("cv_error", "sample_weight"):
        if key in demos.annotations:
            arrays[key] = demos.annotations[key]
    if demos.control_hz is not None:
        arrays["fps"] = np.array(demos.control_hz)
    arrays["episode_ids"] = demos.episode_ids
    arrays["parent_episode_id"] = np.array(
        [m.get("parent_episode_id", -1) for m in demos.episode_meta], dtype=np.int64
    )
    arrays["parent_frames"] = np.array(
        [m.get("parent_frames", [-1, -1]) for m in demos.episode_meta], dtype=np.int64
    ).reshape(-1, 2)
    np.savez(path, **arrays)


def _same_as_written(back, exp: dict, operators: list, a: int, b: int) -> bool | str:
    """Whether ``back`` (lerobot's edit) holds episodes ``a..b-1`` as demosift wrote them.

    Values, frame ids, episode ids (not lerobot's renumbered positions), operators, split
    parts' parents and NaN annotations; what differs is named.
    """
    ends = exp["episode_ends"]
    rows = slice(int(ends[a - 1]) if a else 0, int(ends[b - 1]))
    parents = [(m.get("parent_episode_id", -1), m.get("parent_frames", [-1, -1])) for m in
               back.episode_meta]  # fmt: skip
    checks = {
        "actions": np.array_equal(back.actions, exp["actions"][rows]),
        "frame ids": np.array_equal(back.frame_ids, exp["frame_ids"][rows]),
        "episode ids": np.array_equal(back.episode_ids, exp["episode_ids"][a:b]),
        "operators": [m.get("operator") for m in back.episode_meta] == operators[a:b],
        "parents": [(int(p), [int(v) for v in f]) for p, f in parents]
        == [
            (int(p), [int(v) for v in f])
            for p, f in zip(exp["parent_episode_id"][a:b], exp["parent_frames"][a:b])
        ],
    }
    if "cv_error" in exp:
        checks["NaN"] = np.array_equal(
            back.annotations["cv_error"], exp["cv_error"][rows], equal_nan=True
        )
    wrong = [k for k, ok in checks.items() if not ok]
    return True if not wrong else "differ: " + ", ".join(wrong)


def readback(work: Path) -> None:
    """Demosift reads lerobot's edited datasets back; prints the whole table (Markdown)."""
    made = json.loads((work / "datasets.json").read_text())
    results = json.loads((work / "results.json").read_text())
    warnings.simplefilter("ignore")
    for row in results:
        name = row["dataset"]
        exp = dict(np.load(work / f"{name}.expected.npz"))
        if "video_source" in made[name]:
            mp4 = sum(p.stat().st_size for p in (work / name).rglob("*.mp4"))
            src = sum(p.stat().st_size for p in Path(made[name]["video_source"]).rglob("*.mp4"))
            row["mp4_bytes_vs_source"] = round(mp4 / src, 3)
        for column, why in made[name].get("expected_failures", {}).items():
            if row.get(column) is not True:
                row[column] = f"expected: {why}"
        ends = exp["episode_ends"]
        half = max(1, len(ends) // 2)
        # what each of lerobot's edits keeps: episodes [a, b) of the written dataset
        edits = {"deleted": (1, len(ends)), "split": (half, len(ends)), "merged": (0, len(ends))}
        for edit, (a, b) in edits.items():
            path = work / "edited" / f"{name}-{edit}"
            if edit == "split":
                path = path / "second"
            if not path.exists():
                continue
            try:
                row[f"demosift_reads_{edit}"] = _same_as_written(
                    demosift.load(path), exp, made[name]["operators"], a, b
                )
            except Exception as exc:
                row[f"demosift_reads_{edit}"] = f"{type(exc).__name__}: {exc}"[:160]
        for suffix in ("tasks", "video"):
            path = work / "edited" / f"{name}-{suffix}"
            if not path.exists():
                continue
            try:
                back = demosift.load(path)
                ok = np.array_equal(back.actions, exp["actions"])
                if "cv_error" in exp:
                    ok &= np.array_equal(
                        back.annotations["cv_error"], exp["cv_error"], equal_nan=True
                    )
                row[f"demosift_reads_{suffix}"] = bool(ok)
            except Exception as exc:
                row[f"demosift_reads_{suffix}"] = f"{type(exc).__name__}: {exc}"[:160]
    (work / "results.json").write_text(json.dumps(results, indent=1))
    columns = [
        "dataset", "fps", "loads", "values", "image_error", "mp4_bytes_vs_source", "timestamps",
        "episode_bounds",
        "windows", "windows_across_gaps", "dataloader", "nan_masked", "delete_episodes",
        "split_dataset", "merge_datasets", "video_conversion", "modify_tasks",
        "keep_list_command", "demosift_reads_deleted", "demosift_reads_split",
        "demosift_reads_merged", "demosift_reads_tasks", "demosift_reads_video",
    ]  # fmt: skip
    print("| " + " | ".join(columns) + " |")
    print("|" + "---|" * len(columns))
    for row in results:
        print("| " + " | ".join(str(row.get(c, "")) for c in columns) + " |")
    failed = [
        (row["dataset"], c)
        for row in results
        for c in columns[2:]
        if c not in ("image_error", "windows_across_gaps", "fps", "mp4_bytes_vs_source")
        and c in row
        and row[c] is not True
        and not str(row[c]).startswith(("ok", "video already", "no images", "expected"))
    ]
    failed += [
        (r["dataset"], "windows_across_gaps")
        for r in results
        if bool(r.get("windows_across_gaps")) != made[r["dataset"]].get("windows_must_cross", False)
    ]
    print("failed:", failed or "none")
    (work / "failed.json").write_text(json.dumps(failed))


def main() -> None:
    if sys.argv[1] == "--readback":
        readback(Path(sys.argv[2]))
        return
    work = Path(sys.argv[1])
    video_source = Path(sys.argv[2]) if len(sys.argv) > 2 else None
    work.mkdir(parents=True, exist_ok=True)
    made: dict[str, dict] = {}
    warnings.simplefilter("ignore")

    def write(name: str, demos, original, note: str, extra=None, **options) -> None:
        extra = extra or {}
        out = work / name
        shutil.rmtree(out, ignore_errors=True)
        demos.save(out, **options)
        _expected(demos, original, work / f"{name}.expected.npz")
        operators = [m.get("operator") for m in demos.episode_meta]
        made[name] = {"note": note, "operators": operators, **extra}

    # 1. simulated (the part-extraction simulator, 2 operators x 4 episodes, 32 px images)
    sim = work / "simulated.h5"
    if not sim.exists():
        subprocess.run(
            [sys.executable, "-m", "demosift", "simulate", "part-extraction", "-o", str(sim),
             "--operators", "2", "--episodes", "4", "--image-size", "32", "--jobs", "1"],
            check=True, env={"PYTHONPATH": str(ROOT / "src"), "PATH": "/usr/bin:/bin"},
            capture_output=True,
        )  # fmt: skip
    simulated = demosift.load(sim, lazy=False)
    write(
        "simulated",
        simulated,
        simulated,
        "part-extraction simulator, 2.857 Hz, images",
        extra={
            "expected_failures": {
                "video_conversion": "fps 2.857 is not an integer: lerobot encodes at int(fps) "
                "= 2 and cannot read its own result back (demosift warns when writing it)"
            }
        },
    )
    # the same at an integer rate (what a LeRobot user should write; timestamps relabelled)
    write(
        "simulated_3hz",
        simulated.with_meta(control_hz=3),
        simulated,
        "simulator relabelled at 3 fps",
    )
    # 2. frames removed inside episodes: split at the gaps, and masked instead
    remove = _inner_removal(simulated, seed=1)
    split = remove_frames(simulated.with_meta(control_hz=3), remove, gaps="split")
    write("removed_split", split, simulated, "4 runs of 3 frames removed: episodes split")
    joined = remove_frames(simulated.with_meta(control_hz=3), remove, gaps="join")
    write(
        "removed_joined",
        joined,
        simulated,
        "the same frames removed the old way (joined): the control, windows must cross",
        extra={"windows_must_cross": True},
    )
    masked = remove_frames(simulated.with_meta(control_hz=3), remove, gaps="mask")
    write("removed_masked", masked, simulated, "the same frames masked with sample_weight")
    # 3. NaN annotations (unscored frames), as clean --lcc writes them
    cv = np.linspace(0, 2, simulated.n_frames)
    cv[::7] = np.nan
    nan = simulated.with_meta(control_hz=3).with_annotations(cv_error=cv)
    write("nan_annotations", nan, simulated, "cv_error with NaN on every 7th frame")
    # 4. jitter-corrected LeRobot fixture (written by lerobot 0.3.3, v2.1)
    v21 = demosift.load(FIXTURES / "v21_state_only")
    jitter = JitterCorrection(cutoff_hz=2.0).clean(v21).demos
    write("jitter_corrected", jitter, v21, "v2.1 fixture, Butterworth 2 Hz")
    # 5. idle ends trimmed
    actions = np.array(v21.actions)  # the operator still for 4 frames at the start, 3 at the end
    for sl in v21.episode_slices():
        actions[sl.start : sl.start + 4] = 0.0
        actions[sl.stop - 3 : sl.stop] = 0.0
    idle = v21.with_actions(actions, step={"step": "planted idle ends"})
    result = IdleTrim().clean(idle)
    trimmed = result.demos
    write(
        "idle_trimmed",
        trimmed,
        v21,
        f"v2.1 fixture with idle ends planted; trimmed {result.report.summary['frames_trimmed']}"
        f" of {7 * v21.n_episodes} planted frames (default tolerance)",
    )
    # 6. video: written as video by demosift, and lerobot's own video rewritten
    fixture = demosift.load(FIXTURES / "images_parquet")
    write("video_written", fixture, fixture, "v3 image fixture written as AV1 video", video=True)
    # 7. episodes dropped: the keep list's lerobot-edit-dataset command must give the same data
    source = demosift.load(work / "simulated_3hz")
    dropped = source.select([0, 2, 3, 5, 7])
    write(
        "episodes_dropped",
        dropped,
        source,
        "episodes 1, 4, 6 dropped; keep list + lerobot command",
        extra={"command_of": "simulated_3hz"},
    )
    from demosift.data.keep_lists import write_keep_list

    write_keep_list(
        source,
        dropped,
        work / "episodes_dropped",
        source_path=work / "simulated_3hz",
        source_format="lerobot",
    )
    if video_source is not None:
        lr_video = demosift.load(video_source)
        extra = {"video_source": str(video_source)}
        write(
            "video_copied",
            lr_video,
            lr_video,
            "lerobot's video dataset rewritten unchanged",
            extra=extra,
        )
        remove = _inner_removal(lr_video, seed=2, runs=2)
        write(
            "video_split",
            remove_frames(lr_video, remove, gaps="split"),
            lr_video,
            "lerobot's video with 2 runs of 3 frames removed: split",
            extra=extra,
        )
    (work / "datasets.json").write_text(json.dumps(made, indent=1))
    print(json.dumps(sorted(made)))


if __name__ == "__main__":
    main()
