"""load / save dispatch: detection of every format, extension and flag, round trips of each."""

from __future__ import annotations

import numpy as np
import pytest

import demosift
from demosift.data.io import detect_format, format_for_output
from demosift.errors import FormatError

FORMATS = [("npz", "d.npz"), ("hdf5", "d.h5"), ("hdf5", "d.hdf5"), ("lerobot", "d_lerobot")]


@pytest.mark.parametrize("fmt,name", FORMATS)
def test_round_trip_every_format(tmp_path, small_demos, assert_same, fmt, name):
    path = small_demos.save(tmp_path / name)
    assert detect_format(path) == fmt
    back = demosift.load(path)
    extra = ("name", "episode_index", "tasks") if fmt == "lerobot" else ("name",)
    assert_same(small_demos, back, ignore_meta=extra, ignore_attrs=("lerobot",))
    assert back.source == str(path)


@pytest.mark.parametrize("fmt", ["npz", "hdf5", "lerobot"])
def test_cross_format_chain_is_lossless(tmp_path, small_demos, assert_same, fmt):
    """npz -> fmt -> hdf5 keeps every array; what each format adds is metadata only."""
    first = demosift.load(small_demos.save(tmp_path / "a.npz"))
    middle = demosift.load(first.save(tmp_path / f"b_{fmt}", format=fmt))
    last = demosift.load(middle.save(tmp_path / "c.h5"))
    assert_same(
        first, last, ignore_meta=("name", "episode_index", "tasks"), ignore_attrs=("lerobot",)
    )


def test_format_flag_beats_extension(tmp_path, small_demos):
    path = small_demos.save(tmp_path / "data.bin", format="hdf5")
    assert detect_format(path) == "hdf5"
    assert demosift.load(path, format="hdf5").n_frames == small_demos.n_frames
    with pytest.raises(FormatError, match="Did you mean 'hdf5'"):
        small_demos.save(tmp_path / "x.h5", format="hdf6")


def test_output_format_by_extension(tmp_path):
    assert format_for_output("a.h5") == format_for_output("a.HDF5") == "hdf5"
    assert format_for_output("a.npz") == "npz"
    assert format_for_output(tmp_path / "dir") == "lerobot"
    with pytest.raises(FormatError, match="cannot tell the format from extension '.csv'"):
        format_for_output("a.csv")


def test_loading_never_modifies_the_file(tmp_path, small_demos):
    for name in ("d.h5", "d.npz"):
        path = small_demos.save(tmp_path / name)
        before, mtime = path.read_bytes(), path.stat().st_mtime_ns
        demos = demosift.load(path)
        np.asarray(demos.observations["image"][:5])
        assert path.read_bytes() == before and path.stat().st_mtime_ns == mtime


def test_top_level_api():
    assert demosift.load is demosift.data.load
    assert callable(demosift.save)
