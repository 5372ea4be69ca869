"""What a LeRobot or robomimic user meets: control rates, NaN-free annotations, fps, grouping."""

from __future__ import annotations

import json
import shutil
import warnings

import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from tests.shared_paths import LEROBOT_FIXTURES

import demosift
from demosift.clean import LowConfidenceCorrection
from demosift.data.synthetic import make_demos
from demosift.data.validation import DatasetWarning
from demosift.errors import FormatError

FIXTURES = LEROBOT_FIXTURES
V3 = FIXTURES / "images_parquet"


def _robomimic(path, **attrs):
    rng = np.random.default_rng(0)
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        for k, v in attrs.items():
            data.attrs[k] = v
        for i, t in enumerate([6, 9]):
            g = data.create_group(f"demo_{i}")
            g.attrs["num_samples"] = t
            g["actions"] = rng.normal(size=(t, 3))
            g["obs/eef"] = rng.normal(size=(t, 3))
    return path


def test_control_rate_from_robosuite_env_args(tmp_path):
    env_args = {"env_name": "Lift", "type": 1, "env_kwargs": {"control_freq": 20}}
    path = _robomimic(tmp_path / "a.hdf5", env_args=json.dumps(env_args))
    assert demosift.load(path).control_hz == 20.0


@pytest.mark.parametrize("name", ["control_freq", "control_hz", "fps"])
def test_control_rate_from_data_attributes(tmp_path, name):
    path = _robomimic(tmp_path / "a.hdf5", **{name: 15})
    assert demosift.load(path).control_hz == 15.0


def test_control_rate_unknown_stays_unknown(tmp_path):
    path = _robomimic(tmp_path / "a.hdf5", env_args=json.dumps({"env_name": "Lift"}))
    assert demosift.load(path).control_hz is None


def test_nan_annotations_are_written_as_value_and_mask(tmp_path):
    demos = make_demos(4, 10, n_operators=2, seed=0, control_hz=10)
    cv = np.linspace(0, 1, demos.n_frames)
    cv[[0, 3, 17]] = np.nan
    preds = np.ones((demos.n_frames, demos.action_dim))
    preds[5] = np.nan
    out = demos.with_annotations(cv_error=cv, heldout_predictions=preds).save(tmp_path / "lr")
    table = pq.read_table(out / "data/chunk-000/file-000.parquet")
    for name in ("cv_error", "heldout_predictions"):
        column = table.column(name).combine_chunks()
        values = np.asarray((column.flatten() if name != "cv_error" else column).to_numpy())
        assert not np.isnan(values).any()
        assert table.column(name).null_count == 0
        assert name + ".valid" in table.column_names
    valid = np.asarray(table.column("cv_error.valid").to_pylist())
    assert valid.sum() == demos.n_frames - 3 and not valid[[0, 3, 17]].any()
    back = demosift.load(out)
    assert set(back.annotations) == {"cv_error", "heldout_predictions", "mistake"}
    np.testing.assert_array_equal(back.annotations["cv_error"], cv)  # NaN where it was
    np.testing.assert_array_equal(back.annotations["heldout_predictions"], preds)


def test_fps_keeps_the_sources_type(tmp_path):
    root = shutil.copytree(V3, tmp_path / "src")
    for p in root.rglob("*"):
        p.chmod(0o755 if p.is_dir() else 0o644)
    out = demosift.load(root).save(tmp_path / "int")
    assert json.loads((out / "meta/info.json").read_text())["fps"] == 10
    assert isinstance(json.loads((out / "meta/info.json").read_text())["fps"], int)
    info = json.loads((root / "meta/info.json").read_text())
    info["fps"] = 10.0
    (root / "meta/info.json").write_text(json.dumps(info))
    out = demosift.load(root).save(tmp_path / "float")
    assert isinstance(json.loads((out / "meta/info.json").read_text())["fps"], float)


def test_non_integer_rate_is_written_exactly_and_said(tmp_path):
    demos = make_demos(3, 8, seed=0)  # the simulator's 1 / 0.35 Hz
    with pytest.warns(DatasetWarning, match="LeRobot types fps as an integer"):
        out = demos.save(tmp_path / "sim")
    fps = json.loads((out / "meta/info.json").read_text())["fps"]
    assert fps == pytest.approx(1 / 0.35)
    assert demosift.load(out).control_hz == pytest.approx(1 / 0.35)


def _strip_demosift_metadata(root):
    """What lerobot's delete_episodes / split_dataset leave: no demosift.json, no meta column."""
    (root / "meta/demosift.json").unlink()
    path = next((root / "meta/episodes").rglob("*.parquet"))
    table = pq.read_table(path)
    pq.write_table(table.drop_columns(["demosift/meta", "demosift/episode_id"]), path)


def test_operator_survives_losing_demosift_metadata(tmp_path):
    demos = make_demos(6, 10, n_operators=3, seed=1, control_hz=10)
    out = demos.save(tmp_path / "lr")
    _strip_demosift_metadata(out)
    with pytest.warns(DatasetWarning, match="edited by another tool"):
        back = demosift.load(out)
    assert np.array_equal(back.frame_ids, demos.frame_ids)
    assert [m["operator"] for m in back.episode_meta] == [m["operator"] for m in demos.episode_meta]
    assert "demosift.operator" not in back.annotations


def test_episode_ids_and_split_parents_survive_losing_demosift_metadata(tmp_path):
    from demosift.data.gaps import remove_frames

    demos = make_demos(6, 12, n_operators=2, seed=1, control_hz=10).select([1, 3, 4, 5])
    remove = np.zeros(demos.n_frames, dtype=bool)
    remove[demos.episode_starts[1] + 5 : demos.episode_starts[1] + 7] = True  # split episode 3
    split = remove_frames(demos, remove, gaps="split")
    assert any("parent_episode_id" in m for m in split.episode_meta)
    out = split.save(tmp_path / "lr")
    _strip_demosift_metadata(out)
    with pytest.warns(DatasetWarning, match="edited by another tool"):
        back = demosift.load(out)
    # the ids are the written ones, not positions (lerobot renumbers episodes 0..)
    assert np.array_equal(back.episode_ids, split.episode_ids)
    assert not np.array_equal(back.episode_ids, np.arange(back.n_episodes))
    assert np.array_equal(back.frame_ids, split.frame_ids)
    for ours, theirs in zip(back.episode_meta, split.episode_meta):
        for key in ("parent_episode_id", "parent_frames", "operator"):
            assert ours.get(key) == theirs.get(key), key
    assert not {k for k in back.annotations if k.startswith("demosift.")}


def test_ids_repeated_by_a_merge_are_replaced_and_said(tmp_path):
    out = make_demos(3, 10, seed=1, control_hz=10).save(tmp_path / "lr")
    _strip_demosift_metadata(out)
    path = out / "data/chunk-000/file-000.parquet"
    table = pq.read_table(path)
    for name in ("demosift.frame_id", "demosift.episode_id"):
        i = table.column_names.index(name)
        table = table.set_column(i, name, pa.array(np.zeros(table.num_rows, dtype=np.int64)))
    pq.write_table(table, path)  # what merging two datasets of separate origins gives
    with pytest.warns(DatasetWarning, match="frame ids repeat"):
        back = demosift.load(out)
    assert np.array_equal(back.frame_ids, np.arange(back.n_frames))
    assert np.array_equal(back.episode_ids, np.arange(3))


def test_a_lost_metadata_file_alone_is_an_error(tmp_path):
    out = make_demos(3, 10, seed=1, control_hz=10).save(tmp_path / "lr")
    (out / "meta/demosift.json").unlink()  # meta/episodes still demosift's: a lost file
    with pytest.raises(FormatError, match="lost its metadata"):
        demosift.load(out)


def test_missing_grouping_metadata_is_said(tmp_path):
    demos = make_demos(6, 10, n_operators=1, seed=1, control_hz=10)
    demos = demos.with_meta(episode_meta=[{**m, "operator": None} for m in demos.episode_meta])
    lcc = LowConfidenceCorrection(
        n_folds=2, holdout_test_fold=False, train_kwargs={"iterations": 5}
    )
    with pytest.warns(DatasetWarning, match="6 of 6 episodes have no 'operator'"):
        lcc.score(demos)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DatasetWarning)
        LowConfidenceCorrection(
            n_folds=2, holdout_test_fold=False, group_by=None, train_kwargs={"iterations": 5}
        ).score(demos)


def test_task_from_frames_when_episodes_have_no_tasks_column(tmp_path):
    root = shutil.copytree(V3, tmp_path / "src")
    for p in root.rglob("*"):
        p.chmod(0o755 if p.is_dir() else 0o644)
    path = next((root / "meta/episodes").rglob("*.parquet"))
    pq.write_table(pq.read_table(path).drop_columns(["tasks"]), path)
    demos = demosift.load(root)
    assert {t for m in demos.episode_meta for t in m["tasks"]} == {"push the part out"}
