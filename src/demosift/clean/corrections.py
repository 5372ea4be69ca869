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
  client, at)``: every write ever made, in order (two tabs correcting at once lose nothing).

The dataset ``fingerprint`` (:func:`dataset_fingerprint`) guards against applying corrections to
a different dataset than the one reviewed.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import sqlite3
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import asdict, dataclass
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
def connect(path: str | Path, dataset: dict[str, Any] | None = None) -> sqlite3.Connection:
    """Open (creating if needed) a corrections database; durable settings applied.

    With ``dataset`` given, the header is stored on creation and, on reopening, checked to
    match (a different fingerprint raises :class:`DatasetError`).
    """
    path = Path(path)
    try:
        conn = sqlite3.connect(path, isolation_level=None, check_same_thread=False, timeout=30)
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=FULL")
        conn.executescript(_SCHEMA)
    except sqlite3.DatabaseError as exc:
        raise FormatError(f"not a corrections database ({exc})", path=path) from None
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
            path=path,
        )
    if dataset is not None:
        stored = json.loads(meta["dataset"]) if "dataset" in meta else None
        if stored is None:
            conn.execute(
                "INSERT OR REPLACE INTO meta VALUES ('dataset', ?)", (json.dumps(dataset),)
            )
        elif stored.get("fingerprint") != dataset.get("fingerprint"):
            raise DatasetError(
                "this corrections database belongs to another dataset (fingerprint "
                f"{stored.get('fingerprint')}, expected {dataset.get('fingerprint')}); "
                "choose another --corrections path",
                path=path,
            )
    return conn


def record(conn: sqlite3.Connection, correction: Correction, *, client: str = "") -> Correction:
    """Store one correction durably (latest per frame, plus a journal line); returns it stamped."""
    stamped = Correction(
        correction.episode,
        correction.frame,
        correction.decision,
        correction.action,
        correction.reviewer,
        correction.updated_at or _now(),
    )
    action = None if stamped.action is None else json.dumps(list(stamped.action))
    with conn:  # one transaction: both rows or neither
        conn.execute("BEGIN IMMEDIATE")
        conn.execute(
            "INSERT INTO corrections VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT(episode, frame) DO "
            "UPDATE SET decision=excluded.decision, action=excluded.action, "
            "reviewer=excluded.reviewer, updated_at=excluded.updated_at",
            (
                stamped.episode,
                stamped.frame,
                stamped.decision,
                action,
                stamped.reviewer,
                stamped.updated_at,
            ),
        )
        conn.execute(
            "INSERT INTO journal (episode, frame, decision, action, reviewer, client, at) "
            "VALUES (?, ?, ?, ?, ?, ?, ?)",
            (
                stamped.episode,
                stamped.frame,
                stamped.decision,
                action,
                stamped.reviewer,
                client,
                stamped.updated_at,
            ),
        )
    return stamped


def delete(conn: sqlite3.Connection, episode: int, frame: int, *, client: str = "") -> None:
    """Forget the decision for one frame (an undo back to 'not reviewed'), journalled."""
    with conn:
        conn.execute("BEGIN IMMEDIATE")
        conn.execute("DELETE FROM corrections WHERE episode=? AND frame=?", (episode, frame))
        conn.execute(
            "INSERT INTO journal (episode, frame, decision, action, reviewer, client, at) "
            "VALUES (?, ?, 'undo', NULL, '', ?, ?)",
            (episode, frame, client, _now()),
        )


def _read_sqlite(path: Path) -> Corrections:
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
    items = [
        Correction(int(e), int(f), d, None if a is None else tuple(json.loads(a)), r or "", u or "")
        for e, f, d, a, r, u in rows
    ]
    return Corrections(items, json.loads(meta.get("dataset", "{}")))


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
