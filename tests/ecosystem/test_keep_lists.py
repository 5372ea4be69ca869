"""Report-first edits: the keep list and the commands for lerobot and robomimic users."""

from __future__ import annotations

import json
import shutil

import numpy as np
from tests.shared_paths import LEROBOT_FIXTURES

import demosift
from demosift.data.gaps import remove_frames
from demosift.data.keep_lists import episode_decisions, write_keep_list
from demosift.data.synthetic import make_demos

V3 = LEROBOT_FIXTURES / "images_parquet"


def test_decisions_by_episode_id():
    demos = make_demos(6, 10, seed=0, control_hz=10)
    remove = np.zeros(demos.n_frames, dtype=bool)
    remove[demos.episode_starts[2] + 4] = True  # episode 2 split: kept, changed
    dropped = demos.select([0, 1, 2, 4])  # episodes 3 and 5 dropped
    cleaned = remove_frames(dropped, remove[np.concatenate(
        [np.arange(s.start, s.stop) for s in np.array(demos.episode_slices())[[0, 1, 2, 4]]]
    )])  # fmt: skip
    d = episode_decisions(demos, cleaned)
    assert d.kept.tolist() == [0, 1, 2, 4]
    assert d.dropped.tolist() == [3, 5]
    assert d.changed.tolist() == [2]


def test_lerobot_keep_list_and_commands(tmp_path):
    root = shutil.copytree(V3, tmp_path / "src")
    demos = demosift.load(root)
    cleaned = demos.select([0, 2, 3, 5])
    out = cleaned.save(tmp_path / "out")
    keep, commands = write_keep_list(
        demos, cleaned, out, source_path=root, source_format="lerobot", why={"method": "test"}
    )
    assert keep.name == "out.keep.json" and commands.name == "out.commands.txt"
    record = json.loads(keep.read_text())
    assert record["keep"] == [0, 2, 3, 5] and record["drop"] == [1, 4]
    assert record["drop_names"] == ["episode_000001", "episode_000004"]
    text = commands.read_text()
    assert '--operation.type delete_episodes --operation.episode_indices "[1, 4]"' in text
    assert f"HF_LEROBOT_HOME={root.parent.resolve()} lerobot-edit-dataset --repo_id src " in text
    assert '--dataset.episodes "[0, 2, 3, 5]"' in text


def test_robomimic_filter_key_command(tmp_path):
    demos = make_demos(4, 8, seed=1, control_hz=10)
    path = demos.save(tmp_path / "src.h5")
    source = demosift.load(path)
    cleaned = source.select([1, 3])
    _, commands = write_keep_list(
        source, cleaned, tmp_path / "out.h5", source_path=path, source_format="hdf5"
    )
    text = commands.read_text()
    assert "create_hdf5_filter_key" in text and "['demo_1', 'demo_3']" in text
    assert "hdf5_filter_key = 'demosift_keep'" in text


def test_decisions_on_a_dataset_an_earlier_clean_split():
    """Parts split by an earlier run carry parent_episode_id: kept as themselves, not dropped."""
    demos = make_demos(4, 12, seed=1, control_hz=10)
    remove = np.zeros(demos.n_frames, dtype=bool)
    remove[demos.episode_starts[1] + 5 : demos.episode_starts[1] + 7] = True
    source = remove_frames(demos, remove, gaps="split")  # ids 0, 4, 5 (parts of 1), 2, 3
    assert [m.get("parent_episode_id") for m in source.episode_meta] == [None, 1, 1, None, None]
    d = episode_decisions(source, source.select([0, 1, 2, 4]))  # drops id 2 only
    assert d.kept.tolist() == [0, 1, 2, 4]
    assert d.dropped.tolist() == [3]
    assert d.changed.tolist() == []
    # a part split again: changed, and its new parts do not count for the other part
    again = np.zeros(source.n_frames, dtype=bool)
    again[source.episode_starts[2] + 2] = True
    d = episode_decisions(source, remove_frames(source, again, gaps="split"))
    assert d.kept.tolist() == [0, 1, 2, 3, 4]
    assert d.changed.tolist() == [2]
