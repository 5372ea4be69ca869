"""The command line: --help, --version, info on every format, clear errors with exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from tests.shared_paths import LEROBOT_FIXTURES

import demosift
from demosift.cli import main
from demosift.data.demonstrations import Demonstrations
from demosift.errors import DatasetError, FormatError

LEROBOT_V3 = LEROBOT_FIXTURES / "images_parquet"


def run(capsys, *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    out, err = capsys.readouterr()
    return exc.value.code, out, err


def test_help_lists_commands(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0
    assert "info" in out and "Find and repair" in out


def test_version(capsys):
    code, out, _ = run(capsys, "--version")
    assert code == 0 and out.strip() == f"demosift {demosift.__version__}"


@pytest.mark.parametrize("name", ["d.h5", "d.npz", "d_lerobot"])
def test_info_on_every_format(tmp_path, capsys, small_demos, name):
    path = small_demos.save(tmp_path / name)
    code, out, err = run(capsys, "info", str(path))
    assert code == 0, err
    fmt = demosift.data.detect_format(path)
    for text in (
        fmt,
        "episodes",
        "12",
        str(small_demos.n_frames),
        "image",
        "(16, 16, 3)",
        "uint8",
        "state",
        "u0",
        "op2",
        "odd (4 episodes)",
        "2.857 Hz",
    ):
        assert text in out, text
    code, out, _ = run(capsys, "info", str(path), "--json")
    summary = json.loads(out)
    assert summary["format"] == fmt and summary["frames"] == small_demos.n_frames
    assert summary["operators"]["op1"]["episodes"] == 4
    assert summary["actions"][1]["name"] == "u1"


@pytest.mark.skipif(not LEROBOT_V3.is_dir(), reason="fixtures not present")
def test_info_on_lerobot_fixture(capsys):
    code, out, _ = run(capsys, "info", str(LEROBOT_V3))
    assert code == 0
    assert "lerobot v3.0" in out and "synthetic_pusher" in out and "push the part out" in out
    assert "read lazily" in out and "cmd_x" in out


def test_info_warns_about_out_of_bounds_actions(tmp_path, capsys):
    actions = np.zeros((10, 1), np.float32)
    actions[4] = 5
    with pytest.warns(demosift.data.DatasetWarning):
        demos = Demonstrations(actions, [5, 10], action_low=[-1], action_high=[1])
    path = demos.save(tmp_path / "oob.npz")
    code, _, err = run(capsys, "info", str(path))
    assert code == 0
    assert "warning:" in err and "1 frames have actions outside the declared bounds" in err


@pytest.mark.parametrize(
    "make",
    [
        lambda p: p / "missing.h5",
        lambda p: (p / "junk.h5").write_text("not hdf5") and p / "junk.h5",
        lambda p: (p / "notes.txt").write_text("hi") and p / "notes.txt",
    ],
)
def test_bad_input_exits_2_without_traceback(tmp_path, capsys, make):
    path = make(tmp_path)
    code, out, err = run(capsys, "info", str(path))
    assert code == 2
    assert "error:" in err and str(path.name) in err
    assert "Traceback" not in err + out
    assert "--debug" in err


@pytest.mark.parametrize(
    "args, said",
    [
        (["score", "data.h5", "-o", "s.h5", "--lcc"], "No such option: --lcc"),
        (["info"], "Missing"),
        (["nosuchcommand"], "No such command"),
        (["score", "data.h5", "-o", "s.h5", "--folds", "many"], "Invalid value for '--folds'"),
    ],
)
def test_usage_errors_are_said_without_traceback(capsys, args, said):
    code, out, err = run(capsys, *args)
    assert code == 2
    assert said in err and "Traceback" not in err + out


def test_no_arguments_show_the_help_without_traceback(capsys):
    code, out, err = run(capsys)
    assert code != 0 and "Usage: demosift" in out + err and "Traceback" not in out + err


def test_debug_shows_the_exception(tmp_path):
    with pytest.raises(FormatError):
        main(["--debug", "info", str(tmp_path / "missing.h5")])


def test_dataset_error_names_episode_in_cli(tmp_path, capsys):
    import h5py

    path = tmp_path / "nan.h5"
    with h5py.File(path, "w") as f:
        for i in range(3):
            a = np.zeros((4, 2), np.float32)
            if i == 2:
                a[1, 0] = np.nan
            f[f"data/demo_{i}/actions"] = a
    code, _, err = run(capsys, "info", str(path))
    assert code == 2 and "episode demo_2, frame 1" in err
    with pytest.raises(DatasetError):
        main(["--debug", "info", str(path)])


def test_real_process_exit_codes(tmp_path):
    """One real subprocess each way: the installed entry point behaves as in-process."""
    missing = str(tmp_path / "missing.h5")
    plain = subprocess.run(
        [sys.executable, "-m", "demosift", "info", missing], capture_output=True, text=True
    )
    assert plain.returncode == 2 and "Traceback" not in plain.stderr
    assert "no such file" in plain.stderr
    debug = subprocess.run(
        [sys.executable, "-m", "demosift", "--debug", "info", missing],
        capture_output=True,
        text=True,
    )
    assert debug.returncode != 0 and "Traceback" in debug.stderr and "FormatError" in debug.stderr


def test_reproduce_commands_share_the_protocol_options(tmp_path, capsys):
    """`reproduce chuck2017` and `reproduce fetchpush` take one declaration of the options."""
    from typer.testing import CliRunner

    from demosift.cli import app

    runner = CliRunner()
    for name in ("chuck2017", "fetchpush"):
        result = runner.invoke(app, ["reproduce", name, "--help"])
        assert result.exit_code == 0
        for flag in ("--operators", "--test-states", "--data-seeds", "--treatments", "--jobs"):
            assert flag in result.output, (name, flag)
    code, _, err = run(capsys, "reproduce", "chuck2017", "--data-seeds", "1,x", "-o", str(tmp_path))
    assert code == 2 and "--data-seeds takes comma-separated int values" in err
    code, _, err = run(
        capsys, "reproduce", "chuck2017", "--scale", "tiny", "--episodes", "2", "-o", str(tmp_path)
    )
    assert code == 2 and "--episodes (2) must be at least --folds + 1" in err
    out = tmp_path / "remy"  # remy2009 reads its seeds with the same parser
    code, _, err = run(capsys, "reproduce", "remy2009", "--seeds", "10,x", "-o", str(out))
    assert code == 2 and "--seeds takes comma-separated int values" in err and not out.exists()


def test_summary_counts_take_the_right_number():
    from demosift.cli.clean import _count

    assert _count(1, "episode") == "1 episode"
    assert _count(0, "episode") == "0 episodes" and _count(12, "frame") == "12 frames"
