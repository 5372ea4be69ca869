"""``--overwrite`` replaces an existing output of every format (LeRobot directories included)."""

from __future__ import annotations

import pytest

import demosift
from demosift.cli import main
from demosift.data.synthetic import make_demos


def run(capsys, *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    out, err = capsys.readouterr()
    return exc.value.code, out, err


@pytest.mark.parametrize("name", ["out.h5", "out.npz", "out_lerobot"])
def test_clean_overwrite_replaces_every_output_format(tmp_path, capsys, name):
    data = make_demos(4, 20, seed=5, jitter_std=0.2).save(tmp_path / "in.h5")
    out = tmp_path / name
    code, _, err = run(capsys, "clean", str(data), "--jitter", "-o", str(out))
    assert code == 0, err
    code, _, err = run(capsys, "clean", str(data), "--jitter", "-o", str(out))
    assert code == 2 and "--overwrite" in err  # refused before any work, naming the option
    code, _, err = run(capsys, "clean", str(data), "--jitter", "-o", str(out), "--overwrite")
    assert code == 0, err
    assert demosift.load(out).n_episodes == 4
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".demosift-")]
