"""An option the user typed for a method the command does not run is an error, not ignored."""

import numpy as np
import pytest

from demosift.data import load
from demosift.data.synthetic import make_demos


@pytest.fixture
def path(tmp_path):
    return make_demos(6, 30, jitter_std=0.2, seed=0).save(tmp_path / "demos.npz")


@pytest.mark.parametrize(
    "given, needed",
    [
        (["--jitter", "--jitter-flag-rule", "mixture"], ["--jitter-targeted"]),
        (["--jitter", "--jitter-detector", "band"], ["--jitter-targeted"]),
        (["--jitter", "--cbf-rule", "majority"], ["--cbf"]),
        (["--jitter", "--cbf-statistic", "phase"], ["--cbf"]),
        (["--jitter", "--scorer-capacity", "auto"], ["--lcc", "--auto"]),
        (["--jitter", "--budget", "0.1"], ["--auto"]),
        (["--trim-idle", "--control-hz", "10"], ["--jitter", "--jitter-targeted"]),
        (["--jitter", "--folds", "3"], ["--lcc", "--auto"]),
        (["--jitter", "--rounds", "2"], ["--auto"]),
        # the flag as typed: --no-test-fold is --holdout-test-fold's off switch
        (["--jitter", "--no-test-fold"], ["--lcc", "--auto"]),
        (["--jitter", "--holdout-test-fold"], ["--lcc", "--auto"]),
        (["--jitter", "--idle-side", "start"], ["--trim-idle"]),
        (["--jitter", "--seed", "3"], ["--lcc", "--auto", "--jitter-targeted", "--cbf"]),
        (["--lcc", "--treatment", "robot", "--cutoff-hz", "0.3"], ["--jitter"]),
        (["--jitter", "--jitter-first"], ["--lcc"]),
        (["--jitter-targeted", "--reaction-delay", "0.2"], ["--jitter-detector lead"]),
        (["--cbf", "--cbf-neighbors", "5"], ["--cbf-graph knn"]),
        (["--auto", "--threshold", "q0.9"], ["--lcc"]),
        (["--auto", "--treatment", "robot"], ["--lcc"]),
        (["--trim-idle", "--plots", "figs"], ["--lcc", "--jitter", "--cbf", "--auto"]),
        (["--lcc", "--treatment", "robot", "--oracle"], ["--treatment expert", "--auto"]),
        (["--lcc", "--treatment", "remove", "--corrections", "c.json"], ["--treatment select"]),
        (
            ["--lcc", "--treatment", "robot", "--policy", "mlp", "--random-shift", "2"],
            ["--policy conv"],
        ),  # fmt: skip
        (
            ["--trim-idle", "--idle-tolerance", "0.1", "--idle-relative-tolerance", "0.2"],
            ["has no effect with --idle-tolerance"],
        ),  # fmt: skip
        # a scores file is treated again, not retrained: the training options do nothing
        (["--lcc", "--scores", "s.h5", "--folds", "5"], ["has no effect with --scores"]),
        (["--lcc", "--scores", "s.h5", "--device", "cpu"], ["has no effect with --scores"]),
        # what would make it act is named first, what stops it after
        (["--lcc", "--scores", "s.h5", "--backend", "ray"], ["needs --cbf or no --scores"]),
    ],
)
def test_an_option_of_a_method_not_run_is_one_error_line(
    path, tmp_path, capsys, given, needed, run_cli
):
    out = tmp_path / "out.npz"
    assert run_cli(["clean", path, "-o", out, *given]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    line = " ".join(err.split("(run with --debug")[0].split())
    option = [a for a in given[1:] if a.startswith("--")][-1]  # the option that cannot act
    assert line.startswith(f"error: {option} "), line
    for flag in needed:
        assert flag in line, line
    assert not out.exists()


def test_an_equals_form_and_a_short_run_of_defaults_still_work(path, tmp_path, capsys, run_cli):
    # defaults the user did not type (every option of every method) never trip the check
    out = tmp_path / "a.npz"
    assert run_cli(["clean", path, "-o", out, "--jitter"]) == 0
    assert load(out).n_frames == 180
    # options of the method that runs are accepted, the equals form too
    assert run_cli(["clean", path, "-o", tmp_path / "b.npz", "--jitter", "--cutoff-hz=0.3"]) == 0
    assert run_cli(["clean", path, "-o", tmp_path / "c.npz", "--jitter", "--control-hz", "5"]) == 0
    assert load(tmp_path / "c.npz").control_hz == 5
    # a shared option acts when any of its methods runs
    code = run_cli(["clean", path, "-o", tmp_path / "d.npz", "--jitter-targeted", "--seed", "2"])
    assert code == 0
    code = run_cli(
        ["clean", path, "-o", tmp_path / "e.npz", "--jitter-targeted",
         "--jitter-detector", "lead", "--reaction-delay", "0.5"]
    )  # fmt: skip
    assert code == 0
    capsys.readouterr()


def test_score_has_no_option_that_never_acts(path, tmp_path, capsys, run_cli):
    # score does not read the control rate (only clean's jitter methods do)
    assert run_cli(["score", path, "-o", tmp_path / "s.h5", "--control-hz", "10"]) == 2
    assert "--control-hz" in capsys.readouterr().err
    assert not np.any([p.exists() for p in tmp_path.glob("s.h5")])


@pytest.mark.parametrize(
    "command",
    [
        ["score"],
        ["clean", "--lcc", "--treatment", "robot"],
        ["clean", "--auto"],
    ],
)
def test_random_shift_on_data_without_images_is_one_error_line(
    path, tmp_path, capsys, run_cli, command
):
    # --policy auto (the default) scores state-only data with the MLP: no image to shift
    out = tmp_path / ("out.h5" if command[0] == "score" else "out.npz")
    args = [command[0], path, "-o", out, *command[1:], "--random-shift", "2"]
    assert run_cli(args) == 2
    err = capsys.readouterr().err
    line = " ".join(err.split("(run with --debug")[0].split())
    assert line.startswith("error: --random-shift shifts images"), line
    assert "no 'image' observation" in line and str(path) in line and "drop --random-shift" in line
    assert "Traceback" not in err and not out.exists()


def test_random_shift_acts_on_image_data_with_the_auto_policy(tmp_path, capsys, run_cli):
    images = make_demos(6, 10, image_size=16, seed=0).save(tmp_path / "images.npz")
    args = ["score", images, "-o", tmp_path / "s.h5", "--folds", "2", "--iterations", "2"]
    assert run_cli([*args, "--group-by", "none", "--random-shift", "1"]) == 0
    capsys.readouterr()
