"""The review server's JSON API, endpoint by endpoint, with the bad inputs it must refuse."""

from __future__ import annotations

import io
import json
import sqlite3
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from demosift.clean.base import IssueReport
from demosift.clean.corrections import load_corrections
from demosift.data.synthetic import make_demos
from demosift.errors import DatasetError, FormatError
from demosift.review.server import create_app
from demosift.review.session import ReviewSession, default_corrections_path

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # starlette's note about httpx versions
    from fastapi.testclient import TestClient

from review_data import Scored, make_scored

TOKEN = "test-token"
AUTH = {"X-Review-Token": TOKEN, "X-Review-Client": "tab-a"}


@pytest.fixture
def session(scored: Scored):
    s = ReviewSession.open(scored.scores, reviewer="ana")
    yield s
    s.close()


@pytest.fixture
def client(session: ReviewSession):
    with TestClient(create_app(session, token=TOKEN), base_url="http://127.0.0.1") as c:
        yield c


def db_state(path: Path) -> tuple[list, int]:
    conn = sqlite3.connect(path)
    try:
        rows = conn.execute("SELECT * FROM corrections ORDER BY episode, frame").fetchall()
        n_journal = conn.execute("SELECT COUNT(*) FROM journal").fetchone()[0]
    finally:
        conn.close()
    return rows, n_journal


def first_flagged(client: TestClient) -> dict:
    page = client.get("/api/flagged?limit=3").json()
    return {"episode": page["episode"][0], "frame": page["frame"][0], "row": page["row"][0]}


# ---------------------------------------------------------------------- page and static files
def test_page_and_static_files_are_served_with_a_strict_policy(client):
    page = client.get("/")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert "script-src 'self'" in page.headers["content-security-policy"]
    assert '<script src="/static/app.js"' in page.text
    js = client.get("/static/app.js")
    assert js.status_code == 200 and "X-Review-Token" in js.text
    assert client.get("/static/style.css").status_code == 200
    assert client.get("/favicon.ico").status_code == 204


@pytest.mark.parametrize(
    "url",
    [
        "/static/../pyproject.toml",
        "/static/%2e%2e/server.py",
        "/static/..%2fserver.py",
        "/static/%2e%2e%2f%2e%2e%2fclean/corrections.py",
        "/static//etc/passwd",
        "/api/frames/..%2f..%2fetc%2fpasswd",
        "/api/frames/1%2f..%2f2/image.png",
        "/api/episodes/0/path.png/../../../../etc/passwd",
    ],
)
def test_path_tricks_are_refused(client, url):
    res = client.get(url)
    assert 400 <= res.status_code < 500
    assert "error" in res.json()
    assert "import" not in res.text and "root:" not in res.text


def test_foreign_host_header_is_refused(client):
    # a page on another site resolving its name to 127.0.0.1 (DNS rebinding) gets nothing
    res = client.get("/api/session", headers={"Host": "evil.example"})
    assert res.status_code == 400


# ---------------------------------------------------------------------- reads
def test_session_summary(client, scored):
    s = client.get("/api/session").json()
    assert s["n_frames"] == 960 and s["n_episodes"] == 24
    assert s["n_flagged"] == int(scored.report.is_issue.sum()) > 0
    assert s["reviewed"] == 0 and s["journal_id"] == 0
    assert s["action_low"] == [-1.0, -1.0] and s["action_high"] == [1.0, 1.0]
    assert s["has_image"] and s["has_policy"] and s["path_source"] == "state[:2]"
    assert s["threshold"] == pytest.approx(scored.report.info["threshold"])
    top = int(np.argmax(np.where(scored.report.is_issue, scored.report.scores, -1)))
    assert s["resume_row"] == top  # nothing reviewed yet: start at the highest error


def test_flagged_order_is_highest_score_first_and_pages_join_up(client, session, scored):
    full = client.get("/api/flagged?limit=2000").json()
    flagged = np.flatnonzero(scored.report.is_issue)
    assert sorted(full["row"]) == flagged.tolist()
    assert np.all(np.diff(scored.report.scores[full["row"]]) <= 0)
    assert full["total"] == len(flagged)
    rows = []
    for offset in range(0, full["total"], 7):
        page = client.get(f"/api/flagged?offset={offset}&limit=7").json()
        assert page["offset"] == offset
        rows += page["row"]
    assert rows == full["row"]
    ep, fr = session.demos.locate(np.asarray(full["row"]))
    assert full["episode"] == ep.tolist() and full["frame"] == fr.tolist()


@pytest.mark.parametrize(
    ("query", "status"),
    [("offset=-1", 400), ("limit=0", 400), ("limit=100000", 400), ("limit=ten", 422)],
)
def test_flagged_bad_pages(client, query, status):
    res = client.get(f"/api/flagged?{query}")
    assert res.status_code == status and res.json()["error"]


def test_frame_details_match_the_dataset_and_scores(client, scored):
    demos = make_demos(n_episodes=24, length=40, image_size=32, outlier_fraction=0.1, seed=0)
    row = first_flagged(client)["row"]
    f = client.get(f"/api/frames/{row}").json()
    assert f["row"] == row and f["flagged"] and f["rank"] == 0
    ep, fr = demos.locate(row)
    assert (f["episode"], f["frame"], f["episode_length"]) == (int(ep), int(fr), 40)
    np.testing.assert_allclose(f["demonstrated"], demos.actions[row], atol=1e-6)
    preds = scored.report.arrays["heldout_predictions"][row]
    np.testing.assert_allclose(f["policy"], preds, atol=1e-5)
    assert f["cv_error"] == pytest.approx(scored.report.arrays["cv_error"][row])
    assert f["fold"] == int(scored.report.arrays["fold"][row])
    assert f["correction"] is None and f["meta"]["operator"] == "op0"
    frames = [n["frame"] for n in f["neighbours"]]
    assert fr in frames and frames == sorted(frames) and len(frames) <= 9
    assert all(0 <= n < 40 for n in frames)


@pytest.mark.parametrize(("row", "status"), [(-1, 404), (960, 404), (10**12, 404), ("x", 422)])
def test_unknown_frames_are_404(client, row, status):
    for url in (f"/api/frames/{row}", f"/api/frames/{row}/image.png"):
        res = client.get(url)
        assert res.status_code == status, url
        assert res.json()["error"]


def test_frame_image_is_the_stored_pixels(client):
    demos = make_demos(n_episodes=24, length=40, image_size=32, outlier_fraction=0.1, seed=0)
    res = client.get("/api/frames/123/image.png")
    assert res.status_code == 200 and res.headers["content-type"] == "image/png"
    assert "max-age" in res.headers["cache-control"]
    pixels = np.asarray(Image.open(io.BytesIO(res.content)))
    np.testing.assert_array_equal(pixels, demos.observations["image"][123])


def test_state_plot_stands_in_when_there_are_no_images(tmp_path):
    s = make_scored(tmp_path, image_size=None)
    session = ReviewSession.open(s.scores)
    try:
        with TestClient(create_app(session, token=TOKEN), base_url="http://127.0.0.1") as c:
            assert c.get("/api/session").json()["has_image"] is False
            res = c.get("/api/frames/5/image.png")
            img = Image.open(io.BytesIO(res.content))
            assert res.status_code == 200 and img.size == (256, 256)
            # the plot differs between frames whose states differ
            assert res.content != c.get("/api/frames/25/image.png").content
    finally:
        session.close()


def test_episode_and_its_path_picture(client, scored):
    ep = client.get("/api/episodes/2").json()
    flagged = np.flatnonzero(scored.report.is_issue[80:120])
    assert ep == {
        "episode": 2,
        "start_row": 80,
        "length": 40,
        "flagged_frames": flagged.tolist(),
        "meta": ep["meta"],
    }
    plain = client.get("/api/episodes/2/path.png")
    marked = client.get("/api/episodes/2/path.png?mark=5&size=200")
    assert plain.status_code == marked.status_code == 200
    img = np.asarray(Image.open(io.BytesIO(marked.content)).convert("RGB")).astype(int)
    assert img.shape == (200, 200, 3)
    red = (img[:, :, 0] > 180) & (img[:, :, 1] < 90) & (img[:, :, 2] < 90)
    assert red.sum() > 20  # the marked frame's red dot
    unmarked = np.asarray(Image.open(io.BytesIO(plain.content)).convert("RGB")).astype(int)
    assert ((unmarked[:, :, 0] > 180) & (unmarked[:, :, 1] < 90)).sum() == 0
    assert len(flagged) > 0  # the fixture flags frames in episode 2: the blue check always runs
    blue = (img[:, :, 2] > 140) & (img[:, :, 0] < 90)
    assert blue.sum() > 20  # flagged frames circled in blue
    unmarked_blue = (unmarked[:, :, 2] > 140) & (unmarked[:, :, 0] < 90)
    assert unmarked_blue.sum() > 20  # circled whether or not a frame is marked


@pytest.mark.parametrize(
    ("url", "status"),
    [
        ("/api/episodes/24", 404),
        ("/api/episodes/-1", 404),
        ("/api/episodes/0/path.png?mark=40", 400),
        ("/api/episodes/0/path.png?size=5000", 400),
        ("/api/episodes/99/path.png", 404),
        ("/api/episodes/zero", 422),
    ],
)
def test_bad_episode_requests(client, url, status):
    res = client.get(url)
    assert res.status_code == status and res.json()["error"]


# ---------------------------------------------------------------------- writes
def test_corrections_are_stored_at_once_and_journalled(client, session):
    target = first_flagged(client)
    key = {"episode": target["episode"], "frame": target["frame"]}
    res = client.post(
        "/api/corrections",
        json={**key, "decision": "correct", "action": [0.25, -0.5]},
        headers=AUTH,
    )
    assert res.status_code == 200, res.text
    body = res.json()
    assert body["previous"] is None and body["reviewed"] == 1 and body["journal_id"] == 1
    assert body["correction"]["action"] == [0.25, -0.5]
    stored = load_corrections(session.corrections_path)  # straight from the file
    c = stored[(target["episode"], target["frame"])]
    assert (c.decision, c.action, c.reviewer) == ("correct", (0.25, -0.5), "ana")
    again = client.post("/api/corrections", json={**key, "decision": "remove"}, headers=AUTH)
    assert again.json()["previous"]["action"] == [0.25, -0.5]
    assert client.get(f"/api/frames/{target['row']}").json()["correction"]["decision"] == "remove"
    assert client.get("/api/session").json()["reviewed"] == 1
    rows, n_journal = db_state(session.corrections_path)
    assert len(rows) == 1 and n_journal == 2
    # a frame that was not flagged may be corrected too; it does not count as progress
    row = int(np.flatnonzero(np.asarray(session.rank) < 0)[0])
    ep, fr = (int(v) for v in session.demos.locate(row))
    other = client.post(
        "/api/corrections", json={"episode": ep, "frame": fr, "decision": "keep"}, headers=AUTH
    )
    assert other.status_code == 200
    assert other.json()["reviewed"] == 1


def test_undo_forgets_a_frame_and_is_journalled(client, session):
    key = {"episode": 3, "frame": 7}
    client.post("/api/corrections", json={**key, "decision": "keep"}, headers=AUTH)
    res = client.delete("/api/corrections/3/7", headers=AUTH)
    assert res.status_code == 200 and res.json()["previous"]["decision"] == "keep"
    assert client.get("/api/frames/127").json()["correction"] is None
    conn = sqlite3.connect(session.corrections_path)
    journal = conn.execute("SELECT decision, client FROM journal ORDER BY id").fetchall()
    conn.close()
    assert journal == [("keep", "tab-a"), ("undo", "tab-a")]
    assert client.delete("/api/corrections/3/40", headers=AUTH).status_code == 404
    assert client.delete("/api/corrections/24/0", headers=AUTH).status_code == 404


BAD_BODIES = [
    # (description, body bytes or JSON-able, extra headers, expected status)
    ("no token", {"episode": 0, "frame": 0, "decision": "keep"}, {"X-Review-Token": ""}, 403),
    ("wrong token", {"episode": 0, "frame": 0, "decision": "keep"}, {"X-Review-Token": "x"}, 403),
    ("not JSON", b"{episode: 0", {}, 400),
    ("JSON array", [0, 0, "keep"], {}, 400),
    (
        "NaN literal",
        b'{"episode": 0, "frame": 0, "decision": "correct", "action": [NaN, 0]}',
        {},
        400,
    ),
    (
        "Infinity literal",
        b'{"episode": 0, "frame": 0, "decision": "correct", "action": [Infinity, 0]}',
        {},
        400,
    ),
    (
        "overflowing number",
        b'{"episode": 0, "frame": 0, "decision": "correct", "action": [1e400, 0]}',
        {},
        422,
    ),
    ("form post", b"episode=0&frame=0", {"Content-Type": "application/x-www-form-urlencoded"}, 415),
    ("unknown field", {"episode": 0, "frame": 0, "decision": "keep", "sql": "DROP"}, {}, 422),
    ("no decision", {"episode": 0, "frame": 0}, {}, 422),
    ("bad decision", {"episode": 0, "frame": 0, "decision": "fix"}, {}, 422),
    ("string episode", {"episode": "0", "frame": 0, "decision": "keep"}, {}, 422),
    ("bool frame", {"episode": 0, "frame": True, "decision": "keep"}, {}, 422),
    ("float frame", {"episode": 0, "frame": 1.5, "decision": "keep"}, {}, 422),
    ("correct without action", {"episode": 0, "frame": 0, "decision": "correct"}, {}, 422),
    (
        "remove with action",
        {"episode": 0, "frame": 0, "decision": "remove", "action": [0, 0]},
        {},
        422,
    ),
    ("short action", {"episode": 0, "frame": 0, "decision": "correct", "action": [0.1]}, {}, 422),
    (
        "long action",
        {"episode": 0, "frame": 0, "decision": "correct", "action": [0, 0, 0]},
        {},
        422,
    ),
    (
        "string action",
        {"episode": 0, "frame": 0, "decision": "correct", "action": ["0.1", 0]},
        {},
        422,
    ),
    (
        "above bound",
        {"episode": 0, "frame": 0, "decision": "correct", "action": [1.01, 0]},
        {},
        422,
    ),
    ("below bound", {"episode": 0, "frame": 0, "decision": "correct", "action": [0, -3]}, {}, 422),
    ("unknown episode", {"episode": 24, "frame": 0, "decision": "keep"}, {}, 404),
    ("negative episode", {"episode": -1, "frame": 0, "decision": "keep"}, {}, 404),
    ("unknown frame", {"episode": 0, "frame": 40, "decision": "keep"}, {}, 404),
    (
        "body too large",
        b'{"episode": 0, "frame": 0, "decision": "keep", "x": "' + b"a" * 20000 + b'"}',
        {},
        413,
    ),
]


@pytest.mark.parametrize(
    ("what", "body", "headers", "status"), BAD_BODIES, ids=[b[0] for b in BAD_BODIES]
)
def test_bad_writes_are_refused_and_change_nothing(client, session, what, body, headers, status):
    client.post(
        "/api/corrections", json={"episode": 1, "frame": 1, "decision": "keep"}, headers=AUTH
    )
    before = db_state(session.corrections_path)
    sent = {**AUTH, "Content-Type": "application/json", **headers}
    content = body if isinstance(body, bytes) else json.dumps(body).encode()
    res = client.post("/api/corrections", content=content, headers=sent)
    assert res.status_code == status, res.text
    message = res.json()["error"]
    assert isinstance(message, str) and len(message) > 10
    assert db_state(session.corrections_path) == before


def test_error_messages_say_what_to_send(client):
    def error(body):
        return client.post("/api/corrections", json=body, headers=AUTH).json()["error"]

    assert "bounds [-1, 1]" in error(
        {"episode": 0, "frame": 0, "decision": "correct", "action": [2, 0]}
    )
    assert "2 (u0, u1)" in error({"episode": 0, "frame": 0, "decision": "correct", "action": [0]})
    assert "frames 0..39" in error({"episode": 0, "frame": 99, "decision": "keep"})
    assert "token" in client.post("/api/corrections", json={}).json()["error"]
    number = error({"episode": 0, "frame": 0, "decision": "correct", "action": ["0.1", 0]})
    assert number == "invalid correction: action.0: Input should be a number"


def test_undo_needs_the_token_too(client):
    client.post(
        "/api/corrections", json={"episode": 2, "frame": 2, "decision": "keep"}, headers=AUTH
    )
    assert client.delete("/api/corrections/2/2").status_code == 403
    assert client.get("/api/frames/82").json()["correction"]["decision"] == "keep"


def test_two_tabs_last_write_wins_and_both_are_journalled(client, session):
    key = {"episode": 5, "frame": 9}
    a = {**AUTH, "X-Review-Client": "tab-a"}
    b = {**AUTH, "X-Review-Client": "tab-b"}
    client.post(
        "/api/corrections", json={**key, "decision": "correct", "action": [0.1, 0.1]}, headers=a
    )
    client.post(
        "/api/corrections", json={**key, "decision": "correct", "action": [-0.3, 0.2]}, headers=b
    )
    snap = client.get("/api/corrections").json()
    assert snap["row"] == [209] and snap["action"] == [[-0.3, 0.2]]
    changes = client.get("/api/changes?since=0").json()
    assert [(c["client"], c["action"]) for c in changes["changes"]] == [
        ("tab-a", [0.1, 0.1]),
        ("tab-b", [-0.3, 0.2]),
    ]
    assert client.get(f"/api/changes?since={changes['journal_id']}").json()["changes"] == []
    assert client.get("/api/changes?since=-1").status_code == 400


# ---------------------------------------------------------------------- resuming
def test_reopening_resumes_where_the_expert_left_off(scored, session, client):
    order = client.get("/api/flagged?limit=2000").json()
    keys = list(zip(order["episode"], order["frame"]))
    for e, f in (keys[0], keys[1], keys[5]):
        client.post(
            "/api/corrections", json={"episode": e, "frame": f, "decision": "keep"}, headers=AUTH
        )
    session.close()
    reopened = ReviewSession.open(scored.scores)
    try:
        summary = reopened.summary()
        assert summary["reviewed"] == 3
        assert summary["resume_row"] == order["row"][6]  # the one after the last decided
    finally:
        reopened.close()


def test_corrections_of_another_dataset_are_refused(tmp_path, scored):
    ReviewSession.open(scored.scores).close()
    (tmp_path / "other").mkdir()
    other = make_scored(tmp_path / "other", seed=1)
    with pytest.raises(DatasetError, match="another dataset"):
        ReviewSession.open(other.scores, corrections=default_corrections_path(scored.scores))


# ---------------------------------------------------------------------- inputs
def test_dataset_with_annotations_can_be_reviewed(tmp_path, scored):
    from demosift.data.io import load

    demos = load(scored.data)
    annotated = demos.with_annotations(
        cv_error=scored.report.arrays["cv_error"],
        heldout_predictions=scored.report.arrays["heldout_predictions"],
    )
    path = annotated.save(tmp_path / "annotated.npz")
    session = ReviewSession.open(path, top_fraction=0.05)
    try:
        assert session.corrections_path == tmp_path / "annotated.corrections.sqlite"
        assert session.n_flagged == int(np.ceil(0.05 * demos.n_frames))
        top = np.argsort(-scored.report.arrays["cv_error"], kind="stable")[: session.n_flagged]
        assert session.order.tolist() == top.tolist()
    finally:
        session.close()
    with pytest.raises(DatasetError, match="cv_error"):
        ReviewSession.open(scored.data, corrections=tmp_path / "c.sqlite")
    # what low-confidence correction writes: its low_confidence annotation is the flagged set
    marked = annotated.with_annotations(low_confidence=scored.report.is_issue)
    session = ReviewSession.open(marked.save(tmp_path / "marked.npz"))
    try:
        assert sorted(session.order) == np.flatnonzero(scored.report.is_issue).tolist()
    finally:
        session.close()


def test_scores_file_problems_are_named(tmp_path, scored):
    wrong = IssueReport("jitter", "frame", scored.report.scores, scored.report.is_issue)
    wrong.info["dataset_path"] = str(scored.data)
    with pytest.raises(FormatError, match="low-confidence"):
        ReviewSession.open(wrong.save(tmp_path / "jitter.h5"))
    moved = IssueReport(
        "low_confidence",
        "frame",
        scored.report.scores,
        scored.report.is_issue,
        info={"dataset_path": "/nowhere/demos.npz"},
        arrays=scored.report.arrays,
    )
    path = moved.save(tmp_path / "sub" / "moved.h5")
    with pytest.raises(FormatError, match="--data"):
        ReviewSession.open(path)
    session = ReviewSession.open(path, data=scored.data)  # --data points at it
    session.close()
    short = IssueReport(
        "low_confidence",
        "frame",
        scored.report.scores[:-1],
        scored.report.is_issue[:-1],
        info={"dataset_path": str(scored.data)},
        arrays={"heldout_predictions": scored.report.arrays["heldout_predictions"][:-1]},
    )
    with pytest.raises(DatasetError, match="960 rows"):
        ReviewSession.open(short.save(tmp_path / "short.h5"))
    with pytest.raises(FormatError, match="no such"):
        ReviewSession.open(tmp_path / "missing.h5")
    (tmp_path / "other").mkdir()
    other = make_scored(tmp_path / "other", seed=3)  # same shape, other actions
    with pytest.raises(DatasetError, match="different dataset"):
        ReviewSession.open(scored.scores, data=other.data)


def test_hdf5_dataset_images_are_read_one_frame_at_a_time(tmp_path):
    from demosift.data.frames import ConcatFrames

    s = make_scored(tmp_path, data_name="demos.h5")
    session = ReviewSession.open(s.scores)
    try:
        assert isinstance(session.demos.observations["image"], ConcatFrames)  # lazy
        with TestClient(create_app(session, token=TOKEN), base_url="http://127.0.0.1") as c:
            res = c.get("/api/frames/321/image.png")
        pixels = np.asarray(Image.open(io.BytesIO(res.content)))
        expected = make_demos(n_episodes=24, length=40, image_size=32, outlier_fraction=0.1)
        np.testing.assert_array_equal(pixels, expected.observations["image"][321])
    finally:
        session.close()


# ---------------------------------------------------------------------- retried writes, restarts
def test_a_retried_write_is_answered_without_writing_again(client, session):
    body = {"episode": 4, "frame": 2, "decision": "remove", "request": "tab-a.1"}
    first = client.post("/api/corrections", json=body, headers=AUTH).json()
    again = client.post("/api/corrections", json=body, headers=AUTH)
    assert again.status_code == 200 and again.json()["replayed"] is True
    assert again.json()["journal_id"] == first["journal_id"]
    assert db_state(session.corrections_path)[1] == 1
    reused = client.post(
        "/api/corrections", json={**body, "frame": 3}, headers=AUTH
    )  # one id for another frame: a client bug, refused
    assert reused.status_code == 409 and "tab-a.1" in reused.json()["error"]
    undo = client.delete("/api/corrections/4/2?request=tab-a.2", headers=AUTH)
    assert client.delete("/api/corrections/4/2?request=tab-a.2", headers=AUTH).json()["replayed"]
    assert undo.json()["correction"] is None and db_state(session.corrections_path)[1] == 2


def test_batch_writes_all_or_nothing_and_name_the_bad_item(client, session):
    items = [
        {
            "episode": 1,
            "frame": f,
            "decision": "correct",
            "action": [0.1 * f, 0.0],
            "request": f"b{f}",
        }
        for f in range(5)
    ]
    res = client.post("/api/corrections/batch", json={"items": items}, headers=AUTH)
    assert res.status_code == 200, res.text
    saved = res.json()["saved"]
    assert [s["row"] for s in saved] == [40, 41, 42, 43, 44]
    assert len({s["journal_id"] for s in saved}) == 5
    before = db_state(session.corrections_path)
    bad = [
        {"episode": 2, "frame": 0, "decision": "keep"},
        {"episode": 2, "frame": 1, "decision": "correct", "action": [5.0, 0.0]},
    ]
    refused = client.post("/api/corrections/batch", json={"items": bad}, headers=AUTH)
    assert refused.status_code == 422 and refused.json()["item"] == 1
    assert "item 1 (episode 2, frame 1)" in refused.json()["error"]
    assert db_state(session.corrections_path) == before  # the good item was not stored either
    undo = [
        {"episode": 1, "frame": 0, "decision": None},
        {"episode": 1, "frame": 1, "decision": None},
    ]
    res = client.post("/api/corrections/batch", json={"items": undo}, headers=AUTH)
    assert [s["correction"] for s in res.json()["saved"]] == [None, None]
    assert sorted(load_corrections(session.corrections_path)) == [(1, 2), (1, 3), (1, 4)]
    for body, status in (
        ({"items": []}, 422),
        ({"items": [{"episode": 1, "frame": 0, "decision": "keep"}] * 2}, 422),
        ({"items": [{"episode": 1, "frame": 0, "decision": "keep"}]}, None),
    ):
        res = client.post("/api/corrections/batch", json=body, headers=AUTH)
        assert res.status_code == (status or 200), res.text
    assert client.post("/api/corrections/batch", json={"items": []}).status_code == 403


def test_the_token_is_kept_with_the_corrections(scored):
    first = ReviewSession.open(scored.scores)
    token = create_app(first).state.token
    store_id = first.store.store_id
    first.close()
    again = ReviewSession.open(scored.scores)  # a restarted server on the same database
    try:
        assert create_app(again).state.token == token and again.store.store_id == store_id
        assert again.summary()["store_id"] == store_id
        with TestClient(create_app(again), base_url="http://127.0.0.1") as c:
            headers = {"X-Review-Token": token}
            body = {"episode": 0, "frame": 0, "decision": "keep"}
            assert c.post("/api/corrections", json=body, headers=headers).status_code == 200
    finally:
        again.close()


# ---------------------------------------------------------------------- segments
@pytest.fixture
def segmented(tmp_path):
    s = make_scored(tmp_path, segment_reach=2)
    session = ReviewSession.open(s.scores, reviewer="ana")
    with TestClient(create_app(session, token=TOKEN), base_url="http://127.0.0.1") as c:
        yield s, session, c
    session.close()


def test_segments_make_the_queue(segmented):
    s, session, client = segmented
    segments = s.segments
    in_segment = np.zeros(960, dtype=bool)
    for seg in segments:
        in_segment[seg["start"] : seg["stop"]] = True
    assert s.report.is_issue[~in_segment].sum() == 0  # make_scored grows every flagged frame
    summary = client.get("/api/session").json()
    assert summary["n_segments"] == len(segments) == summary["n_items"]
    assert summary["n_flagged"] == int(in_segment.sum())  # frames to review
    assert summary["reviewed_segments"] == 0
    queue = client.get("/api/queue?limit=500").json()
    assert queue["kind"] == ["segment"] * len(segments)
    assert queue["start_row"] == segments["start"].tolist()
    assert queue["stop_row"] == segments["stop"].tolist()
    assert queue["score"] == [round(float(v), 4) for v in segments["score"]]
    ep = segments["episode"]
    assert queue["start"] == (segments["start"] - 40 * ep).tolist()
    flagged = client.get("/api/flagged?limit=2000").json()["row"]
    assert flagged == [
        r for a, b in zip(queue["start_row"], queue["stop_row"]) for r in range(a, b)
    ]
    first = segments[0]
    frame = client.get(f"/api/frames/{first['start'] + 1}").json()
    assert frame["item"]["kind"] == "segment" and frame["item"]["index"] == 0
    shown = [n for n in frame["neighbours"] if n["in_item"]]
    assert [n["row"] for n in shown] == list(range(first["start"], first["stop"]))
    assert all(n["policy"] is not None for n in shown)
    assert client.get("/api/items/0").json()["stop_row"] == int(first["stop"])
    assert client.get(f"/api/items/{len(segments)}").status_code == 404


def test_a_segment_is_corrected_frame_by_frame(segmented):
    s, session, client = segmented
    seg = s.segments[0]
    episode = int(seg["episode"])
    frames = range(int(seg["start"]) - 40 * episode, int(seg["stop"]) - 40 * episode)
    items = [{"episode": episode, "frame": f, "decision": "remove"} for f in frames]
    res = client.post("/api/corrections/batch", json={"items": items}, headers=AUTH).json()
    assert res["reviewed"] == len(items) and res["reviewed_segments"] == 1
    stored = load_corrections(session.corrections_path)
    assert sorted(stored) == [(episode, f) for f in frames]  # one correction per frame
    progress = client.get("/api/session").json()
    assert (progress["reviewed"], progress["reviewed_segments"]) == (len(items), 1)


def test_flagged_frames_outside_segments_stay_in_the_queue(tmp_path):
    s = make_scored(tmp_path)
    flagged = np.flatnonzero(s.report.is_issue)
    row = int(flagged[0])
    episode = row // 40
    from review_data import SEGMENT_DTYPE

    segments = np.array([(episode, max(episode * 40, row - 1), row + 1, 2.0)], dtype=SEGMENT_DTYPE)
    session_inputs = ReviewSession.open(s.scores)
    try:
        from demosift.review.session import ReviewInputs

        inputs = ReviewInputs(**{**session_inputs.inputs.__dict__, "segments": segments})
        mixed = ReviewSession(session_inputs.demos, inputs, tmp_path / "mixed.sqlite")
        try:
            page = mixed.queue_page(0, 500)
            assert page["kind"][0] == "segment" and page["start_row"][0] == segments["start"][0]
            assert page["kind"][1:] == ["frame"] * (len(flagged) - 1)
            assert mixed.n_flagged == len(flagged) - 1 + (segments["stop"] - segments["start"])[0]
        finally:
            mixed.store.close()
    finally:
        session_inputs.close()


@pytest.mark.parametrize(
    ("segments", "match"),
    [
        ([(0, 5, 5, 1.0)], "not inside episode 0"),
        ([(0, 35, 45, 1.0)], "not inside episode 0"),
        ([(30, 0, 3, 1.0)], "episode 30"),
        ([(0, 2, 8, 1.0), (0, 6, 9, 0.5)], "overlap"),
    ],
)
def test_bad_segments_are_named(tmp_path, scored, segments, match):
    import h5py
    from review_data import SEGMENT_DTYPE

    with h5py.File(scored.scores, "a") as f:
        f["report"].create_dataset("segments", data=np.array(segments, dtype=SEGMENT_DTYPE))
    with pytest.raises(FormatError, match=match):
        ReviewSession.open(scored.scores)
