"""IssueReport ids and tables, and find_issues over the method registry."""

import numpy as np
import pyarrow as pa
import pytest

import demosift
from demosift.clean import IssueReport, JitterCorrection
from demosift.clean.base import SEGMENT_DTYPE
from demosift.clean.coherence import CoherenceFilter
from demosift.clean.issues import METHODS, find_issues, method_class
from demosift.data.synthetic import make_demos
from demosift.errors import ConfigError, DatasetError


@pytest.fixture(scope="module")
def demos():
    return make_demos(8, 25, jitter_std=0.2, seed=0)


def test_every_report_carries_the_ids_of_the_dataset_it_scored(demos):
    subset = demos.select([5, 1, 6])
    jitter = JitterCorrection().score(subset)
    np.testing.assert_array_equal(jitter.ids, subset.frame_ids)
    assert not np.array_equal(jitter.ids, np.arange(subset.n_frames))  # ids, not positions
    cbf = CoherenceFilter(n_jobs=1).score(subset)
    np.testing.assert_array_equal(cbf.ids, subset.episode_ids)
    assert cbf.id_name == "episode_id"


def test_to_table_is_keyed_on_ids_and_round_trips_through_a_file(demos, tmp_path):
    report = JitterCorrection().score(demos.select([2, 3]))
    table = report.to_table()
    assert table.column_names[:3] == ["frame_id", "score", "is_issue"]
    assert table.schema.metadata[b"method"] == b"jitter"
    np.testing.assert_array_equal(table["frame_id"].to_numpy(), report.ids)
    np.testing.assert_array_equal(table["score"].to_numpy(), report.scores)
    delta = report.arrays["delta"]
    assert table["delta"].type == pa.list_(pa.float32(), delta.shape[1])
    np.testing.assert_array_equal(np.stack(table["delta"].to_numpy(zero_copy_only=False)), delta)
    loaded = IssueReport.load(report.save(tmp_path / "r.h5"))
    np.testing.assert_array_equal(loaded.ids, report.ids)
    assert loaded.to_table().equals(table.replace_schema_metadata(table.schema.metadata))


def test_successive_steps_join_on_ids_not_rows(demos):
    """A report on the full dataset and one on a filtered copy line up by frame id."""
    full = JitterCorrection().score(demos)
    kept = demos.select([0, 2, 4, 6])
    later = JitterCorrection(cutoff_hz=0.4).score(kept)
    joined = full.for_ids(later.ids)
    np.testing.assert_array_equal(joined.ids, later.ids)
    np.testing.assert_array_equal(joined.scores, full.scores[np.isin(full.ids, later.ids)])
    with pytest.raises(DatasetError, match="no row for frame_id"):
        later.for_ids(full.ids)
    back = later.reindex(full.ids)
    assert np.isnan(back.scores[~np.isin(full.ids, later.ids)]).all()
    np.testing.assert_array_equal(back.scores[np.isin(full.ids, later.ids)], later.scores)


def test_find_issues_runs_every_named_method_and_joins_them(demos):
    issues = demosift.find_issues(demos, methods={"jitter": {}, "coherence": {"n_jobs": 1}})
    assert list(issues.reports) == ["jitter", "coherence"]
    table = issues.to_table()
    assert table.num_rows == demos.n_frames
    assert table.column_names == [
        "frame_id",
        "episode_id",
        "jitter_score",
        "is_jitter_issue",
        "coherence_score",
        "is_coherence_issue",
    ]
    cbf = issues["coherence"]
    per_frame = np.repeat(cbf.scores, demos.episode_lengths)
    np.testing.assert_array_equal(table["coherence_score"].to_numpy(), per_frame)
    np.testing.assert_array_equal(
        table["is_coherence_issue"].to_numpy(), np.repeat(cbf.is_issue, demos.episode_lengths)
    )
    assert issues.summary()["coherence"]["rows"] == demos.n_episodes


def test_find_issues_refuses_unknown_names_before_any_work(demos):
    with pytest.raises(ConfigError, match="Did you mean 'jitter'"):
        find_issues(demos, methods=["jiter"])
    for name in METHODS:
        assert method_class(name).name == name


def _segmented_report(demos) -> IssueReport:
    """A frame report with one segment in each of episodes 1, 2 and 4 (contract 3)."""
    starts = demos.episode_starts
    segments = np.zeros(3, dtype=SEGMENT_DTYPE)
    planted = [(2, 3, 4, 9.0), (1, 0, 2, 5.0), (4, 5, 3, 2.0)]  # episode, offset, length, score
    for i, (episode, offset, length, score) in enumerate(planted):
        start = int(starts[episode]) + offset
        segments[i] = (episode, start, start + length, score)
    of_frame = np.full(demos.n_frames, -1, dtype=np.int64)
    for i, seg in enumerate(segments):
        of_frame[seg["start"] : seg["stop"]] = i
    report = IssueReport(
        method="low_confidence",
        level="frame",
        scores=np.linspace(0, 1, demos.n_frames),
        is_issue=of_frame >= 0,
        arrays={"segment": of_frame},
        segments=segments,
        ids=demos.frame_ids,
    )
    return report


def test_segments_follow_their_frames_when_episodes_are_dropped(demos):
    report = _segmented_report(demos)
    kept = demos.select([0, 2, 3, 4])  # episode 1 dropped, as coherence filtering would
    sliced = report.for_ids(kept.frame_ids, demos=kept)
    # episode 1's segment is gone; the others moved to their frames' new rows and episodes
    assert len(sliced.segments) == 2
    assert sliced.segments["score"].tolist() == [9.0, 2.0]
    assert sliced.segments["episode"].tolist() == [1, 3]
    for i, seg in enumerate(sliced.segments):
        rows = np.arange(seg["start"], seg["stop"])
        assert (kept.episode_index[rows] == seg["episode"]).all()
        assert (sliced.arrays["segment"][rows] == i).all()
        # the same frames as before, found by id
        old = report.segments[report.segments["score"] == seg["score"]][0]
        was = demos.frame_ids[old["start"] : old["stop"]]
        assert kept.frame_ids[rows].tolist() == was.tolist()
    in_segments = (sliced.segments["stop"] - sliced.segments["start"]).sum()
    assert (sliced.arrays["segment"] >= 0).sum() == in_segments
    # without the dataset the episode numbers are unknown: no segment follows
    assert len(report.for_ids(kept.frame_ids).segments) == 0
    # written back against the full dataset (reindex), they land where they started
    full = sliced.reindex(demos.frame_ids, demos)
    back = report.segments[report.segments["score"] != 5.0]
    assert full.segments.tolist() == back.tolist()
