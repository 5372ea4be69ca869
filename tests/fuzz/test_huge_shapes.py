"""Small files declaring huge arrays are refused before anything is allocated (< 200 MB peak).

Each load runs in a child process whose address space is capped (a regression fails with
MemoryError instead of taking the machine) and which reports its peak resident memory
(``VmHWM`` of ``/proc/self/status``: ``ru_maxrss`` would carry over the parent's peak across
``exec``).
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import h5py
import pytest

from demosift.data.synthetic import make_demos

CHILD = textwrap.dedent(
    """
    import json, resource, sys
    resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))

    def peak_kb():
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                return int(line.split()[1])

    import demosift
    from demosift.data.frames import as_numpy
    from demosift.errors import DemosiftError
    base = peak_kb()
    try:
        demos = demosift.load(sys.argv[1])
        for v in demos.observations.values():
            as_numpy(v)
        outcome = "loaded"
    except DemosiftError as exc:
        outcome = "error: " + str(exc)
    except MemoryError as exc:
        outcome = "MemoryError: " + str(exc)
    peak = peak_kb()
    print(json.dumps({"outcome": outcome, "peak_mb": peak / 1024, "after_imports_mb": base / 1024}))
    """
)


def _load_in_child(path: Path) -> dict:
    done = subprocess.run(
        [sys.executable, "-c", CHILD, str(path)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _hdf5_huge_actions(tmp_path: Path) -> Path:
    """The issue's case: a ~10 KB file whose actions declare 10**9 x 1 float64 (8 GB)."""
    path = make_demos(2, 5, seed=0).save(tmp_path / "huge.h5")
    with h5py.File(path, "r+") as f:
        g = f["data/demo_0"]
        del g["actions"]
        g.create_dataset("actions", shape=(10**9, 1), dtype="f8", chunks=(4096, 1))
    return path


def _hdf5_huge_actions_no_total(tmp_path: Path) -> Path:
    """The same without the ``total`` attribute: the storage check alone must refuse it."""
    path = _hdf5_huge_actions(tmp_path)
    with h5py.File(path, "r+") as f:
        del f["data"].attrs["total"]
    return path


def _hdf5_huge_image(tmp_path: Path) -> Path:
    path = make_demos(2, 5, image_size=8, seed=0).save(tmp_path / "img.h5")
    with h5py.File(path, "r+") as f:
        g = f["data/demo_1/obs"]
        del g["image"]
        g.create_dataset("image", shape=(5, 40000, 40000, 3), dtype="u1", chunks=(1, 64, 64, 3))
    return path


def _npz_huge_header(tmp_path: Path) -> Path:
    path = make_demos(2, 5, seed=0).save(tmp_path / "huge.npz")
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    header = "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000, 1), }"
    header += " " * (118 - len(header)) + "\n"
    members["actions.npy"] = b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little")
    members["actions.npy"] += header.encode() + b"\0" * 64
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return path


def _lerobot_huge_image(tmp_path: Path) -> Path:
    root = make_demos(2, 5, image_size=8, control_hz=10.0, seed=0).save(tmp_path / "lerobot")
    info = json.loads((root / "meta/info.json").read_text())
    info["features"]["observation.image"]["shape"] = [20000, 20000, 3]  # 1.2 GB per frame
    (root / "meta/info.json").write_text(json.dumps(info))
    return root


def _lerobot_huge_totals(tmp_path: Path) -> Path:
    root = make_demos(2, 5, control_hz=10.0, seed=0).save(tmp_path / "totals")
    info = json.loads((root / "meta/info.json").read_text())
    info["total_frames"] = 10**12
    (root / "meta/info.json").write_text(json.dumps(info))
    return root


@pytest.mark.parametrize(
    "build",
    [
        _hdf5_huge_actions,
        _hdf5_huge_image,
        _npz_huge_header,
        _lerobot_huge_image,
        _lerobot_huge_totals,
    ],
)
def test_huge_declared_shapes_are_refused_before_allocating(tmp_path, build):
    path = build(tmp_path)
    files = [p for p in path.rglob("*") if p.is_file()] if path.is_dir() else [path]
    size = sum(p.stat().st_size for p in files)  # the files' bytes (a folder's inode is not)
    assert size < 100_000  # a small file ...
    result = _load_in_child(path)
    assert result["outcome"].startswith("error: "), result  # ... refused with one clean line
    assert "\n" not in result["outcome"]
    assert result["peak_mb"] < 200, result  # ... before allocating what it declares
    print(path.name, result)  # shown with -s: the peak memory of each case
