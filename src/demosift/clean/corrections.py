"""Expert corrections of flagged frames: the file formats and how to read and write them.

A correction says, for one frame, what a human (or the simulator's oracle) decided:
``correct`` (replace the control by ``action``), ``remove`` (drop the frame) or ``keep``
(the demonstrated control was right). Frames are named by **episode position** in the dataset
and **frame within the episode**. Two interchangeable files hold them:

JSON (``.json``), for exchange::

    {"format": "demosift-corrections", "format_version": 1,
     "dataset": {"path": "...", "n_episodes": 480, "n_frames": 29610, "fingerprint": "..."},
     "corrections": [{"episode": 3, "frame": 17, "decision": "correct",
                      "action": [0.5, -0.2], "reviewer": "ana", "updated_at": "2026-...Z"}]}

SQLite (``.sqlite``), written by the review app one correction at a time, in WAL mode with
``synchronous=FULL`` so a kill loses at most the correction in flight. Tables:

- ``meta(key TEXT PRIMARY KEY, value TEXT)``: ``format``, ``format_version``, ``dataset`` (JSON);
- ``corrections(episode INTEGER, frame INTEGER, decision TEXT, action TEXT, reviewer TEXT,
  updated_at TEXT, PRIMARY KEY (episode, frame))``: the latest decision per frame
  (``action`` is a JSON list or NULL);
- ``journal(id INTEGER PRIMARY KEY AUTOINCREMENT, episode, frame, decision, action, reviewer,
  client, at, request)``: every write ever made, in order (two tabs correcting at once lose
  nothing); ``request`` is the writer's id for a write, unique, so a retried write is
  recognised and not made twice (added to older files when they are opened for writing).

:class:`CorrectionsStore` is the only code that knows this schema: the review app writes and
reads through it, :func:`load_corrections` reads a finished file.

The dataset ``fingerprint`` (:func:`dataset_fingerprint`) guards against applying corrections to
a different dataset than the one reviewed.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import secrets
import sqlite3
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from demosift.data.atomic import atomic_file
from demosift.data.demonstrations import Demonstrations
from demosift.errors import DatasetError, FormatError

FORMAT = "demosift-corrections"
FORMAT_VERSION = 1
DECISIONS = ("correct", "remove", "keep")
Decision = Literal["correct", "remove", "keep"]

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS corrections (
    episode INTEGER NOT NULL, frame INTEGER NOT NULL,
    decision TEXT NOT NULL CHECK (decision IN ('correct', 'remove', 'keep')),
    action TEXT, reviewer TEXT NOT NULL DEFAULT '', updated_at TEXT NOT NULL,
    PRIMARY KEY (episode, frame));
CREATE TABLE IF NOT EXISTS journal (
    id INTEGER PRIMARY KEY AUTOINCREMENT, episode INTEGER NOT NULL, frame INTEGER NOT NULL,
    decision TEXT NOT NULL, action TEXT, reviewer TEXT NOT NULL DEFAULT '',
    client TEXT NOT NULL DEFAULT '', at TEXT NOT NULL);
"""


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


@dataclass(frozen=True)
class Correction:
    """One frame's decision. ``action`` is set exactly when ``decision == "correct"``."""

    episode: int
    frame: int
    decision: Decision
    action: tuple[float, ...] | None = None
    reviewer: str = ""
    updated_at: str = ""

    def __post_init__(self) -> None:
        if self.decision not in DECISIONS:
            raise ValueError(f"decision must be one of {DECISIONS}, got {self.decision!r}")
        if (self.action is None) == (self.decision == "correct"):
            raise ValueError("a 'correct' decision needs an action; 'remove'/'keep' take none")
        if self.action is not None:
            object.__setattr__(self, "action", tuple(float(a) for a in self.action))

    @property
    def key(self) -> tuple[int, int]:
        return (self.episode, self.frame)


def dataset_fingerprint(demos: Demonstrations) -> str:
    """A short hash of the episode structure and the *original* actions of a dataset."""
    actions = demos.annotations.get("original_actions", demos.actions)
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(demos.episode_ends, dtype=np.int64).tobytes())
    h.update(np.ascontiguousarray(actions, dtype=np.float32).tobytes())
    return h.hexdigest()[:16]


def dataset_info(demos: Demonstrations) -> dict[str, Any]:
    """The ``dataset`` header stored with corrections."""
    return {
        "path": demos.source,
        "n_episodes": demos.n_episodes,
        "n_frames": demos.n_frames,
        "fingerprint": dataset_fingerprint(demos),
    }


class Corrections(Mapping[tuple[int, int], Correction]):
    """The latest correction per ``(episode, frame)``, plus the dataset header they belong to."""

    def __init__(self, items: Iterable[Correction] = (), dataset: dict[str, Any] | None = None):
        self._items: dict[tuple[int, int], Correction] = {}
        for c in items:
            self._items[c.key] = c
        self.dataset = dict(dataset or {})

    def __getitem__(self, key: tuple[int, int]) -> Correction:
        return self._items[key]

    def __iter__(self) -> Iterator[tuple[int, int]]:
        return iter(sorted(self._items))

    def __len__(self) -> int:
        return len(self._items)

    def check_matches(self, demos: Demonstrations, *, path: str | Path | None = None) -> None:
        """Raise :class:`DatasetError` if these corrections were made on another dataset."""
        expected = self.dataset.get("fingerprint")
        if expected and expected != dataset_fingerprint(demos):
            raise DatasetError(
                f"corrections were made on a different dataset (fingerprint {expected}, this "
                f"dataset {dataset_fingerprint(demos)}); review this dataset or pass the "
                "matching data",
                path=path,
            )
        for (ep, fr), c in self._items.items():
            if not 0 <= ep < demos.n_episodes or not 0 <= fr < demos.episode_lengths[ep]:
                raise DatasetError(
                    "correction names a frame the dataset does not have",
                    path=path,
                    episode=ep,
                    frame=fr,
                )
            if c.action is not None and len(c.action) != demos.action_dim:
                raise DatasetError(
                    f"corrected action has {len(c.action)} values, the dataset's actions "
                    f"have {demos.action_dim}",
                    path=path,
                    episode=ep,
                    frame=fr,
                )


# ------------------------------------------------------------------------------ SQLite store
@dataclass(frozen=True)
class JournalEntry:
    """One line of the journal: a write as it was made (``decision == "undo"`` for a forget)."""

    id: int
    episode: int
    frame: int
    decision: str
    action: tuple[float, ...] | None
    reviewer: str
    client: str
    at: str


@dataclass(frozen=True)
class Recorded:
    """What one write did.

    Attributes
    ----------
    correction
        The frame's decision now (None after a forget).
    previous
        Its decision before the write (None when it had none, or for a replay).
    journal_id
        The journal line of the write.
    replayed
        True when the write's ``request`` id was already journalled: nothing was written again
        (a client retrying a write whose answer it never received).
    """

    correction: Correction | None
    previous: Correction | None
    journal_id: int
    replayed: bool = False


def _action_text(action: tuple[float, ...] | None) -> str | None:
    return None if action is None else json.dumps(list(action))


def _action_of(text: str | None) -> tuple[float, ...] | None:
    return None if text is None else tuple(float(v) for v in json.loads(text))


class CorrectionsStore:
    """The SQLite corrections database, opened for writing; the only code that knows its schema.

    One connection, shared by the review server's threads behind a lock. Every write is one
    transaction (the latest decision per frame and a journal line, or neither) and reaches the
    disk (``synchronous=FULL``) before the method returns.

    Parameters
    ----------
    path
        The database file; created (with the schema) when missing.
    dataset
        The :func:`dataset_info` header: stored on creation and, on reopening, checked to match
        (a different fingerprint raises :class:`DatasetError`).

    Raises
    ------
    FormatError
        ``path`` is not a corrections database of a supported version.
    DatasetError
        The database belongs to another dataset.

    Attributes
    ----------
    store_id
        A random id given to the database when first opened: it tells two databases apart even
        when one replaced the other at the same path.
    """

    MAX_REQUEST_ID = 64

    def __init__(self, path: str | Path, dataset: dict[str, Any] | None = None) -> None:
        self.path = Path(path)
        self._lock = threading.RLock()
        try:
            conn = sqlite3.connect(
                self.path, isolation_level=None, check_same_thread=False, timeout=30
            )
        except sqlite3.Error as exc:
            raise FormatError(f"cannot open the corrections database ({exc})", path=path) from None
        self._conn = conn
        try:
            self._prepare(dataset)
            self.store_id = self._meta_or_create("store_id", lambda: secrets.token_hex(8))
        except sqlite3.DatabaseError as exc:
            conn.close()
            raise FormatError(f"not a corrections database ({exc})", path=path) from None
        except BaseException:
            conn.close()
            raise

    def _prepare(self, dataset: dict[str, Any] | None) -> None:
        conn = self._conn
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=FULL")
        conn.executescript(_SCHEMA)
        columns = {row[1] for row in conn.execute("PRAGMA table_info(journal)")}
        if "request" not in columns:  # a file from before retried writes were recognised
            conn.execute("ALTER TABLE journal ADD COLUMN request TEXT")
        conn.execute(
            "CREATE UNIQUE INDEX IF NOT EXISTS journal_request ON journal(request) "
            "WHERE request IS NOT NULL"
        )
        meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
        if not meta:
            conn.execute(
                "INSERT INTO meta VALUES ('format', ?), ('format_version', ?)",
                (FORMAT, str(FORMAT_VERSION)),
            )
        elif meta.get("format") != FORMAT or meta.get("format_version") != str(FORMAT_VERSION):
            raise FormatError(
                f"unsupported corrections file ({meta.get('format')} version "
                f"{meta.get('format_version')})",
                path=self.path,
            )
        if dataset is not None:
            stored = json.loads(meta["dataset"]) if "dataset" in meta else None
            if stored is None:
                self._set_meta("dataset", json.dumps(dataset))
            elif stored.get("fingerprint") != dataset.get("fingerprint"):
                raise DatasetError(
                    "this corrections database belongs to another dataset (fingerprint "
                    f"{stored.get('fingerprint')}, expected {dataset.get('fingerprint')}); "
                    "choose another --corrections path",
                    path=self.path,
                )

    # ------------------------------------------------------------------ meta
    def _set_meta(self, key: str, value: str) -> None:
        self._conn.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, value))

    def _meta_or_create(self, key: str, make: Callable[[], str]) -> str:
        with self._lock, self._conn:
            self._conn.execute("BEGIN IMMEDIATE")
            found = self._conn.execute("SELECT value FROM meta WHERE key=?", (key,)).fetchone()
            if found is not None:
                return str(found[0])
            value = make()
            self._set_meta(key, value)
            return value

    @property
    def dataset(self) -> dict[str, Any]:
        """The dataset header the corrections belong to (empty when none was stored)."""
        with self._lock:
            found = self._conn.execute("SELECT value FROM meta WHERE key='dataset'").fetchone()
        return {} if found is None else dict(json.loads(found[0]))

    def secret(self, name: str = "review_token") -> str:
        """A random secret kept in the database (created on first use).

        A server restarted on the same corrections accepts the pages opened before the restart.
        """
        return self._meta_or_create(name, lambda: secrets.token_urlsafe(18))

    # ------------------------------------------------------------------ reading
    def get(self, episode: int, frame: int) -> Correction | None:
        """The latest decision for one frame, or None."""
        with self._lock:
            found = self._conn.execute(
                "SELECT episode, frame, decision, action, reviewer, updated_at FROM corrections "
                "WHERE episode=? AND frame=?",
                (int(episode), int(frame)),
            ).fetchone()
        return None if found is None else _correction_of(found)

    def keys(self) -> np.ndarray:
        """``(k, 2)`` int64 array of the ``(episode, frame)`` pairs that have a decision."""
        with self._lock:
            keys = self._conn.execute("SELECT episode, frame FROM corrections").fetchall()
        return np.asarray(keys, dtype=np.int64).reshape(-1, 2)

    def read(self) -> Corrections:
        """Every frame's latest decision, with the dataset header."""
        with self._lock:
            rows = self._conn.execute(
                "SELECT episode, frame, decision, action, reviewer, updated_at FROM corrections"
            ).fetchall()
        return Corrections([_correction_of(r) for r in rows], self.dataset)

    def journal_head(self) -> int:
        """The id of the latest journal line (0 for an empty journal)."""
        with self._lock:
            return int(self._conn.execute("SELECT COALESCE(MAX(id), 0) FROM journal").fetchone()[0])

    def changes(self, since: int, limit: int = 5000) -> list[JournalEntry]:
        """Journal lines after id ``since``, oldest first, at most ``limit``."""
        with self._lock:
            rows = self._conn.execute(
                "SELECT id, episode, frame, decision, action, reviewer, client, at FROM journal "
                "WHERE id > ? ORDER BY id LIMIT ?",
                (int(since), int(limit)),
            ).fetchall()
        return [
            JournalEntry(int(i), int(e), int(f), d, _action_of(a), r or "", c or "", at)
            for i, e, f, d, a, r, c, at in rows
        ]

    def recently_decided(self, limit: int = 200) -> list[tuple[int, int]]:
        """The frames of the latest ``limit`` decisions (undos left out), newest first."""
        with self._lock:
            rows = self._conn.execute(
                "SELECT episode, frame FROM journal WHERE decision != 'undo' ORDER BY id DESC "
                "LIMIT ?",
                (int(limit),),
            ).fetchall()
        return [(int(e), int(f)) for e, f in rows]

    # ------------------------------------------------------------------ writing
    def record(
        self, correction: Correction, *, client: str = "", request: str | None = None
    ) -> Recorded:
        """Store one frame's decision durably (latest per frame wins, every write journalled).

        ``request`` is the writer's id for this write: a second write with the same id is not
        made again but answered with what the first one did (``replayed``).
        """
        return self.write([(correction.key, correction, request)], client=client)[0]

    def forget(
        self, episode: int, frame: int, *, client: str = "", request: str | None = None
    ) -> Recorded:
        """Take one frame back to 'not reviewed' (journalled as ``undo``)."""
        return self.write([((int(episode), int(frame)), None, request)], client=client)[0]

    def write(
        self,
        items: Sequence[tuple[tuple[int, int], Correction | None, str | None]],
        *,
        client: str = "",
    ) -> list[Recorded]:
        """Several writes in one transaction: all of them reach the disk, or none.

        Parameters
        ----------
        items
            ``((episode, frame), correction or None to forget, request id or None)``.
        client
            Who wrote (a browser tab's id), kept in the journal.
        """
        for _, _, request in items:
            if request is not None and not 0 < len(request) <= self.MAX_REQUEST_ID:
                raise ValueError(f"a request id has 1..{self.MAX_REQUEST_ID} characters")
        stamp = _now()
        done: list[Recorded] = []
        with self._lock, self._conn:  # one transaction: every row or none
            self._conn.execute("BEGIN IMMEDIATE")
            for (episode, frame), correction, request in items:
                done.append(
                    self._write_one(int(episode), int(frame), correction, client, request, stamp)
                )
        return done

    def _write_one(
        self,
        episode: int,
        frame: int,
        correction: Correction | None,
        client: str,
        request: str | None,
        stamp: str,
    ) -> Recorded:
        conn = self._conn
        if request is not None:
            seen = conn.execute(
                "SELECT id, episode, frame FROM journal WHERE request=?", (request,)
            ).fetchone()
            if seen is not None:
                if (int(seen[1]), int(seen[2])) != (episode, frame):
                    raise ValueError(
                        f"request id {request!r} was used for episode {seen[1]} frame {seen[2]}"
                    )
                return Recorded(self.get(episode, frame), None, int(seen[0]), replayed=True)
        previous = self.get(episode, frame)
        if correction is None:
            conn.execute("DELETE FROM corrections WHERE episode=? AND frame=?", (episode, frame))
            decision, action, reviewer, at = "undo", None, "", stamp
        else:
            correction = replace(correction, updated_at=correction.updated_at or stamp)
            decision, action = correction.decision, _action_text(correction.action)
            reviewer, at = correction.reviewer, correction.updated_at
            conn.execute(
                "INSERT INTO corrections VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT(episode, frame) "
                "DO UPDATE SET decision=excluded.decision, action=excluded.action, "
                "reviewer=excluded.reviewer, updated_at=excluded.updated_at",
                (episode, frame, decision, action, reviewer, at),
            )
        cursor = conn.execute(
            "INSERT INTO journal (episode, frame, decision, action, reviewer, client, at, "
            "request) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            (episode, frame, decision, action, reviewer, client, at, request),
        )
        return Recorded(correction, previous, int(cursor.lastrowid or 0))

    def close(self) -> None:
        """Close the database; every write made is already on disk."""
        with self._lock:
            self._conn.close()

    def __enter__(self) -> CorrectionsStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _correction_of(row: Sequence[Any]) -> Correction:
    episode, frame, decision, action, reviewer, updated_at = row
    return Correction(
        int(episode), int(frame), decision, _action_of(action), reviewer or "", updated_at or ""
    )


def _read_sqlite(path: Path) -> Corrections:
    """Read a corrections database without writing to it (read-only mode)."""
    if not path.exists():
        raise FormatError("no such corrections file", path=path)
    try:
        conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
            rows = conn.execute(
                "SELECT episode, frame, decision, action, reviewer, updated_at FROM corrections"
            ).fetchall()
        finally:
            conn.close()
    except sqlite3.DatabaseError as exc:
        raise FormatError(f"not a corrections database ({exc})", path=path) from None
    return Corrections([_correction_of(r) for r in rows], json.loads(meta.get("dataset", "{}")))


# ------------------------------------------------------------------------------ JSON
def _read_json(path: Path) -> Corrections:
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise FormatError("no such corrections file", path=path) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FormatError(f"corrections file is not valid JSON ({exc})", path=path) from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise FormatError(
            f'not a demosift corrections file (expected "format": "{FORMAT}")', path=path
        )
    if doc.get("format_version") != FORMAT_VERSION:
        raise FormatError(
            f"corrections format_version {doc.get('format_version')!r} is not "
            f"supported (expected {FORMAT_VERSION})",
            path=path,
        )
    items = []
    for i, entry in enumerate(doc.get("corrections", [])):
        try:
            items.append(
                Correction(
                    int(entry["episode"]),
                    int(entry["frame"]),
                    entry["decision"],
                    entry.get("action"),
                    entry.get("reviewer", ""),
                    entry.get("updated_at", ""),
                )
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise FormatError(f"correction #{i} is malformed ({exc})", path=path) from None
    return Corrections(items, doc.get("dataset"))


def write_json(corrections: Corrections, path: str | Path) -> Path:
    """Write corrections as JSON, atomically."""
    path = Path(path)
    doc = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "dataset": corrections.dataset,
        "corrections": [
            {k: (list(v) if k == "action" and v is not None else v) for k, v in asdict(c).items()}
            for c in (corrections[k] for k in corrections)
        ],
    }
    with atomic_file(path) as tmp:
        tmp.write_text(json.dumps(doc, indent=1))
    return path


def load_corrections(path: str | Path) -> Corrections:
    """Read corrections from ``.json`` or ``.sqlite`` (``.db`` too), detected by extension."""
    path = Path(path)
    if path.suffix.lower() in (".sqlite", ".sqlite3", ".db"):
        return _read_sqlite(path)
    if path.suffix.lower() == ".json":
        return _read_json(path)
    raise FormatError("unknown corrections file type; use .json or .sqlite", path=path)
