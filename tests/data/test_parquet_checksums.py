"""Parquet page checksums: written on every LeRobot file, verified on reading."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

import demosift
from demosift.data.synthetic import make_demos
from demosift.errors import FormatError


def _flip_a_value_byte(path, column):
    """Flip one bit inside the first page holding ``column``'s values; returns its offset."""
    meta = pq.ParquetFile(path).metadata
    names = [meta.schema.column(j).path for j in range(meta.num_columns)]
    chunk = meta.row_group(0).column(names.index(column))
    first = chunk.dictionary_page_offset or chunk.data_page_offset
    at = first + chunk.total_compressed_size // 4  # past the page header, inside the values
    data = bytearray(path.read_bytes())
    data[at] ^= 0x01
    path.write_bytes(bytes(data))
    return at


@pytest.mark.parametrize(
    "file,column",
    [
        ("meta/episodes/chunk-000/file-000.parquet", "demosift/meta"),
        ("meta/tasks.parquet", "__index_level_0__"),
    ],
)
def test_the_metadata_files_carry_checksums_too(tmp_path, file, column):
    out = make_demos(3, 20, seed=0, control_hz=10).save(tmp_path / "lr")
    path = out / file
    pq.read_table(path, page_checksum_verification=True)  # intact: verifies
    _flip_a_value_byte(path, column)
    with pytest.raises(FormatError, match="CRC checksum"):
        demosift.load(out)


def test_a_flipped_byte_in_a_data_page_is_one_error_naming_the_file(tmp_path):
    demos = make_demos(4, 50, seed=0, control_hz=10)
    out = demos.save(tmp_path / "lr")
    path = out / "data/chunk-000/file-000.parquet"
    _flip_a_value_byte(path, "action.list.element")
    # without the checksum the flip goes unnoticed: the values are silently different
    unchecked = pq.read_table(path).column("action").combine_chunks().flatten().to_numpy()
    assert not np.array_equal(unchecked.reshape(demos.actions.shape), demos.actions)
    with pytest.raises(FormatError) as caught:
        demosift.load(out)
    message = str(caught.value)
    assert "CRC checksum" in message and str(path) in message and "\n" not in message
