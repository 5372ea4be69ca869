"""Every validation case: the error names the file, the episode as stored, the frame and key."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

import demosift
from demosift.data.demonstrations import Demonstrations, Episode
from demosift.data.validation import DatasetWarning, check_episode_arrays
from demosift.errors import DatasetError, FormatError


def _write_h5(path, lengths, *, action_dim=2, edit=None):
    """A hand-made robomimic file; ``edit(name, group)`` spoils one episode."""
    rng = np.random.default_rng(0)
    with h5py.File(path, "w") as f:
        for i, t in enumerate(lengths):
            g = f.create_group(f"data/demo_{i}")
            g.attrs["num_samples"] = t
            g["actions"] = rng.uniform(-1, 1, (t, action_dim)).astype(np.float32)
            g["obs/state"] = rng.normal(size=(t, 3)).astype(np.float32)
            if edit is not None:
                edit(f"demo_{i}", g)
    return path


# ------------------------------------------------------------------ in memory
def test_nan_in_actions_names_episode_and_frame():
    actions = np.zeros((20, 2), np.float32)
    actions[13, 1] = np.nan
    with pytest.raises(DatasetError) as exc:
        Demonstrations(actions, [8, 20], source="mem.h5")
    err = exc.value
    assert (err.path, err.episode, err.frame, err.key) == ("mem.h5", "1", 5, "actions")
    assert "file mem.h5, episode 1, frame 5" in str(err)


def test_inf_in_state_names_episode_and_frame():
    state = np.zeros((20, 3), np.float32)
    state[2, 0] = np.inf
    with pytest.raises(DatasetError, match=r"episode 0, frame 2, key 'state'.*NaN or inf"):
        Demonstrations(np.zeros((20, 2)), [8, 20], {"state": state})


def test_empty_episode():
    with pytest.raises(DatasetError, match=r"episode 1: episode is empty"):
        Demonstrations(np.zeros((8, 2)), [4, 4, 8])


def test_ragged_observation_in_memory():
    with pytest.raises(DatasetError, match=r"key 'state'.*19 rows but actions have 20"):
        Demonstrations(np.zeros((20, 2)), [10, 20], {"state": np.zeros((19, 3))})


def test_action_dimension_mismatch_between_episodes():
    eps = [Episode(np.zeros((5, 2))), Episode(np.zeros((5, 2))), Episode(np.zeros((4, 3)))]
    with pytest.raises(DatasetError, match=r"episode 2, key 'actions': action dimension 3"):
        Demonstrations.from_episodes(eps)


def test_actions_outside_bounds_warn_with_counts():
    actions = np.zeros((30, 2), np.float32)
    actions[[3, 4, 25], 0] = 1.5
    actions[25, 1] = -2
    with pytest.warns(DatasetWarning) as record:
        Demonstrations(
            actions, [10, 30], action_low=[-1, -1], action_high=[1, 1], action_names=["x", "y"]
        )
    message = str(record[0].message)
    assert "3 frames have actions outside the declared bounds (x: 3, y: 1)" in message
    assert "first at episode 0, frame 3" in message


def test_check_episode_arrays_direct():
    check_episode_arrays(np.zeros((3, 2)), {"state": np.zeros((3, 1))})
    with pytest.raises(DatasetError, match="episode ep9, key 'state'"):
        check_episode_arrays(np.zeros((3, 2)), {"state": np.zeros((4, 1))}, episode="ep9")
    with pytest.raises(DatasetError, match="must be real numbers"):
        check_episode_arrays(np.array([["a"]]), {})


# ------------------------------------------------------------------ HDF5 files, per episode
def test_hdf5_missing_actions(tmp_path):
    def edit(name, g):
        if name == "demo_4":
            del g["actions"]

    path = _write_h5(tmp_path / "d.h5", [5] * 6, edit=edit)
    with pytest.raises(DatasetError, match=r"episode demo_4, key 'actions': .*no 'actions'") as e:
        demosift.load(path)
    assert str(path) in str(e.value)


def test_hdf5_ragged_per_episode_names_the_stored_episode(tmp_path):
    # demo_3 loses a state row and demo_4 gains one: the totals agree, the episodes do not
    def edit(name, g):
        if name in ("demo_3", "demo_4"):
            t = len(g["actions"]) + (-1 if name == "demo_3" else 1)
            del g["obs/state"]
            g["obs/state"] = np.zeros((t, 3), np.float32)

    path = _write_h5(tmp_path / "d.h5", [6] * 8, edit=edit)
    with pytest.raises(DatasetError, match=r"episode demo_3, key 'state'.*5 frames but actions"):
        demosift.load(path)


def test_hdf5_nan_names_demo_and_frame(tmp_path):
    def edit(name, g):
        if name == "demo_7":
            a = g["actions"][()]
            a[4, 0] = np.nan
            g["actions"][...] = a

    path = _write_h5(tmp_path / "d.h5", [3, 12, 5, 9, 4, 8, 6, 10, 3, 5, 7], edit=edit)
    with pytest.raises(DatasetError) as exc:
        demosift.load(path)
    assert exc.value.episode == "demo_7" and exc.value.frame == 4
    assert "NaN or inf" in str(exc.value)


def test_hdf5_nan_in_state(tmp_path):
    def edit(name, g):
        if name == "demo_10":
            s = g["obs/state"][()]
            s[2, 1] = np.inf
            g["obs/state"][...] = s

    path = _write_h5(tmp_path / "d.h5", [4] * 12, edit=edit)
    with pytest.raises(DatasetError, match=r"episode demo_10, frame 2, key 'state'"):
        demosift.load(path)


def test_hdf5_empty_episode(tmp_path):
    path = _write_h5(tmp_path / "d.h5", [4, 4, 0, 4])
    with pytest.raises(DatasetError, match=r"episode demo_2: episode is empty"):
        demosift.load(path)


def test_hdf5_action_dimension_mismatch(tmp_path):
    def edit(name, g):
        if name == "demo_5":
            del g["actions"]
            g["actions"] = np.zeros((4, 3), np.float32)

    path = _write_h5(tmp_path / "d.h5", [4] * 7, edit=edit)
    with pytest.raises(DatasetError, match=r"episode demo_5, key 'actions': actions have 3 dim"):
        demosift.load(path)


def test_hdf5_missing_observation_key(tmp_path):
    def edit(name, g):
        if name == "demo_1":
            del g["obs/state"]

    path = _write_h5(tmp_path / "d.h5", [4] * 3, edit=edit)
    with pytest.raises(DatasetError, match=r"episode demo_1: obs keys differ.*missing \['state'\]"):
        demosift.load(path)


def test_hdf5_num_samples_mismatch_warns(tmp_path):
    def edit(name, g):
        g.attrs["num_samples"] = 99

    path = _write_h5(tmp_path / "d.h5", [4] * 2, edit=edit)
    with pytest.warns(DatasetWarning, match="num_samples = 99"):
        demosift.load(path)


def test_hdf5_out_of_bounds_warns_once_loaded(tmp_path):
    demos = Demonstrations(
        np.full((6, 1), 0.5, np.float32), [3, 6], action_low=[-1], action_high=[1]
    )
    path = demos.save(tmp_path / "d.h5")
    with h5py.File(path, "r+") as f:
        f["data/demo_1/actions"][2, 0] = 3.0
    with pytest.raises(FormatError, match="edited by another tool"):
        demosift.load(path)  # demosift's checksum notices the edit
    with h5py.File(path, "r+") as f:
        del f["data/demo_1/actions"].attrs["demosift_crc32"]  # the edit was meant
    with pytest.warns(DatasetWarning, match=r"1 frames .* first at episode 1 \(demo_1\), frame 2"):
        demosift.load(path)


# ------------------------------------------------------------------ unknown and corrupt files
def test_not_hdf5_with_h5_extension(tmp_path):
    path = tmp_path / "fake.h5"
    path.write_text("this is not HDF5\n")
    with pytest.raises(FormatError, match="not a readable HDF5 file") as exc:
        demosift.load(path)
    assert str(path) in str(exc.value)


def test_truncated_hdf5(tmp_path, small_demos):
    path = small_demos.save(tmp_path / "d.h5")
    data = path.read_bytes()
    cut = tmp_path / "cut.h5"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError, match="truncated") as exc:
        demosift.load(cut)
    assert str(cut) in str(exc.value)


def test_corrupt_image_chunk_is_named_when_read(tmp_path, small_demos):
    path = small_demos.save(tmp_path / "d.h5")
    with h5py.File(path, "r") as f:
        info = f["data/demo_6/obs/image"].id.get_chunk_info(0)
    raw = bytearray(path.read_bytes())
    raw[info.byte_offset : info.byte_offset + info.size] = b"\xff" * info.size
    path.write_bytes(bytes(raw))
    demos = demosift.load(path)  # images are lazy: opening still works
    start = int(demos.episode_starts[6])
    with pytest.raises(FormatError, match=r"episode demo_6, key 'image': cannot read frames"):
        demos.observations["image"][start]


def test_hdf5_without_data_group(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f["something"] = np.zeros(3)
    with pytest.raises(FormatError, match="no 'data' group"):
        demosift.load(path)


def test_scores_file_gets_a_hint(tmp_path):
    path = tmp_path / "scores.h5"
    with h5py.File(path, "w") as f:
        f["report/scores"] = np.zeros(3)
    with pytest.raises(FormatError, match="scores file"):
        demosift.load(path)


def test_hdf5_without_episodes(tmp_path):
    path = tmp_path / "empty.h5"
    with h5py.File(path, "w") as f:
        f.create_group("data")
    with pytest.raises(DatasetError, match="no episodes"):
        demosift.load(path)


def test_corrupt_npz(tmp_path, small_demos):
    path = small_demos.save(tmp_path / "d.npz")
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(FormatError, match=str(path)):
        demosift.load(path)


def test_unknown_file_kind(tmp_path):
    path = tmp_path / "notes.txt"
    path.write_text("hello")
    with pytest.raises(FormatError, match="not a dataset demosift can read"):
        demosift.load(path)
    with pytest.raises(FormatError, match="no such file"):
        demosift.load(tmp_path / "missing.h5")
    with pytest.raises(FormatError, match="not a dataset demosift can read.*directory"):
        demosift.load(tmp_path)


def test_hdf5_content_with_another_extension_is_detected(tmp_path, small_demos):
    path = small_demos.save(tmp_path / "d.h5")
    other = tmp_path / "d.dat"
    other.write_bytes(path.read_bytes())
    assert demosift.data.detect_format(other) == "hdf5"
    assert demosift.load(other).n_episodes == small_demos.n_episodes
