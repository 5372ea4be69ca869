"""The contract every detector and cleaning method shares.

Every detector produces an :class:`IssueReport`: per frame (or per episode) a ``score`` with a
documented direction, a boolean ``is_issue``, the stable ``ids`` of the rows it scored, and the
method's ``info`` (thresholds, fold assignment, ...), plus a dataset-level ``summary``;
:meth:`IssueReport.to_table` gives it as a pyarrow table keyed on the ids. Reports, plots,
treatments and the review app read only this table. Every cleaning method returns a
:class:`CleaningResult` holding a **new** :class:`~demosift.data.Demonstrations` and its
report; the input is never mutated.

:class:`CleaningMethod` follows scikit-learn's estimator discipline: ``__init__`` only stores
its arguments, which are validated against the class's ``_parameter_constraints`` (scikit-learn's
constraint language, checked by scikit-learn's validator) when ``score``/``clean``/``treat`` run
(an invalid one raises :class:`~demosift.errors.ConfigError`); ``get_params``, ``set_params``
and :func:`sklearn.base.clone` work on every method; ``score`` never changes the method. The
class implements ``get_params``/``set_params`` itself instead of inheriting
:class:`sklearn.base.BaseEstimator` because importing ``sklearn.base`` takes seconds (2-3 s
measured on the 2-core dev machine) and ``demosift.clean`` is imported by every CLI command and
by the review server; scikit-learn is imported only when parameters are validated. The base
class fills every report's ``ids`` from the dataset scored, so a method need not.
"""

from __future__ import annotations

import functools
import inspect
import json
from abc import ABCMeta, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError, DatasetError

REPORT_FORMAT_VERSION = 1
SEGMENT_DTYPE = np.dtype([("episode", "i8"), ("start", "i8"), ("stop", "i8"), ("score", "f8")])
"""Contract 3: one row per segment (repeated in :mod:`demosift.clean.segments`)."""


def _as_segments(value: Any) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype == SEGMENT_DTYPE:
        return arr
    out = np.zeros(len(arr), dtype=SEGMENT_DTYPE)
    if len(arr):
        for name in SEGMENT_DTYPE.names:
            out[name] = arr[name]
    return out


@dataclass
class IssueReport:
    """One detector's findings.

    Attributes
    ----------
    method
        The method's name (``"low_confidence"``, ``"jitter"``, ``"coherence"``...).
    level
        ``"frame"`` (N rows) or ``"episode"`` (E rows).
    scores
        Float array, one per frame or episode; **higher means more suspect**.
    is_issue
        Boolean array of the same length: the method's decision.
    info
        JSON-able parameters and decisions (threshold used, fold ids, ...).
    arrays
        Other per-row arrays worth keeping (``heldout_predictions``, ``control_change``...).
    summary
        Dataset-level figures (counts, shares, threshold value).
    segments
        Contiguous suspect runs (:data:`demosift.clean.segments.SEGMENT_DTYPE`: ``episode``,
        ``start``, ``stop`` flat rows of the scored dataset, stop exclusive, ``score``), sorted
        by score descending; 0 rows when the method does not segment. ``arrays["segment"]``
        (int64, -1 = none) indexes each frame into it.
    ids
        int64, one per row: the stable frame ids (level ``"frame"``) or episode ids (level
        ``"episode"``) of the dataset scored (:attr:`Demonstrations.frame_ids`); filled by the
        method's base class. ``None`` only for a report built by hand or read from a file
        written before ids existed.
    """

    method: str
    level: Literal["frame", "episode"]
    scores: np.ndarray
    is_issue: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    segments: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=SEGMENT_DTYPE))
    ids: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.segments = _as_segments(self.segments)
        self.scores = np.asarray(self.scores, dtype=np.float64)
        self.is_issue = np.asarray(self.is_issue, dtype=bool)
        if self.scores.shape != self.is_issue.shape:
            raise ValueError(
                f"scores {self.scores.shape} and is_issue {self.is_issue.shape} differ"
            )
        if self.level not in ("frame", "episode"):
            raise ValueError(f"level must be 'frame' or 'episode', got {self.level!r}")
        if self.ids is not None:
            self.ids = np.asarray(self.ids, dtype=np.int64).reshape(-1)
            if self.ids.shape != self.scores.shape:
                raise ValueError(f"ids {self.ids.shape} and scores {self.scores.shape} differ")

    @property
    def n_issues(self) -> int:
        return int(self.is_issue.sum())

    @property
    def id_name(self) -> str:
        """``"frame_id"`` or ``"episode_id"``: what the ids are."""
        return f"{self.level}_id"

    def dataset_ids(self, demos: Demonstrations) -> np.ndarray:
        """The ids of ``demos`` at this report's level (frame or episode ids)."""
        return demos.frame_ids if self.level == "frame" else demos.episode_ids

    def with_ids_of(self, demos: Demonstrations) -> IssueReport:
        """Set ``ids`` from ``demos``, the dataset this report scored row for row; returns self."""
        ids = self.dataset_ids(demos)
        if len(ids) != len(self.scores):
            raise DatasetError(
                f"the {self.method} report has {len(self.scores)} rows but the dataset has "
                f"{len(ids)} {self.level}s",
                path=demos.source,
            )
        self.ids = np.array(ids, dtype=np.int64)
        return self

    def take(self, rows: Any, demos: Demonstrations | None = None) -> IssueReport:
        """The report's rows ``rows`` (positions), in that order; per-row arrays follow.

        Segments follow when ``demos`` (the dataset the new rows belong to) is given and all of
        a segment's frames are kept, consecutive and in order; the others are dropped (without
        ``demos`` all are, since their episode numbers would be unknown).
        """
        rows = np.asarray(rows, dtype=np.int64)
        n = len(self.scores)
        new_position = np.full(n, -1, dtype=np.int64)
        new_position[rows] = np.arange(len(rows))
        arrays = {k: np.asarray(v)[rows] for k, v in self.arrays.items() if len(v) == n}
        return IssueReport(
            method=self.method,
            level=self.level,
            scores=self.scores[rows],
            is_issue=self.is_issue[rows],
            info=dict(self.info),
            arrays=arrays,
            summary=dict(self.summary),
            ids=None if self.ids is None else self.ids[rows],
            segments=self._moved_segments(new_position, demos, arrays),
        )

    def _moved_segments(
        self, new_position: np.ndarray, demos: Demonstrations | None, arrays: dict
    ) -> np.ndarray:
        """The segments at their rows' new positions (see :meth:`take`).

        ``arrays["segment"]`` (already moved with the rows) is renumbered to match.
        """
        keep = np.zeros(len(self.segments), dtype=bool)
        moved = self.segments.copy()
        if self.level == "frame" and demos is not None:
            for i, (start, stop) in enumerate(
                zip(self.segments["start"].tolist(), self.segments["stop"].tolist())
            ):
                pos = new_position[start:stop]
                if len(pos) and (pos >= 0).all() and (np.diff(pos) == 1).all():
                    keep[i] = True
                    moved["start"][i], moved["stop"][i] = pos[0], pos[-1] + 1
            if keep.any():
                moved["episode"][keep] = np.asarray(demos.episode_index)[moved["start"][keep]]
        renumber = np.full(len(self.segments) + 1, -1, dtype=np.int64)
        renumber[np.flatnonzero(keep)] = np.arange(int(keep.sum()))
        if "segment" in arrays:
            of_frame = np.asarray(arrays["segment"], dtype=np.int64)
            known = (of_frame >= 0) & (of_frame < len(self.segments))  # -1: in no segment
            arrays["segment"] = renumber[np.where(known, of_frame, -1)]
        return moved[keep]

    def for_ids(
        self, ids: Any, *, source: Any = None, demos: Demonstrations | None = None
    ) -> IssueReport:
        """The rows of these ids, in their order (e.g. the frames a filter kept).

        ``demos``, the dataset of those ids, lets whole segments follow (see :meth:`take`).

        Raises :class:`~demosift.errors.DatasetError` naming the first id the report lacks.
        """
        if self.ids is None:
            raise DatasetError(
                f"this {self.method} report records no ids (written before ids existed); "
                "score the dataset again",
                path=source,
            )
        wanted = np.asarray(ids, dtype=np.int64)
        order = np.argsort(self.ids, kind="stable")
        pos = np.searchsorted(self.ids[order], wanted)
        pos = np.minimum(pos, len(order) - 1)
        found = self.ids[order][pos] == wanted
        if not found.all():
            missing = wanted[~found]
            raise DatasetError(
                f"the {self.method} report has no row for {self.id_name} {int(missing[0])} "
                f"({missing.size} of {wanted.size} missing): it scored another dataset",
                path=source,
            )
        return self.take(order[pos], demos)

    def reindex(self, ids: Any, demos: Demonstrations | None = None) -> IssueReport:
        """The report over exactly these ids; an id it never scored gets no score.

        ``demos``, the dataset of ``ids``, lets whole segments follow (see :meth:`take`).

        The rows of ``ids`` the report lacks get a NaN score, ``is_issue`` False and per-row
        arrays filled with NaN (floats), -1 (integers) or False (booleans); the report's ids
        must all be among ``ids``. Used to write a step's scores against its input file when
        an earlier step removed frames (``clean --cbf --lcc --save-scores``).
        """
        if self.ids is None:
            raise DatasetError(f"this {self.method} report records no ids to reindex by")
        ids = np.asarray(ids, dtype=np.int64)
        order = np.argsort(ids, kind="stable")
        pos = np.minimum(np.searchsorted(ids[order], self.ids), len(ids) - 1)
        if not np.array_equal(ids[order][pos], self.ids):
            raise DatasetError(
                f"the {self.method} report scored {self.id_name}s that are not in the dataset"
            )
        target = order[pos]
        n, m = len(ids), len(self.scores)
        scores = np.full(n, np.nan)
        scores[target] = self.scores
        is_issue = np.zeros(n, dtype=bool)
        is_issue[target] = self.is_issue
        arrays = {}
        for name, values in self.arrays.items():
            arr = np.asarray(values)
            if arr.ndim == 0 or len(arr) != m:
                arrays[name] = arr
                continue
            fill: Any = False if arr.dtype == bool else -1
            if np.issubdtype(arr.dtype, np.floating):
                fill = np.nan
            out = np.full((n, *arr.shape[1:]), fill, dtype=arr.dtype)
            out[target] = arr
            arrays[name] = out
        return IssueReport(
            method=self.method,
            level=self.level,
            scores=scores,
            is_issue=is_issue,
            info=dict(self.info),
            arrays=arrays,
            summary=dict(self.summary),
            ids=ids.copy(),
            segments=self._moved_segments(target, demos, arrays),
        )

    def to_table(self) -> Any:
        """The report as a :class:`pyarrow.Table`, one row per scored frame or episode.

        Columns: ``frame_id`` / ``episode_id`` (the key; row positions when the report has no
        ids), ``score``, ``is_issue``, then every per-row array of :attr:`arrays` (a
        multi-column array becomes a fixed-size list column). The schema's metadata holds
        ``method`` and ``level``.
        """
        import pyarrow as pa

        n = len(self.scores)
        ids = np.arange(n, dtype=np.int64) if self.ids is None else self.ids
        columns: dict[str, Any] = {
            self.id_name: pa.array(ids, type=pa.int64()),
            "score": pa.array(self.scores),
            "is_issue": pa.array(self.is_issue),
        }
        for name, values in self.arrays.items():
            arr = np.asarray(values)
            if arr.ndim == 0 or len(arr) != n or name in columns:
                continue
            columns[name] = _arrow_column(arr)
        table = pa.table(columns)
        return table.replace_schema_metadata({"method": self.method, "level": self.level})

    def save(self, path: str | Path) -> Path:
        """Write the report to an HDF5 file (group ``report``), atomically.

        Layout: ``report/scores``, ``report/is_issue``, ``report/ids`` (the stable ids),
        ``report/segments`` (compound :data:`SEGMENT_DTYPE`), ``report/arrays/<name>``; attributes
        ``method``, ``level``, ``info`` and ``summary`` (JSON strings), ``format_version``.
        """
        import h5py

        from demosift.data.atomic import atomic_file
        from demosift.data.metadata import to_jsonable

        path = Path(path)
        with atomic_file(path) as tmp, h5py.File(tmp, "w") as f:
            g = f.create_group("report")
            g.attrs["format_version"] = REPORT_FORMAT_VERSION
            g.attrs["method"] = self.method
            g.attrs["level"] = self.level
            g.attrs["info"] = json.dumps(to_jsonable(self.info))
            g.attrs["summary"] = json.dumps(to_jsonable(self.summary))
            g.create_dataset("scores", data=self.scores)
            g.create_dataset("is_issue", data=self.is_issue)
            if len(self.segments):
                g.create_dataset("segments", data=self.segments)
            if self.ids is not None:
                g.create_dataset("ids", data=self.ids)
            arrays = g.create_group("arrays")
            for name, arr in self.arrays.items():
                arrays.create_dataset(name, data=np.asarray(arr))
        return path

    @classmethod
    def load(cls, path: str | Path) -> IssueReport:
        """Read a report written by :meth:`save`."""
        import h5py

        from demosift.errors import FormatError

        path = Path(path)
        try:
            with h5py.File(path, "r") as f:
                if "report" not in f:
                    raise FormatError("no 'report' group: not a demosift scores file", path=path)
                g = f["report"]
                version = int(g.attrs.get("format_version", -1))
                if version != REPORT_FORMAT_VERSION:
                    raise FormatError(
                        f"report format_version {version} is not supported "
                        f"(expected {REPORT_FORMAT_VERSION})",
                        path=path,
                    )
                return cls(
                    method=str(g.attrs["method"]),
                    level=str(g.attrs["level"]),  # type: ignore[arg-type]
                    scores=g["scores"][:],
                    is_issue=g["is_issue"][:],
                    info=json.loads(g.attrs["info"]),
                    arrays={k: v[:] for k, v in g["arrays"].items()},
                    summary=json.loads(g.attrs["summary"]),
                    segments=g["segments"][:] if "segments" in g else np.zeros(0, SEGMENT_DTYPE),
                    ids=g["ids"][:] if "ids" in g else None,
                )
        except OSError as exc:
            raise FormatError(f"cannot read scores file ({exc})", path=path) from None


def _arrow_column(arr: np.ndarray) -> Any:
    """A pyarrow column of a per-row array (rows of a 2-D or higher array as fixed-size lists)."""
    import pyarrow as pa

    if arr.ndim == 1:
        return pa.array(arr)
    width = int(np.prod(arr.shape[1:]))
    flat = pa.array(np.ascontiguousarray(arr).reshape(-1))
    return pa.FixedSizeListArray.from_arrays(flat, width)


def group_indices(
    demos: Demonstrations, group_by: str | None, *, verb: str, hint: str = ""
) -> dict[Any, np.ndarray]:
    """Episode positions per ``group_by`` value, checked (one group of all when None).

    A key that no episode's meta has is a :class:`~demosift.errors.ConfigError` naming the
    keys there are (a typo would otherwise put every episode in one group without a word);
    episodes that leave it unset form one more group, with a ``DatasetWarning``. ``verb``
    says what the method does per group (``"score"``, ``"compare"``); ``hint``: a sentence
    the warning adds. The one check of every method's ``group_by``.
    """
    if group_by is None:
        return {None: np.arange(demos.n_episodes)}
    from demosift.errors import did_you_mean

    meta = demos.episode_meta
    if not any(group_by in m for m in meta):
        keys = sorted({k for m in meta for k in m})
        raise ConfigError(
            f"group_by={group_by!r}: no episode has this metadata key (keys: "
            f"{', '.join(keys) or 'none'}); pass group_by=None to {verb} every episode as one "
            "group." + did_you_mean(group_by, keys)
        )
    unset = sum(m.get(group_by) is None for m in meta)
    if unset:
        import warnings

        from demosift.data.validation import DatasetWarning

        alone = unset == demos.n_episodes
        warnings.warn(
            f"{unset} of {demos.n_episodes} episodes have no {group_by!r} metadata; "
            + ("every episode is" if alone else "they are")
            + f" {verb.rstrip('e')}ed together as one {'' if alone else 'more '}group instead "
            f"of per {group_by}.{' ' + hint if hint else ''} Pass group_by=None to {verb} every "
            "episode as one group on purpose.",
            DatasetWarning,
            stacklevel=4,
        )
    return demos.group_indices(group_by)


@dataclass
class CleaningResult:
    """A cleaned dataset and the reports of the methods that produced it, in order."""

    demos: Demonstrations
    reports: list[IssueReport]

    @property
    def report(self) -> IssueReport:
        """The last method's report (the only one for a single method)."""
        return self.reports[-1]


@dataclass(frozen=True)
class Interval:
    """A numeric range in ``_parameter_constraints`` (scikit-learn's ``Interval``, declared
    without importing scikit-learn): ``Interval(int, 1, None)`` is an integer >= 1.

    ``closed`` is ``"both"``, ``"left"``, ``"right"`` or ``"neither"``; ``None`` ends are open.
    """

    type: type
    left: float | None
    right: float | None
    closed: str = "both"


def Options(*values: str) -> frozenset[str]:  # noqa: N802 - reads as a constraint, like StrOptions
    """The allowed strings of a parameter in ``_parameter_constraints`` (``StrOptions``)."""
    return frozenset(values)


def _sklearn_constraint(constraint: Any) -> Any:
    """A constraint of the light declaration in scikit-learn's own terms."""
    import numbers

    from sklearn.utils._param_validation import Interval as SkInterval
    from sklearn.utils._param_validation import StrOptions

    if isinstance(constraint, Interval):
        kind = numbers.Integral if constraint.type is int else numbers.Real
        closed = constraint.closed  # an open end (None) cannot be closed
        if constraint.left is None:
            closed = {"both": "right", "left": "neither"}.get(closed, closed)
        if constraint.right is None:
            closed = {"both": "left", "right": "neither"}.get(closed, closed)
        return SkInterval(kind, constraint.left, constraint.right, closed=closed)
    if isinstance(constraint, frozenset):
        return StrOptions(set(constraint))
    return constraint


class _MethodMeta(ABCMeta):
    """Wraps every ``score`` / ``clean`` / ``treat`` a method class defines (see below)."""

    def __new__(mcls, name: str, bases: tuple, namespace: dict, **kwargs: Any) -> type:
        for entry in ("score", "clean", "treat"):
            if entry in namespace and callable(namespace[entry]):
                namespace[entry] = _checked(namespace[entry])
        return super().__new__(mcls, name, bases, namespace, **kwargs)


def _checked(run: Callable[..., Any]) -> Callable[..., Any]:
    """Validate the parameters first; give the reports the ids of the dataset scored."""
    if getattr(run, "__isabstractmethod__", False):
        return run

    @functools.wraps(run)
    def entry(self: CleaningMethod, demos: Demonstrations, *args: Any, **kwargs: Any) -> Any:
        self._validate_params()
        out = run(self, demos, *args, **kwargs)
        for report in out.reports if isinstance(out, CleaningResult) else [out]:
            if isinstance(report, IssueReport) and report.ids is None:
                if len(report.scores) == len(report.dataset_ids(demos)):
                    report.with_ids_of(demos)
        return out

    return entry


class CleaningMethod(metaclass=_MethodMeta):
    """Base of every cleaning method: parameters in ``__init__``, work in ``score``/``clean``.

    Subclasses store their constructor arguments unchanged as attributes of the same name
    (scikit-learn's convention) and declare what each may be in ``_parameter_constraints``
    (scikit-learn's constraint language: types, ``"boolean"``, ``callable``, ``None``,
    ``"no_validation"``, plus this module's :class:`Interval` and :func:`Options` for
    scikit-learn's ``Interval`` and ``StrOptions``). The base class checks them each time
    ``score``, ``clean`` or ``treat`` runs, and fills the ``ids`` of the reports they return
    from the dataset they scored.

    Examples
    --------
    >>> class Smooth(CleaningMethod):
    ...     _parameter_constraints = {"width": [Interval(int, 1, None)], "mode": [Options("a")]}
    """

    name: str = "method"
    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {}

    @abstractmethod
    def score(self, demos: Demonstrations) -> IssueReport:
        """Find issues without repairing them."""

    @abstractmethod
    def clean(self, demos: Demonstrations) -> CleaningResult:
        """Find issues and return a repaired copy of ``demos``."""

    @classmethod
    def _get_param_names(cls) -> list[str]:
        """The constructor's parameter names, in signature order."""
        sig = inspect.signature(cls.__init__)
        return [
            p.name
            for p in sig.parameters.values()
            if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        ]

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The constructor arguments and their current values (scikit-learn's ``get_params``).

        With ``deep``, parameters that are themselves estimators add their own as
        ``<name>__<param>``.
        """
        out: dict[str, Any] = {}
        for name in self._get_param_names():
            value = getattr(self, name)
            if deep and hasattr(value, "get_params") and not isinstance(value, type):
                out.update({f"{name}__{k}": v for k, v in value.get_params().items()})
            out[name] = value
        return out

    def set_params(self, **params: Any) -> CleaningMethod:
        """Set constructor arguments (scikit-learn's ``set_params``); returns self.

        Unknown names raise :class:`~demosift.errors.ConfigError` with a "did you mean".
        """
        from demosift.errors import did_you_mean

        valid = self._get_param_names()
        for key, value in params.items():
            name, _, sub = key.partition("__")
            if name not in valid:
                raise ConfigError(
                    f"{type(self).__name__} has no parameter {name!r}." + did_you_mean(name, valid)
                )
            if sub:
                getattr(self, name).set_params(**{sub: value})
            else:
                setattr(self, name, value)
        return self

    def _validate_params(self) -> None:
        """Check every parameter against ``_parameter_constraints`` (a ConfigError if not)."""
        if not self._parameter_constraints:
            return
        from sklearn.utils._param_validation import (
            InvalidParameterError,
            validate_parameter_constraints,
        )

        try:
            validate_parameter_constraints(
                {
                    name: [_sklearn_constraint(c) for c in constraints]
                    for name, constraints in self._parameter_constraints.items()
                },
                self.get_params(deep=False),
                caller_name=type(self).__name__,
            )
        except InvalidParameterError as exc:
            raise ConfigError(str(exc) + self._suggestion()) from None

    def _suggestion(self) -> str:
        """A "did you mean" for a string parameter that is none of its allowed options."""
        from demosift.errors import did_you_mean

        params = self.get_params(deep=False)
        for name, constraints in self._parameter_constraints.items():
            value = params.get(name)
            options = [o for c in constraints if isinstance(c, frozenset) for o in c]
            if isinstance(value, str) and options and value not in options:
                return did_you_mean(value, options)
        return ""

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params(deep=False).items())
        return f"{type(self).__name__}({args})"
