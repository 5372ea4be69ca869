"""``demosift info --check``: every array read (images included), every problem listed at once."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from demosift.cli import main
from demosift.data.check import check_dataset
from demosift.data.synthetic import make_demos


def run(capsys, *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    out, err = capsys.readouterr()
    return exc.value.code, out, err


def _corrupt_pngs(root, rows):
    path = root / "data/chunk-000/file-000.parquet"
    table = pq.read_table(path)
    col = table.column("observation.image").combine_chunks()
    data = col.field("bytes").to_pylist()
    for r in rows:
        data[r] = b"not a png at all"
    images = pa.StructArray.from_arrays(
        [pa.array(data, pa.binary()), col.field("path")], names=["bytes", "path"]
    )
    i = table.column_names.index("observation.image")
    pq.write_table(table.set_column(i, "observation.image", images), path)


def test_check_reads_images_and_reports_every_bad_episode(tmp_path, capsys):
    demos = make_demos(4, 6, image_size=8, seed=1)
    root = demos.save(tmp_path / "lerobot")
    _corrupt_pngs(root, [7, 20])  # episode 1 frame 1, episode 3 frame 2
    code, _, _ = run(capsys, "info", str(root))  # a plain info never decodes images
    assert code == 0
    code, out, err = run(capsys, "info", "--check", str(root))
    assert code == 2
    problems = [line for line in err.splitlines() if line.startswith("problem:")]
    assert len(problems) == 2, err
    assert "episode episode_000001, frame 1" in problems[0]
    assert "episode episode_000003, frame 2" in problems[1]
    assert "check: 2 problems" in err


def test_check_lists_every_bad_hdf5_episode(tmp_path):
    path = make_demos(5, 6, image_size=8, seed=2).save(tmp_path / "d.h5")
    with h5py.File(path, "r+") as f:
        del f["data/demo_1/actions"]
        state = f["data/demo_3/obs/state"]
        values = state[()]
        values[2, 0] = np.nan
        state[...] = values
        del state.attrs["demosift_crc32"]  # edits meant: not caught by the checksums first
        f["data/demo_4"].attrs["num_samples"] = "six"
        del f["data/demo_4"].attrs["demosift_crc32"]
    report = check_dataset(path)
    assert not report.ok
    joined = "\n".join(report.problems)
    for where in ("key 'total'", "episode demo_1", "episode demo_3, frame 2", "episode demo_4"):
        assert where in joined, joined
    assert all("\n" not in p for p in report.problems)


def test_check_of_a_good_dataset_decodes_every_frame(tmp_path, capsys):
    path = make_demos(3, 5, image_size=8, seed=3).save(tmp_path / "d.h5")
    code, out, _ = run(capsys, "info", "--check", str(path))
    assert code == 0
    assert "15 lazily stored frames decoded): no problems" in out
    code, out, _ = run(capsys, "info", "--check", "--json", str(path))
    assert code == 0 and json.loads(out)["ok"] is True
