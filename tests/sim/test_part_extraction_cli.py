"""``demosift simulate part-extraction`` and ``demosift render``."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from demosift.cli import main
from demosift.data.io import load


def run(capsys, *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    out, err = capsys.readouterr()
    return exc.value.code, out, err


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    path = tmp_path_factory.mktemp("sim") / "demos.h5"
    with pytest.raises(SystemExit) as exc:
        main(
            ["simulate", "part-extraction", "--operators", "2", "--episodes", "2",
             "--image-size", "32", "--seed", "1", "--jobs", "1", "-o", str(path)]
        )  # fmt: skip
    assert exc.value.code == 0
    return path


def test_simulate_writes_the_dataset(dataset):
    demos = load(dataset)
    assert demos.n_episodes == 4
    assert [m["operator"] for m in demos.episode_meta] == ["op0", "op0", "op1", "op1"]
    assert demos.observations["image"].shape[1:] == (32, 32, 3)
    assert {"mistake", "gripper_xy", "intended_actions"} <= set(demos.annotations)


def test_simulate_to_npz_state_only(tmp_path, capsys):
    path = tmp_path / "d.npz"
    code, out, _ = run(
        capsys, "simulate", "part-extraction", "--operators", "1", "--episodes", "1",
        "--obs-mode", "state", "--jobs", "1", "-o", str(path),
    )  # fmt: skip
    assert code == 0 and "op0" in out
    assert set(load(path).observations) == {"state"}


def test_render_gif_and_png(dataset, tmp_path, capsys):
    demos = load(dataset)
    gif = tmp_path / "ep.gif"
    code, out, _ = run(capsys, "render", str(dataset), "--episode", "3", "-o", str(gif))
    assert code == 0
    with Image.open(gif) as im:
        assert im.n_frames == len(demos.episode(3)) and im.size == (384, 384)
    png = tmp_path / "ep.png"
    code, _, _ = run(capsys, "render", str(dataset), "-e", "1", "--size", "200", "-o", str(png))
    assert code == 0
    img = np.asarray(Image.open(png).convert("RGB"))
    assert img.shape == (200, 200, 3)
    # the path is drawn: dark path pixels exist in the table area, and red parts are visible
    assert ((img[..., 0] > 150) & (img[..., 1] < 80)).sum() > 100


def test_render_errors_exit_2(dataset, tmp_path, capsys):
    code, _, err = run(
        capsys, "render", str(dataset), "--episode", "9", "-o", str(tmp_path / "a.gif")
    )
    assert code == 2 and "out of range" in err
    code, _, err = run(capsys, "render", str(dataset), "-o", str(tmp_path / "a.mp4"))
    assert code == 2 and ".gif or .png" in err
    assert not (tmp_path / "a.gif").exists()
    code, _, err = run(
        capsys, "simulate", "part-extraction", "--operators", "9", "-o", str(tmp_path / "x.h5")
    )
    assert code == 2 and "--operators" in err
