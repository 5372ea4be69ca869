"""The corrections store (SQLite): one place for the schema, durable and idempotent writes."""

from __future__ import annotations

import sqlite3

import pytest

from demosift.clean.corrections import (
    Correction,
    CorrectionsStore,
    load_corrections,
)
from demosift.errors import DatasetError, FormatError

DATASET = {"path": "demos.npz", "n_episodes": 3, "n_frames": 30, "fingerprint": "abc"}


def journal(path) -> list[tuple]:
    conn = sqlite3.connect(path)
    try:
        return conn.execute(
            "SELECT episode, frame, decision, client, request FROM journal"
        ).fetchall()
    finally:
        conn.close()


def test_latest_per_frame_and_every_write_journalled(tmp_path):
    path = tmp_path / "c.sqlite"
    with CorrectionsStore(path, DATASET) as store:
        first = store.record(Correction(0, 3, "correct", (0.5, -0.5), "ana"), client="tab-a")
        assert first.previous is None and first.journal_id == 1 and not first.replayed
        second = store.record(Correction(0, 3, "remove"), client="tab-b")
        assert second.previous.action == (0.5, -0.5) and second.journal_id == 2
        assert store.get(0, 3).decision == "remove"
        gone = store.forget(0, 3, client="tab-a")
        assert gone.correction is None and gone.previous.decision == "remove"
        assert store.get(0, 3) is None and store.journal_head() == 3
        store.record(Correction(1, 2, "keep"))
        assert store.keys().tolist() == [[1, 2]]
        assert [e.decision for e in store.changes(1)] == ["remove", "undo", "keep"]
        assert store.recently_decided(10) == [(1, 2), (0, 3), (0, 3)]
    assert [(e, f, d) for e, f, d, *_ in journal(path)] == [
        (0, 3, "correct"),
        (0, 3, "remove"),
        (0, 3, "undo"),
        (1, 2, "keep"),
    ]
    assert dict(load_corrections(path)) == {(1, 2): load_corrections(path)[(1, 2)]}


def test_a_retried_write_is_not_made_twice(tmp_path):
    path = tmp_path / "c.sqlite"
    with CorrectionsStore(path, DATASET) as store:
        done = store.record(Correction(2, 5, "keep"), client="tab", request="tab.1")
        again = store.record(Correction(2, 5, "keep"), client="tab", request="tab.1")
        assert again.replayed and again.journal_id == done.journal_id
        assert again.correction.decision == "keep"
        with pytest.raises(ValueError, match="tab.1"):
            store.record(Correction(2, 6, "keep"), request="tab.1")  # one id, another frame
        with pytest.raises(ValueError, match="request id"):
            store.record(Correction(2, 6, "keep"), request="x" * 65)
    assert len(journal(path)) == 1


def test_a_batch_is_one_transaction(tmp_path):
    path = tmp_path / "c.sqlite"
    with CorrectionsStore(path, DATASET) as store:
        store.write(
            [((0, 1), Correction(0, 1, "remove"), "r1"), ((0, 2), Correction(0, 2, "keep"), "r2")]
        )
        with pytest.raises(ValueError):
            # the second item reuses r1 for another frame: the first must not be written either
            store.write(
                [
                    ((1, 1), Correction(1, 1, "remove"), "r3"),
                    ((1, 2), Correction(1, 2, "keep"), "r1"),
                ]
            )
        assert store.keys().tolist() == [[0, 1], [0, 2]]
        assert store.journal_head() == 2


def test_token_and_store_id_persist_per_database(tmp_path):
    with CorrectionsStore(tmp_path / "a.sqlite", DATASET) as a:
        token, store_id = a.secret(), a.store_id
        assert len(token) >= 20 and a.secret() == token
    with CorrectionsStore(tmp_path / "a.sqlite", DATASET) as again:
        assert again.secret() == token and again.store_id == store_id
    with CorrectionsStore(tmp_path / "b.sqlite", DATASET) as other:
        assert other.secret() != token and other.store_id != store_id


def test_another_dataset_or_file_is_refused(tmp_path):
    CorrectionsStore(tmp_path / "c.sqlite", DATASET).close()
    with pytest.raises(DatasetError, match="another dataset"):
        CorrectionsStore(tmp_path / "c.sqlite", {**DATASET, "fingerprint": "zzz"})
    (tmp_path / "junk.sqlite").write_bytes(b"not a database at all" * 100)
    with pytest.raises(FormatError, match="not a corrections database"):
        CorrectionsStore(tmp_path / "junk.sqlite")


def test_a_file_from_before_request_ids_is_upgraded_in_place(tmp_path):
    path = tmp_path / "old.sqlite"
    conn = sqlite3.connect(path)  # the version-1 schema as the first review app wrote it
    conn.executescript(
        """
        CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
        CREATE TABLE corrections (episode INTEGER NOT NULL, frame INTEGER NOT NULL,
            decision TEXT NOT NULL, action TEXT, reviewer TEXT NOT NULL DEFAULT '',
            updated_at TEXT NOT NULL, PRIMARY KEY (episode, frame));
        CREATE TABLE journal (id INTEGER PRIMARY KEY AUTOINCREMENT, episode INTEGER NOT NULL,
            frame INTEGER NOT NULL, decision TEXT NOT NULL, action TEXT,
            reviewer TEXT NOT NULL DEFAULT '', client TEXT NOT NULL DEFAULT '', at TEXT NOT NULL);
        INSERT INTO meta VALUES ('format', 'demosift-corrections'), ('format_version', '1');
        INSERT INTO corrections VALUES (0, 4, 'keep', NULL, 'ana', '2026-01-01T00:00:00Z');
        INSERT INTO journal (episode, frame, decision, client, at)
            VALUES (0, 4, 'keep', 'tab', '2026-01-01T00:00:00Z');
        """
    )
    conn.close()
    with CorrectionsStore(path, DATASET) as store:
        assert store.get(0, 4).reviewer == "ana"
        store.record(Correction(0, 5, "remove"), request="new.1")
        assert store.record(Correction(0, 5, "remove"), request="new.1").replayed
    assert journal(path)[-1][-1] == "new.1" and len(journal(path)) == 2
    assert sorted(load_corrections(path)) == [(0, 4), (0, 5)]
