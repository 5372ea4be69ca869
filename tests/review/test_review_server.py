"""The real server: `demosift review` in its own process (uvicorn), killed mid-session."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest
from review_data import ReviewServer, Scored

from demosift.clean.corrections import load_corrections
from demosift.review.session import default_corrections_path


@pytest.fixture
def server(scored: Scored):
    srv = ReviewServer(str(scored.scores))
    yield srv
    srv.stop()


def test_server_binds_loopback_and_prints_a_token_url(server, scored):
    assert server.base.startswith("http://127.0.0.1:")
    assert len(server.token) >= 20
    text = "".join(server.lines)
    assert str(default_corrections_path(scored.scores)) in text
    with httpx.Client(base_url=server.base) as anon:
        assert anon.get("/api/session").json()["n_flagged"] > 0
        refused = anon.post("/api/corrections", json={"episode": 0, "frame": 0, "decision": "keep"})
        assert refused.status_code == 403


def test_kill_loses_at_most_the_correction_in_flight(server, scored):
    path = default_corrections_path(scored.scores)
    acked: list[tuple[int, int, float]] = []
    stop = threading.Event()

    def writer() -> None:
        with server.client("tab-kill") as c:
            i = 0
            while not stop.is_set():
                episode, frame = i % 24, (i * 7) % 40
                value = round((i % 200) / 100 - 1, 2)
                try:
                    res = c.post(
                        "/api/corrections",
                        json={
                            "episode": episode,
                            "frame": frame,
                            "decision": "correct",
                            "action": [value, -value],
                        },
                    )
                except httpx.HTTPError:
                    return  # the server died with this request in flight
                assert res.status_code == 200, res.text
                acked.append((episode, frame, value))
                i += 1

    thread = threading.Thread(target=writer)
    thread.start()
    while len(acked) < 40 and thread.is_alive():
        threading.Event().wait(0.01)
    os.kill(server.proc.pid, signal.SIGKILL)
    server.proc.wait(10)
    stop.set()
    thread.join(30)
    assert server.proc.returncode == -signal.SIGKILL
    n_acked = len(acked)
    assert n_acked >= 40

    conn = sqlite3.connect(path)  # what a fresh process finds on disk after the kill
    journal = conn.execute("SELECT episode, frame, action FROM journal ORDER BY id").fetchall()
    conn.close()
    # every acknowledged write is there; at most the one in flight more
    assert n_acked <= len(journal) <= n_acked + 1
    for (e, f, v), (je, jf, ja) in zip(acked, journal):
        assert (e, f, json.loads(ja)) == (je, jf, [v, -v])
    stored = load_corrections(path)
    latest = {}
    for je, jf, ja in journal:
        latest[(je, jf)] = tuple(json.loads(ja))
    assert {k: c.action for k, c in stored.items()} == latest

    # reopening resumes: the progress and the saved decisions are all there
    again = ReviewServer(str(scored.scores))
    try:
        with again.client("tab-2") as c:
            summary = c.get("/api/session").json()
            flagged = set(c.get("/api/flagged?limit=2000").json()["row"])
            snapshot = c.get("/api/corrections").json()
        assert len(snapshot["row"]) == len(latest)
        assert summary["reviewed"] == len(flagged & set(snapshot["row"]))
        assert summary["journal_id"] == len(journal)
    finally:
        again.proc.send_signal(signal.SIGINT)  # Ctrl-C: a clean stop
        assert again.proc.wait(20) in (0, 130)


def test_two_tabs_at_once_lose_no_update(server, scored):
    keys = [(e, f) for e in range(6) for f in (3, 11, 19)]

    def tab(name: str, value: float) -> list[int]:
        done = []
        with server.client(name) as c:
            for e, f in keys:
                body = {"episode": e, "frame": f, "decision": "correct", "action": [value, value]}
                res = c.post("/api/corrections", json=body)
                assert res.status_code == 200, res.text
                done.append(res.json()["journal_id"])
        return done

    with ThreadPoolExecutor(2) as pool:
        a = pool.submit(tab, "tab-a", 0.25)
        b = pool.submit(tab, "tab-b", -0.75)
        ids = a.result() + b.result()
    assert len(set(ids)) == 2 * len(keys)  # every write got its own journal line
    conn = sqlite3.connect(default_corrections_path(scored.scores))
    journal = conn.execute("SELECT episode, frame, action, client FROM journal ORDER BY id")
    entries = journal.fetchall()
    conn.close()
    assert len(entries) == 2 * len(keys)
    assert sorted(c for *_, c in entries) == ["tab-a"] * len(keys) + ["tab-b"] * len(keys)
    last = {(e, f): tuple(json.loads(a)) for e, f, a, _ in entries}
    stored = load_corrections(default_corrections_path(scored.scores))
    assert {k: c.action for k, c in stored.items()} == last  # last write per frame wins


def test_export_writes_the_json_document(server, scored, tmp_path):
    with server.client("tab") as c:
        c.post("/api/corrections", json={"episode": 2, "frame": 5, "decision": "remove"})
        c.post(
            "/api/corrections",
            json={"episode": 3, "frame": 1, "decision": "correct", "action": [0.5, 0.5]},
        )
    out = tmp_path / "corrections.json"
    assert run_cli(["review", str(scored.scores), "--export", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["format"] == "demosift-corrections"
    assert doc["dataset"]["path"] == str(scored.data.resolve())
    got = {(c["episode"], c["frame"]): (c["decision"], c["action"]) for c in doc["corrections"]}
    assert got == {(2, 5): ("remove", None), (3, 1): ("correct", [0.5, 0.5])}
    from_db = load_corrections(default_corrections_path(scored.scores))
    assert dict(load_corrections(out).items()) == dict(from_db.items())


def run_cli(argv: list[str]) -> int:
    """Run the CLI in this process, as the `demosift` script does; returns the exit code."""
    from demosift.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    return int(exit_info.value.code or 0)


def test_export_without_corrections_is_a_clear_error(scored, tmp_path, capsys):
    argv = ["review", str(scored.scores), "--export", str(tmp_path / "out.json")]
    assert run_cli([*argv, "--corrections", str(tmp_path / "none.sqlite")]) == 2
    assert "no corrections to export" in capsys.readouterr().err
    assert not (tmp_path / "out.json").exists()


def test_busy_port_is_a_clear_error(scored, capsys):
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen(1)
        port = sock.getsockname()[1]
        assert run_cli(["review", str(scored.scores), "--port", str(port)]) == 2
    err = capsys.readouterr().err
    assert "cannot listen" in err and "Traceback" not in err


def test_missing_input_is_a_clear_error(tmp_path: Path, capsys):
    assert run_cli(["review", str(tmp_path / "nope.h5")]) == 2
    assert "no such scores file" in capsys.readouterr().err
