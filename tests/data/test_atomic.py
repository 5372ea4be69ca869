"""Atomic saves: a writer killed mid-write (SIGKILL) or failing leaves the previous file intact."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import demosift
from demosift.data.atomic import (
    StaleTemporaryWarning,
    atomic_directory,
    atomic_file,
    stale_temporaries,
    temporaries,
)

CHILD = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    from demosift.data.synthetic import make_demos

    target, marker, fmt = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
    demos = make_demos(40, 20, image_size=32, seed=9)

    def progress(done, total):
        if done == 5:  # some episodes are on disk, the file is open and incomplete
            marker.write_text("writing")
            time.sleep(60)

    demos.save(target, format=fmt, progress=progress, overwrite=True)
    """
)


@pytest.mark.parametrize("fmt,name", [("hdf5", "data.h5"), ("lerobot", "data_dir")])
def test_sigkill_mid_write_leaves_previous_file_intact(
    tmp_path, small_demos, assert_same, fmt, name
):
    target = tmp_path / name
    small_demos.save(target, format=fmt)
    before = demosift.load(target)
    marker = tmp_path / "marker"
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(target), str(marker), fmt])
    try:
        deadline = time.monotonic() + 60
        while not marker.exists():
            assert child.poll() is None, "writer exited before reaching the middle of the write"
            assert time.monotonic() < deadline, "writer never reached the middle of the write"
            time.sleep(0.05)
        leftovers = temporaries(target)
        assert leftovers, "the writer should be writing a temporary beside the target"
        assert all(p.name.startswith(f".demosift-tmp-{name}-{child.pid}-") for p in leftovers)
        assert stale_temporaries(target) == []  # its writer is alive: not stale
        os.kill(child.pid, signal.SIGKILL)
        assert child.wait(timeout=30) == -signal.SIGKILL
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    after = demosift.load(target)
    assert_same(before, after, ignore_meta=())
    assert after.n_episodes == small_demos.n_episodes  # not the 40 episodes being written
    stale = stale_temporaries(target)
    assert stale == leftovers  # the kill leaves the partial temporary, never the target
    # the next write to the same place removes it, and says so
    with pytest.warns(StaleTemporaryWarning, match="left by an interrupted write") as record:
        small_demos.select([0, 1]).save(target, format=fmt, overwrite=True)
    assert any(stale[0].name in str(w.message) for w in record)
    assert temporaries(target) == []
    assert demosift.load(target).n_episodes == 2


@pytest.mark.parametrize(
    "fmt,name", [("hdf5", "data.h5"), ("lerobot", "data_dir"), ("npz", "d.npz")]
)
def test_exception_mid_write_leaves_previous_file_and_no_temporary(
    tmp_path, small_demos, fmt, name
):
    target = tmp_path / name
    small_demos.save(target, format=fmt)
    before = demosift.load(target)

    class Stop(Exception):
        pass

    def progress(done, total):
        if done == 3:
            raise Stop

    bigger = small_demos.select(np.arange(12)[::-1])
    with pytest.raises(Stop):
        if fmt == "npz":
            with atomic_file(target) as tmp:
                tmp.write_bytes(b"partial")
                raise Stop
        else:
            bigger.save(target, format=fmt, progress=progress, overwrite=True)
    after = demosift.load(target)
    assert np.array_equal(after.actions, before.actions)
    assert stale_temporaries(target) == []


def test_atomic_file_permissions_follow_umask(tmp_path):
    target = tmp_path / "f.bin"
    with atomic_file(target) as tmp:
        tmp.write_bytes(b"x")
    umask = os.umask(0)
    os.umask(umask)
    assert (target.stat().st_mode & 0o777) == (0o666 & ~umask)
    os.chmod(target, 0o640)
    with atomic_file(target) as tmp:
        tmp.write_bytes(b"y")
    assert (target.stat().st_mode & 0o777) == 0o640 and target.read_bytes() == b"y"


def test_atomic_directory_refuses_existing_unless_overwrite(tmp_path):
    target = tmp_path / "out"
    with atomic_directory(target) as tmp:
        (tmp / "a").write_text("1")
    with pytest.raises(FileExistsError):
        with atomic_directory(target):
            pass
    with atomic_directory(target, overwrite=True) as tmp:
        (tmp / "b").write_text("2")
    assert sorted(p.name for p in target.iterdir()) == ["b"]
    assert stale_temporaries(target) == []


def test_kill_between_the_two_renames_keeps_the_previous_directory_and_reports_it(tmp_path):
    target = tmp_path / "out"
    aside = tmp_path / ".demosift-old-out-999999999-abc"  # no such process
    (aside / "old").mkdir(parents=True)
    (aside / "old" / "a").write_text("previous output")
    with pytest.warns(StaleTemporaryWarning, match="holds the previous out"):
        with atomic_directory(target) as tmp:
            (tmp / "b").write_text("new")
    assert (aside / "old" / "a").read_text() == "previous output"  # never deleted while alone
    with pytest.warns(StaleTemporaryWarning, match="removed"):
        with atomic_directory(target, overwrite=True) as tmp:
            (tmp / "c").write_text("newer")
    assert not aside.exists() and temporaries(target) == []


def test_temporaries_of_older_versions_are_found(tmp_path):
    target = tmp_path / "d.h5"
    old = tmp_path / ".d.h5.tmp-x1y2"
    old.write_bytes(b"partial")
    assert stale_temporaries(target) == [old]
    with pytest.warns(StaleTemporaryWarning):
        with atomic_file(target) as tmp:
            tmp.write_bytes(b"ok")
    assert not old.exists() and target.read_bytes() == b"ok"
