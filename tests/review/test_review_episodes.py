"""`demosift review SCORES --episode-scores COHERENCE`: flagged episodes first, whole.

The scores are made as a user makes them: `demosift score` (low-confidence, real fold
policies) and `demosift score --method coherence` (the episode rule of `clean --auto
--coherent-episodes`) on a dataset with two planted demonstrations of another goal; the app
runs as a real server process.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from review_data import ReviewServer

from demosift.clean.base import IssueReport
from demosift.data.demonstrations import Demonstrations

PLANTED = (4, 9)
LENGTH = 25


def wrong_goal_demos(n_episodes=16, seed=0) -> Demonstrations:
    """Two operators follow one path with noise; the planted episodes head elsewhere."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, LENGTH)
    states, actions = [], []
    for i in range(n_episodes):
        path = np.stack([t, t**2, np.zeros_like(t), np.sin(3 * t)], axis=1)
        if i in PLANTED:
            path[:, 2] = 1.5 * (t + 0.3) * (-1) ** i
        states.append(path + rng.normal(0, 0.05, path.shape))
        step = np.diff(path[:, 1:3], axis=0, append=path[-1:, 1:3])
        actions.append(np.tanh(step * 20) + rng.normal(0, 0.02, (LENGTH, 2)))
    return Demonstrations(
        actions=np.concatenate(actions).astype(np.float32),
        episode_ends=np.cumsum([LENGTH] * n_episodes),
        observations={"state": np.concatenate(states).astype(np.float32)},
        episode_meta=[{"operator": f"op{i % 2}"} for i in range(n_episodes)],
    )


@pytest.fixture(scope="module")
def scored(tmp_path_factory, run_cli) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("episodes")
    data = wrong_goal_demos().save(folder / "demos.npz")
    lcc, coherence = folder / "scores.h5", folder / "coherence.h5"
    assert run_cli(["score", data, "-o", lcc, "--folds", "3", "--iterations", "40"]) == 0
    assert run_cli(["score", data, "-o", coherence, "--method", "coherence"]) == 0
    return {"data": data, "lcc": lcc, "coherence": coherence}


def test_score_method_coherence_writes_an_episode_report_keyed_on_episode_ids(scored):
    report = IssueReport.load(scored["coherence"])
    assert report.method == "coherence" and report.level == "episode"
    assert set(np.flatnonzero(report.is_issue)) == set(PLANTED)
    assert report.ids.tolist() == list(range(16))
    assert np.isfinite(report.arrays["null_p_value"]).all()


def test_flagged_episodes_come_first_whole_in_a_real_server(scored):
    report = IssueReport.load(scored["coherence"])
    p = report.arrays["null_p_value"]
    srv = ReviewServer(str(scored["lcc"]), "--episode-scores", str(scored["coherence"]))
    try:
        assert "2 whole episode(s) flagged by the coherence report" in "".join(srv.lines)
        with srv.client("tab") as c:
            session = c.get("/api/session").json()
            queue = c.get("/api/queue", params={"limit": 2000}).json()
            assert session["n_episode_items"] == 2
            assert queue["kind"][:2] == ["episode", "episode"]
            assert "episode" not in queue["kind"][2:]
            first = sorted(PLANTED, key=lambda e: p[e])  # the most improbable first
            assert queue["episode"][:2] == first
            assert queue["start"][:2] == [0, 0] and queue["stop"][:2] == [LENGTH, LENGTH]
            # the rest of the queue lies outside the flagged episodes
            assert not set(queue["episode"][2:]) & set(PLANTED)
            item = c.get("/api/items/0").json()
            assert item["flagged_by"] == "coherence"
            assert item["p_value"] == pytest.approx(p[first[0]], rel=1e-6)
            frame = c.get(f"/api/frames/{first[0] * LENGTH + 3}").json()
            assert frame["item"]["kind"] == "episode" and frame["rank"] == 3
            assert sum(n["in_item"] for n in frame["neighbours"]) == LENGTH
            batch = [{"episode": first[0], "frame": t, "decision": "remove"} for t in range(LENGTH)]
            saved = c.post("/api/corrections/batch", json={"items": batch})
            assert saved.status_code == 200 and saved.json()["reviewed"] == LENGTH
    finally:
        srv.stop()


def test_without_episode_scores_the_queue_is_unchanged(scored):
    from demosift.review.session import ReviewSession

    plain = ReviewSession.open(scored["lcc"], corrections=scored["lcc"].with_suffix(".a.sqlite"))
    both = ReviewSession.open(
        scored["lcc"],
        corrections=scored["lcc"].with_suffix(".b.sqlite"),
        episode_scores=scored["coherence"],
    )
    try:
        assert "episode" not in plain.item_kind.tolist()
        outside = ~np.isin(plain.episode_of[plain.item_start], PLANTED)
        # the other items keep their order after the episode items
        np.testing.assert_array_equal(both.item_start[2:], plain.item_start[outside])
    finally:
        plain.close()
        both.close()


def test_a_frame_report_or_another_datasets_report_is_one_clear_error(
    scored, tmp_path, capsys, run_cli
):
    args = ["review", scored["lcc"], "--port", "0"]
    assert run_cli([*args, "--episode-scores", scored["lcc"]]) == 2
    err = capsys.readouterr().err
    assert "episode-level report" in err and "Traceback" not in err
    other = wrong_goal_demos(n_episodes=12, seed=1).save(tmp_path / "other.npz")
    assert run_cli(["score", other, "-o", tmp_path / "other.h5", "--method", "coherence"]) == 0
    capsys.readouterr()
    assert run_cli([*args, "--episode-scores", tmp_path / "other.h5"]) == 2
    err = capsys.readouterr().err
    assert "different dataset" in err and "--method coherence" in err
