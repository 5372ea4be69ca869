"""The CLI for users of LeRobot and robomimic: video kept, --control-hz, --gaps, --trim-idle,
the keep list beside the output."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import demosift
from demosift.cli import main
from demosift.data.demonstrations import Demonstrations
from demosift.data.synthetic import make_demos

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "clean"))
from test_cli_clean import mixed_demos  # noqa: E402


def run(args):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    return exc.value.code


def _idle_video_demos():
    """4 episodes of smooth video, 3 idle frames at each start (zero actions)."""
    demos = make_demos(4, 20, n_operators=2, seed=3, control_hz=10, image_size=32)
    actions = np.array(demos.actions)
    for s in demos.episode_starts:
        actions[s : s + 3] = 0.0
    return Demonstrations(
        actions,
        demos.episode_ends,
        observations=demos.observations,
        episode_meta=demos.episode_meta,
        control_hz=10,
    )


def test_clean_keeps_video_and_trims_idle_starts(tmp_path, capsys):
    source = _idle_video_demos().save(tmp_path / "src", video=True)
    out = tmp_path / "out"
    assert run(["clean", source, "-o", out, "--trim-idle", "--idle-side", "start"]) == 0
    printed = " ".join(capsys.readouterr().out.split())  # rich wraps lines
    assert "idle trimming" in printed and "12 frames from the start of 4 episodes" in printed
    info = json.loads((out / "meta/info.json").read_text())
    assert info["features"]["observation.image"]["dtype"] == "video"  # still video
    back = demosift.load(out)
    assert back.episode_lengths.tolist() == [17] * 4
    assert not (tmp_path / "out.keep.json").exists()  # no episode dropped: no keep list


def test_idle_relative_tolerance_option(tmp_path, capsys):
    rng = np.random.default_rng(0)
    parts = []
    for _ in range(3):  # 4 frames drifting at ~3% of the range, then moving
        parts.append(np.r_[np.full((4, 2), 0.03), rng.uniform(-1, 1, (16, 2))])
    demos = Demonstrations(np.concatenate(parts), [20, 40, 60], control_hz=10)
    path = demos.save(tmp_path / "drift.npz")
    assert run(["clean", path, "-o", tmp_path / "a.npz", "--trim-idle"]) == 0
    assert demosift.load(tmp_path / "a.npz").n_frames == 60  # 1% of the range: not idle
    args = ["clean", path, "-o", tmp_path / "b.npz", "--trim-idle"]
    assert run([*args, "--idle-relative-tolerance", "0.05"]) == 0
    assert demosift.load(tmp_path / "b.npz").episode_lengths.tolist() == [16, 16, 16]
    capsys.readouterr()
    assert run([*args, "--idle-relative-tolerance", "1.5"]) == 2
    assert "--idle-relative-tolerance must lie in [0, 1)" in capsys.readouterr().err


def test_control_hz_option_and_the_error_that_names_it(tmp_path, capsys):
    demos = make_demos(4, 30, seed=0).with_meta(control_hz=None)
    path = demos.save(tmp_path / "norate.npz")
    assert run(["clean", path, "-o", tmp_path / "a.npz", "--jitter"]) == 2
    assert "--control-hz" in capsys.readouterr().err
    assert run(["clean", path, "-o", tmp_path / "b.npz", "--jitter", "--control-hz", "20"]) == 0
    assert demosift.load(tmp_path / "b.npz").control_hz == 20.0
    assert run(["clean", path, "-o", tmp_path / "c.npz", "--jitter", "--control-hz", "-1"]) == 2


def test_dropped_episodes_write_the_keep_list_and_commands(tmp_path, capsys):
    source = mixed_demos().with_meta(control_hz=10).save(tmp_path / "mixed")
    out = tmp_path / "coherent"
    assert run(["clean", source, "-o", out, "--cbf"]) == 0
    printed = "".join(capsys.readouterr().out.split())
    assert "coherent.keep.json" in printed and "coherent.commands.txt" in printed
    record = json.loads((tmp_path / "coherent.keep.json").read_text())
    assert record["drop"] == [9, 10, 11] and record["keep"] == list(range(9))
    assert record["why"]["steps"][-1]["step"] == "coherence_filter"
    text = (tmp_path / "coherent.commands.txt").read_text()
    assert '--operation.episode_indices "[9, 10, 11]"' in text


def test_gaps_option_masks_instead_of_splitting(tmp_path):
    demos = make_demos(6, 30, seed=1, control_hz=10, outlier_fraction=0.2)
    path = demos.save(tmp_path / "d.npz")
    fast = ["--folds", "3", "--iterations", "30", "--group-by", "none", "--policy", "mlp"]
    common = ["--lcc", "--treatment", "remove", "--threshold", "q0.9", *fast]
    assert run(["clean", path, "-o", tmp_path / "split.npz", *common]) == 0
    assert run(["clean", path, "-o", tmp_path / "mask.npz", *common, "--gaps", "mask"]) == 0
    split, masked = demosift.load(tmp_path / "split.npz"), demosift.load(tmp_path / "mask.npz")
    assert masked.n_frames == demos.n_frames
    weight = masked.annotations["sample_weight"]
    assert split.n_frames == int(weight.sum()) < demos.n_frames
    assert split.n_episodes > demos.n_episodes  # flagged frames inside episodes split them
    assert run(["clean", path, "-o", tmp_path / "x.npz", *common, "--gaps", "join"]) == 2
