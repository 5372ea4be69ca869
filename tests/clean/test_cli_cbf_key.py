"""``clean --cbf --cbf-key KEY``: the sensing observation coherence filtering compares."""

import numpy as np
import pytest

from demosift.data import load
from demosift.data.demonstrations import Demonstrations
from demosift.data.synthetic import make_demos


@pytest.fixture
def images_only(tmp_path):
    full = make_demos(8, 20, image_size=16, seed=0)
    demos = Demonstrations(
        actions=np.asarray(full.actions),
        episode_ends=full.episode_ends,
        observations={"image": np.asarray(full.observations["image"])},
        episode_meta=full.episode_meta,
    )
    return demos.save(tmp_path / "images.npz")


def _line(err):
    return " ".join(err.split("(run with --debug")[0].split())


def test_image_only_data_is_coherence_filtered_on_the_key_named(
    images_only, tmp_path, capsys, run_cli
):
    out = tmp_path / "kept.npz"
    assert run_cli(["clean", images_only, "-o", out, "--cbf", "--cbf-key", "image"]) == 0
    assert "coherence filtering" in capsys.readouterr().out
    kept = load(out)
    step = next(p for p in kept.provenance if p.get("step") == "coherence_filter")
    assert step["params"]["sensing"] in ("image", ["image"])
    assert 0 < kept.n_episodes <= 8


def test_a_missing_sensing_key_is_one_line_naming_the_option_and_the_keys(
    images_only, tmp_path, capsys, run_cli
):
    # the default key (state) is not there: say which option picks another, and what there is
    assert run_cli(["clean", images_only, "-o", tmp_path / "a.npz", "--cbf"]) == 2
    line = _line(capsys.readouterr().err)
    assert line.startswith("error: --cbf-key 'state': no such") and "image" in line, line
    assert (
        run_cli(["clean", images_only, "-o", tmp_path / "b.npz", "--cbf", "--cbf-key", "imag"]) == 2
    )
    line = _line(capsys.readouterr().err)
    assert "--cbf-key 'imag'" in line and "available: image" in line and "'image'" in line, line
    assert "Traceback" not in line
    assert run_cli(
        ["clean", images_only, "-o", tmp_path / "c.npz", "--jitter", "--cbf-key", "image"]
    )
    assert "--cbf-key needs --cbf" in _line(capsys.readouterr().err)
    assert not list(tmp_path.glob("[abc].npz"))


def test_help_lists_the_option(capsys, run_cli):
    assert run_cli(["clean", "--help"]) == 0
    assert "--cbf-key" in capsys.readouterr().out
