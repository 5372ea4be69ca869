import numpy as np
import pytest

from demosift.clean.corrections import Correction, Corrections, dataset_info, write_json
from demosift.clean.treatments import (
    CorrectionsExpert,
    Expert,
    apply_treatment,
    remove_flagged,
    remove_selected,
    replace_with_expert,
    replace_with_robot,
)
from demosift.data.synthetic import make_demos
from demosift.errors import ConfigError, DatasetError


@pytest.fixture
def demos():
    return make_demos(5, 12, seed=7)


@pytest.fixture
def flagged(demos):
    mask = np.zeros(demos.n_frames, dtype=bool)
    mask[[0, 3, 4, 20, 59]] = True  # episode 0 frames 0,3,4; episode 1 frame 8; episode 4 frame 11
    return mask


def _snapshot(demos):
    return demos.actions.copy(), {k: np.array(v) for k, v in demos.annotations.items()}


def _assert_unchanged(demos, snap):
    actions, annotations = snap
    assert np.array_equal(demos.actions, actions)
    assert set(demos.annotations) == set(annotations)
    for k, v in annotations.items():
        assert np.array_equal(demos.annotations[k], v)


def test_remove_drops_exactly_the_flagged_frames(demos, flagged):
    snap = _snapshot(demos)
    with pytest.warns(UserWarning, match="joined up"):  # the old behaviour, for comparison
        out, info = remove_flagged(demos, flagged, gaps="join")
    _assert_unchanged(demos, snap)
    assert info["frames_removed"] == 5 and info["episodes_removed"] == 0
    assert out.n_frames == demos.n_frames - 5
    np.testing.assert_array_equal(out.actions, demos.actions[~flagged])
    np.testing.assert_array_equal(out.frames("state"), demos.frames("state")[~flagged])
    np.testing.assert_array_equal(out.episode_lengths, [9, 11, 12, 12, 11])


def test_remove_whole_episode_drops_it(demos):
    mask = np.zeros(demos.n_frames, dtype=bool)
    mask[12:24] = True
    out, info = remove_flagged(demos, mask)
    assert info["episodes_removed"] == 1 and out.n_episodes == 4


def test_select_removes_only_what_the_reviewer_chooses(demos, flagged):
    snap = _snapshot(demos)
    asked = []

    def reviewer(d, rows):
        asked.append(rows.copy())
        return rows % 2 == 0  # remove the even rows among the flagged ones

    out, info = remove_selected(demos, flagged, reviewer)
    _assert_unchanged(demos, snap)
    np.testing.assert_array_equal(asked[0], [0, 3, 4, 20, 59])
    removed = np.zeros(demos.n_frames, dtype=bool)
    removed[[0, 4, 20]] = True
    np.testing.assert_array_equal(out.actions, demos.actions[~removed])
    assert info["frames_flagged"] == 5 and info["frames_removed"] == 3
    with pytest.raises(ConfigError, match="boolean array"):
        remove_selected(demos, flagged, lambda d, rows: [1] * len(rows))
    with pytest.raises(ConfigError, match="reviewer"):
        remove_selected(demos, flagged, None)


def test_robot_takes_the_heldout_prediction_on_flagged_frames_only(demos, flagged):
    snap = _snapshot(demos)
    preds = np.clip(-demos.actions.astype(np.float64) * 0.5 + 0.1, -1, 1)
    preds[~flagged] = np.nan  # unflagged frames must never be read
    out, info = replace_with_robot(demos, flagged, preds)
    _assert_unchanged(demos, snap)
    np.testing.assert_allclose(out.actions[flagged], preds[flagged].astype(np.float32))
    np.testing.assert_array_equal(out.actions[~flagged], demos.actions[~flagged])
    np.testing.assert_array_equal(out.annotations["original_actions"], demos.actions)
    assert info["frames_flagged"] == 5 and info["frames_changed"] == 5
    assert out.provenance[-1]["treatment"] == "robot"


class OracleExpert:
    """A stand-in oracle: the expert control is a fixed function of the state."""

    def correct(self, demos, rows):
        return np.tanh(demos.frames("state")[rows, :2])


def test_expert_replaces_flagged_frames_with_its_controls(demos, flagged):
    expert = OracleExpert()
    assert isinstance(expert, Expert)
    snap = _snapshot(demos)
    out, info = replace_with_expert(demos, flagged, expert)
    _assert_unchanged(demos, snap)
    expected = np.tanh(demos.frames("state")[flagged, :2]).astype(np.float32)
    np.testing.assert_allclose(out.actions[flagged], expected)
    np.testing.assert_array_equal(out.actions[~flagged], demos.actions[~flagged])
    assert out.n_frames == demos.n_frames


def test_expert_controls_are_checked_and_clipped(demos, flagged):
    class Wild:
        def correct(self, demos, rows):
            out = np.full((len(rows), 2), 5.0)
            return out

    out, info = replace_with_expert(demos, flagged, Wild())
    assert info["clipped"] == 5 and np.all(out.actions[flagged] == 1.0)

    class Broken:
        def correct(self, demos, rows):
            out = np.zeros((len(rows), 2))
            out[1] = np.nan
            return out

    with pytest.raises(DatasetError, match="episode 0.*frame 3"):
        replace_with_expert(demos, flagged, Broken())
    with pytest.raises(ConfigError, match="shape"):
        replace_with_expert(demos, flagged, type("W", (), {"correct": lambda s, d, r: [[0.0]]})())
    with pytest.raises(ConfigError, match="PartExtractionExpert"):
        replace_with_expert(demos, flagged, None)


def _corrections(demos):
    items = [
        Correction(0, 3, "correct", (0.25, -0.5), reviewer="ana"),
        Correction(0, 4, "remove", reviewer="ana"),
        Correction(1, 8, "keep", reviewer="ana"),
        Correction(2, 5, "correct", (0.9, 0.9), reviewer="ana"),  # frame 29: not flagged
    ]
    return Corrections(items, dataset_info(demos))


def test_corrections_expert_applies_a_reviewers_file(demos, flagged, tmp_path):
    path = write_json(_corrections(demos), tmp_path / "corrections.json")
    expert = CorrectionsExpert(path)
    snap = _snapshot(demos)
    out, info = replace_with_expert(demos, flagged, expert)
    _assert_unchanged(demos, snap)
    # frame (0, 3) corrected; (0, 4) removed; (1, 8) kept; 0 and 59 unreviewed; (2, 5) ignored
    assert out.n_frames == demos.n_frames - 1
    assert out.episode_lengths[:2].tolist() == [4, 7]  # split at the removed frame
    assert [m["parent_frames"] for m in out.episode_meta[:2]] == [[0, 4], [5, 12]]
    np.testing.assert_allclose(out.actions[3], [0.25, -0.5])
    keep = np.ones(demos.n_frames, dtype=bool)
    keep[4] = False
    untouched = keep.copy()
    untouched[3] = False
    np.testing.assert_array_equal(out.actions[untouched[keep]], demos.actions[untouched])
    assert info["decisions"] == {"correct": 1, "remove": 1, "keep": 1, "unreviewed": 2}
    assert info["decisions_on_unflagged_frames"] == 1
    assert info["frames_removed"] == 1


def test_corrections_file_as_select_reviewer(demos, flagged):
    out, info = remove_selected(demos, flagged, CorrectionsExpert(_corrections(demos)))
    assert out.n_frames == demos.n_frames - 1
    np.testing.assert_array_equal(out.actions, np.delete(demos.actions, 4, axis=0))


def test_corrections_for_another_dataset_are_refused(demos, flagged):
    other = make_demos(5, 12, seed=8)
    expert = CorrectionsExpert(_corrections(other))
    with pytest.raises(DatasetError, match="different dataset"):
        replace_with_expert(demos, flagged, expert)


def test_apply_treatment_dispatch(demos, flagged):
    out, info = apply_treatment("none", demos, flagged)
    assert out is demos and info == {"treatment": "none"}
    out, info = apply_treatment("remove", demos, flagged, reason="test")
    assert info["treatment"] == "remove" and out.provenance[-1]["reason"] == "test"
    with pytest.raises(ConfigError, match="Did you mean 'robot'"):
        apply_treatment("robt", demos, flagged)
    with pytest.raises(ConfigError, match="held-out"):
        apply_treatment("robot", demos, flagged)
