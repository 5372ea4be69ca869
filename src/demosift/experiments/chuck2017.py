"""Chuck et al. 2017 end to end on the simulated part-extraction task.

The paper's protocol (sections IV and VII): 8 operators each demonstrate the same 60 training
initial states; for every operator and every treatment of their data a policy is trained with
the same number of iterations and rolled out on the same 30 test initial states (100 steps).
The headline is the mean success over operators, and each treatment's paired difference to the
baseline with its standard error (figure 1).

This module runs that protocol on :mod:`demosift.sim` and returns a :class:`Chuck2017Results`;
:mod:`demosift.experiments.chuck2017_report` turns it into tables, figures and a report.

Work is organised in *jobs*, one per (data seed, operator): simulate (once per data seed),
score the operator with low-confidence cross-validation, build every treated dataset, train
every (treatment, training seed) policy of that operator (batched together when the policy
class trains faster as an ensemble), and roll each out. Each job's result is cached as JSON
under ``cache_dir`` keyed by a hash of the configuration, so an interrupted run resumes where it
stopped; jobs run in parallel worker processes with joblib.

Treatments (names used in results):

============== ==============================================================================
baseline       the raw demonstrations
jitter         JC: 5th-order Butterworth low-pass on each trajectory's controls (0.2 Hz)
lcc            LCC: flagged frames corrected by the expert (the simulator's oracle)
combined       LCC then JC (the paper's order)
lcc_remove     R-A: flagged frames removed
lcc_select     R-S: a simulated reviewer removes the flagged frames it judges wrong
lcc_robot      Robot: flagged frames take the cross-validated policy's control
cbf            coherence-based filtering (Remy et al.): train on the largest candidate set
oracle         every frame relabelled by the expert (an upper bound on cleaning)
jitter@<hz>    jitter correction at another cutoff (the cutoff sweep)
jitter_targeted  only the frames with energy above the task's band, filtered without smearing
               switches, refused when a held-out check finds it harmful
               (:class:`~demosift.clean.jitter_targeted.TargetedJitterCorrection`)
============== ==============================================================================
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from demosift.data.atomic import atomic_file
from demosift.data.demonstrations import Demonstrations
from demosift.data.labels import MISTAKE_JITTER, MISTAKE_OBSTRUCTIVE
from demosift.errors import ConfigError, did_you_mean
from demosift.experiments.stats import auroc, precision_recall

MAIN_TREATMENTS = (
    "baseline",
    "jitter",
    "lcc",
    "combined",
    "lcc_remove",
    "lcc_select",
    "lcc_robot",
    "cbf",
    "oracle",
    "jitter_targeted",
)
TREATMENT_LABELS = {
    "baseline": "Baseline",
    "jitter": "JC",
    "lcc": "LCC (expert)",
    "combined": "LCC + JC",
    "lcc_remove": "R-A",
    "lcc_select": "R-S",
    "lcc_robot": "Robot",
    "cbf": "CBF",
    "oracle": "Oracle relabel",
    "jitter_targeted": "JC targeted",
}
#: The paper's figure 1 and 6 numbers (absolute success, percent) for the report.
PAPER_SUCCESS = {"baseline": 62.5, "jitter": 70.0, "lcc": 70.3, "combined": 73.7}
PAPER_DIFFERENCE = {  # figure 1: difference to baseline, percentage points, with SE
    "jitter": (7.5, 2.0),
    "lcc": (7.8, 4.0),
    "combined": (11.2, 2.0),
}
PAPER_TRAINING_ERROR = {  # table I, percent, with SE
    "jitter": (9.87, 0.29),
    "lcc": (18.92, 0.28),
    "combined": (10.89, 0.42),
    "baseline": (20.31, 0.41),
}
CACHE_VERSION = 2
LCC_TREATMENTS = frozenset({"lcc", "combined", "lcc_remove", "lcc_select", "lcc_robot"})


@dataclass(frozen=True)
class Chuck2017Config:
    """Every setting of the experiment; saved beside the results so a run can be repeated.

    Parameters
    ----------
    n_operators, n_episodes
        Simulated operators and demonstrations per operator (paper: 8 x 60).
    n_test_states
        Fixed test initial states per policy (paper: 30).
    max_steps
        Steps per test rollout (paper: 100).
    image_size
        Side of the overhead camera image (paper: 250; 64 by default for speed).
    policy
        ``"conv"`` (the paper's network on images) or ``"mlp"`` (on the state vector).
    treatments
        Treatment names to run (see the module docstring); ``baseline`` is always included.
    cutoff_sweep
        Extra jitter-correction cutoffs in Hz (each becomes treatment ``jitter@<hz>``).
    data_seeds, train_seeds
        Seeds of data generation and of policy training; every combination is run.
    n_folds
        ``K`` for low-confidence cross-validation (paper: 11 training folds + 1 test fold).
    threshold
        LCC threshold: a number (normalised error), ``"knee"`` or ``"q0.95"``. Default
        ``"q0.95"``: the paper selected "only 5% of the highest-error data" and reports that its
        0.65 normalised error did that; its normalisation is unstated, so the share is the part
        we can reproduce. The share our 0.65 would flag is reported beside it.
    cutoff_hz, filter_order
        Jitter correction's Butterworth cutoff and order (paper: 0.2 Hz, 5).
    iterations, batch_size, lr
        Policy training (fixed iterations, as the paper compares at fixed iterations);
        ``None`` keeps :class:`demosift.policies.TrainConfig`'s defaults.
    scoring_iterations
        Iterations of the LCC fold models (default: ``iterations``).
    reviewer_tolerance
        The simulated R-S reviewer removes a flagged frame when the squared distance between
        the demonstrated and the expert's control exceeds this (in normalised action units).
    n_jobs
        Parallel worker processes (each trains with one torch thread).
    """

    n_operators: int = 8
    n_episodes: int = 60
    n_test_states: int = 30
    max_steps: int = 100
    image_size: int = 64
    policy: str = "conv"
    treatments: tuple[str, ...] = MAIN_TREATMENTS
    cutoff_sweep: tuple[float, ...] = (0.1, 0.4, 0.7, 1.0, 1.4)
    data_seeds: tuple[int, ...] = (0,)
    train_seeds: tuple[int, ...] = (0, 1, 2)
    n_folds: int = 11
    threshold: float | str = "q0.95"
    cutoff_hz: float = 0.2
    filter_order: int = 5
    iterations: int | None = None
    batch_size: int | None = None
    lr: float | None = None
    scoring_iterations: int | None = None
    reviewer_tolerance: float = 0.25
    n_jobs: int = 2

    def __post_init__(self) -> None:
        for name in ("n_operators", "n_episodes", "n_test_states", "max_steps", "image_size"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)!r}")
        if self.policy not in ("conv", "mlp"):
            raise ConfigError(f"policy must be 'conv' or 'mlp', got {self.policy!r}")
        for t in self.treatments:
            if t not in MAIN_TREATMENTS:
                raise ConfigError(
                    f"unknown treatment {t!r}; choose from {MAIN_TREATMENTS}."
                    + did_you_mean(t, MAIN_TREATMENTS)
                )
        if "baseline" not in self.treatments:
            object.__setattr__(self, "treatments", ("baseline", *self.treatments))
        object.__setattr__(self, "treatments", tuple(self.treatments))
        object.__setattr__(self, "cutoff_sweep", tuple(float(c) for c in self.cutoff_sweep))
        object.__setattr__(self, "data_seeds", tuple(int(s) for s in self.data_seeds))
        object.__setattr__(self, "train_seeds", tuple(int(s) for s in self.train_seeds))
        if not self.data_seeds or not self.train_seeds:
            raise ConfigError("data_seeds and train_seeds need at least one seed each")
        nyquist = 0.5 / 0.35
        for c in (self.cutoff_hz, *self.cutoff_sweep):
            if not 0 < c < nyquist:
                raise ConfigError(f"cutoff {c} Hz must lie in (0, {nyquist:.3f}) (Nyquist)")
        if self.n_episodes < self.n_folds + 1:
            raise ConfigError(
                f"n_episodes ({self.n_episodes}) must be at least n_folds + 1 "
                f"({self.n_folds + 1}): every fold needs an episode"
            )

    @property
    def all_treatments(self) -> tuple[str, ...]:
        """Main treatments plus the cutoff sweep's ``jitter@<hz>`` entries."""
        sweep = tuple(sweep_name(c) for c in self.cutoff_sweep if c != self.cutoff_hz)
        return (*self.treatments, *sweep)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> Chuck2017Config:
        """Build from a dict; unknown keys raise :class:`ConfigError` with a "did you mean"."""
        names = [f.name for f in dataclasses.fields(cls)]
        for key in values:
            if key not in names:
                raise ConfigError(f"unknown setting {key!r}." + did_you_mean(key, names))
        converted = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
        return cls(**converted)

    def fingerprint(self) -> str:
        """Hash of every setting that changes a job's result.

        Leaves out ``n_jobs`` and ``data_seeds``: a job is one data seed, so adding seeds to a
        run reuses the jobs already cached.
        """
        values = {k: v for k, v in self.to_dict().items() if k not in ("n_jobs", "data_seeds")}
        values["code"] = code_fingerprint()
        text = json.dumps({"v": CACHE_VERSION, **values}, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    # -------------------------------------------------------------- presets
    @classmethod
    def paper(cls, **changes: Any) -> Chuck2017Config:
        """The paper's protocol (8 operators x 60 demos, 30 test states) at 64 x 64."""
        return cls(**changes)

    @classmethod
    def demo(cls, **changes: Any) -> Chuck2017Config:
        """A few-minute version for ``demosift demo``: 4 operators x 30 demos, state policy,
        every treatment, 3 training seeds (about 2 minutes on 2 cores).
        """
        values: dict[str, Any] = dict(
            n_operators=4,
            n_episodes=30,
            n_test_states=30,
            image_size=32,
            policy="mlp",
            cutoff_sweep=(0.7,),
            train_seeds=(0, 1, 2),
            n_folds=5,
            iterations=600,
        )
        values.update(changes)
        return cls(**values)

    @classmethod
    def tiny(cls, **changes: Any) -> Chuck2017Config:
        """Seconds-long smoke configuration for tests (numbers mean nothing at this size)."""
        values: dict[str, Any] = dict(
            n_operators=2,
            n_episodes=6,
            n_test_states=3,
            max_steps=25,
            image_size=16,
            policy="mlp",
            treatments=(
                "baseline",
                "jitter",
                "lcc",
                "combined",
                "lcc_remove",
                "lcc_select",
                "lcc_robot",
                "cbf",
                "oracle",
            ),
            cutoff_sweep=(0.7,),
            train_seeds=(0,),
            n_folds=2,
            iterations=30,
            batch_size=32,
            n_jobs=1,
        )
        values.update(changes)
        return cls(**values)


def code_fingerprint() -> str:
    """Hash of demosift's own source files: a code change invalidates cached results."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:12]


def sweep_name(cutoff_hz: float) -> str:
    """Treatment name of a cutoff-sweep entry, e.g. ``jitter@0.4``."""
    return f"jitter@{cutoff_hz:g}"


@dataclass
class Chuck2017Results:
    """Everything the experiment measured; every number in the report comes from here.

    Attributes
    ----------
    config
        The configuration (as a dict).
    runs
        One dict per (data seed, operator, treatment, training seed): ``success_rate``,
        ``successes`` (per test state), ``training_error``, ``n_frames``, ``frames_changed``,
        ``train_seconds``, ``eval_seconds``.
    operators
        One dict per (data seed, operator): demonstration success, mistake shares, LCC and
        jitter detection quality against the simulator's labels, flagged counts, CBF sets,
        and per-episode error summaries (figure 7).
    curves
        Per (data seed, operator): sorted normalised CV errors and jitter control changes
        (figures 4 and 5) are kept in ``curves.npz`` beside ``results.json``.
    expert
        The scripted expert's own success on the test states.
    wall_seconds
        Wall time of this run (cached jobs cost nothing).
    """

    config: dict[str, Any]
    runs: list[dict[str, Any]] = field(default_factory=list)
    operators: list[dict[str, Any]] = field(default_factory=list)
    curves: dict[str, np.ndarray] = field(default_factory=dict)
    expert: dict[str, Any] = field(default_factory=dict)
    wall_seconds: float = 0.0
    cached_jobs: int = 0

    def to_json(self) -> dict[str, Any]:
        return {
            "config": self.config,
            "runs": self.runs,
            "operators": self.operators,
            "expert": self.expert,
            "wall_seconds": self.wall_seconds,
            "cached_jobs": self.cached_jobs,
        }

    def save(self, directory: str | Path) -> Path:
        """Write ``results.json`` and ``curves.npz`` into ``directory`` (atomically)."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        with atomic_file(directory / "results.json") as tmp:
            tmp.write_text(json.dumps(self.to_json(), indent=1, default=_json_default))
        with atomic_file(directory / "curves.npz") as tmp, open(tmp, "wb") as fh:
            np.savez_compressed(fh, **self.curves)
        return directory / "results.json"

    @classmethod
    def load(cls, directory: str | Path) -> Chuck2017Results:
        directory = Path(directory)
        doc = json.loads((directory / "results.json").read_text())
        curves_path = directory / "curves.npz"
        curves = {}
        if curves_path.exists():
            with np.load(curves_path, allow_pickle=False) as z:
                curves = {k: z[k] for k in z.files}
        doc.pop("summary", None)  # derived; recomputed by the report
        return cls(curves=curves, **doc)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON-able: {type(value).__name__}")


# ============================================================================ the run
ProgressCallback = Callable[[int, int, str], None]


def run_chuck2017(
    config: Chuck2017Config,
    *,
    cache_dir: str | Path | None = None,
    progress: ProgressCallback | None = None,
) -> Chuck2017Results:
    """Run the experiment (resuming from ``cache_dir`` when given) and return its results.

    Parameters
    ----------
    config
        What to run.
    cache_dir
        Where per-job results and simulated datasets are cached; ``None`` caches nothing.
    progress
        Called as ``progress(jobs_done, jobs_total, description)`` as jobs finish.
    """
    from joblib import Parallel, delayed

    start = time.perf_counter()
    cache = None if cache_dir is None else Path(cache_dir) / config.fingerprint()
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
        with atomic_file(cache / "config.json") as tmp:
            tmp.write_text(json.dumps(config.to_dict(), indent=1))
    jobs = [(d, op) for d in config.data_seeds for op in range(config.n_operators)]
    total = len(jobs) + 1
    results = Chuck2017Results(config=config.to_dict())
    done = 0

    cached: dict[tuple[int, int], dict[str, Any]] = {}
    pending: list[tuple[int, int]] = []
    for job in jobs:
        hit = _read_job(cache, job)
        if hit is None:
            pending.append(job)
        else:
            cached[job] = hit
    results.cached_jobs = len(cached)
    done += len(cached)
    if progress:
        progress(done, total, f"{len(cached)} jobs from cache")

    outputs: dict[tuple[int, int], dict[str, Any]] = dict(cached)
    # One data seed at a time: simulation and scoring run their own worker pools, so they must
    # not run inside the job pool's dispatch (a nested pool there deadlocks loky).
    for d in sorted({job[0] for job in pending}):
        seed_jobs = [job for job in pending if job[0] == d]
        job_args = list(_operator_datasets(config, seed_jobs, cache, progress, (done, total)))
        n_jobs = max(1, min(config.n_jobs, len(job_args)))
        stream = Parallel(n_jobs=n_jobs, return_as="generator_unordered")(
            delayed(_run_job)(config, *args) for args in job_args
        )
        for out in stream:
            key = (out["data_seed"], out["operator_index"])
            outputs[key] = out
            _write_job(cache, key, out)
            done += 1
            if progress:
                progress(done, total, f"data seed {key[0]}, operator {key[1]} done")
    for job in jobs:
        out = outputs[job]
        results.runs.extend(out["runs"])
        results.operators.append(out["operator"])
        for name, arr in out["curves"].items():
            results.curves[name] = np.asarray(arr, dtype=np.float32)
    results.expert = _expert_success(config)
    done += 1
    if progress:
        progress(done, total, "expert baseline")
    results.wall_seconds = time.perf_counter() - start
    return results


def _operator_datasets(config, pending, cache, progress, counts):
    """Yield each pending job's arguments, simulating and scoring each data seed once first.

    Low-confidence scores of all operators of a data seed are computed together (one fold set
    and K models per operator, trained concurrently) and thresholded **once over the pooled
    frames**, as the paper applied one threshold to all 29,610 frames: a careless operator gets
    more flagged frames than a careful one.
    """
    for d in sorted({job[0] for job in pending}):
        if progress:
            progress(counts[0], counts[1], f"simulating data seed {d}")
        demos = simulate_dataset(config, d, cache)
        report = None
        if set(config.all_treatments) & LCC_TREATMENTS:
            if progress:
                progress(counts[0], counts[1], f"low-confidence scoring, data seed {d}")
            report = score_dataset(config, demos, d, cache)
        groups = demos.group_indices("operator")
        names = list(groups)
        for seed, op in pending:
            if seed != d:
                continue
            episodes = groups[names[op]]
            op_report = None if report is None else slice_report(demos, report, episodes)
            yield d, op, names[op], demos.select(episodes), op_report


def slice_report(demos: Demonstrations, report: Any, episodes: np.ndarray) -> Any:
    """The frame-level report's rows for some episodes (in that order)."""
    from demosift.clean.base import IssueReport

    rows = np.concatenate(
        [np.arange(s.start, s.stop) for s in (demos.episode_slices()[i] for i in episodes)]
    )
    n = len(report.scores)
    return IssueReport(
        method=report.method,
        level=report.level,
        scores=report.scores[rows],
        is_issue=report.is_issue[rows],
        info=dict(report.info),
        arrays={k: np.asarray(v)[rows] for k, v in report.arrays.items() if len(v) == n},
        summary={},
    )


def _lcc(config: Chuck2017Config, data_seed: int, expert: Any, **changes: Any) -> Any:
    """The low-confidence correction every job uses (the expert treatment by default)."""
    from demosift.clean.confidence import LowConfidenceCorrection

    train_kwargs = {
        k: v
        for k, v in dict(
            iterations=config.scoring_iterations or config.iterations,
            batch_size=config.batch_size,
            lr=config.lr,
        ).items()
        if v is not None
    }
    params: dict[str, Any] = dict(
        n_folds=config.n_folds,
        threshold=config.threshold,
        treatment="expert",
        expert=expert,
        reviewer=_simulated_reviewer(expert, config.reviewer_tolerance),
        group_by="operator",
        make_policy=config.policy,
        train_kwargs=train_kwargs,
        seed=data_seed,
    )
    params.update(changes)
    return LowConfidenceCorrection(**params)


def score_dataset(
    config: Chuck2017Config, demos: Demonstrations, data_seed: int, cache: Path | None = None
) -> Any:
    """Low-confidence scores of every operator of one data seed (cached as a scores file)."""
    from demosift.clean.base import IssueReport
    from demosift.sim.experts import PartExtractionExpert

    path = None if cache is None else cache / f"scores_d{data_seed}.h5"
    if path is not None and path.exists():
        try:
            return IssueReport.load(path)
        except Exception:  # noqa: BLE001 - a damaged cache file is recomputed
            path.unlink(missing_ok=True)
    report = _lcc(config, data_seed, PartExtractionExpert(), n_jobs=config.n_jobs).score(demos)
    if path is not None:
        report.save(path)
    return report


def _job_path(cache: Path | None, job: tuple[int, int]) -> Path | None:
    return None if cache is None else cache / f"job_d{job[0]}_op{job[1]}.json"


def _read_job(cache: Path | None, job: tuple[int, int]) -> dict[str, Any] | None:
    path = _job_path(cache, job)
    if path is None or not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError:  # a damaged cache entry is recomputed, never trusted
        return None


def _write_job(cache: Path | None, job: tuple[int, int], out: dict[str, Any]) -> None:
    path = _job_path(cache, job)
    if path is None:
        return
    with atomic_file(path) as tmp:
        tmp.write_text(json.dumps(out, default=_json_default))


# ============================================================================ one job
def simulate_dataset(config: Chuck2017Config, data_seed: int, cache: Path | None = None):
    """The simulated demonstrations of one data seed (cached as HDF5 when ``cache`` is set)."""
    from demosift.data.io import load
    from demosift.sim.operators import simulate_demonstrations

    path = None if cache is None else cache / f"demos_d{data_seed}.h5"
    if path is not None and path.exists():
        try:
            return load(path, lazy=False)
        except Exception:  # noqa: BLE001 - a damaged cache file is regenerated
            path.unlink(missing_ok=True)
    demos = simulate_demonstrations(
        n_operators=config.n_operators,
        n_episodes=config.n_episodes,
        image_size=config.image_size,
        seed=data_seed,
        obs_mode="both",
        n_jobs=config.n_jobs,
    )
    if path is not None:
        demos.save(path)
    return demos


def _run_job(
    config: Chuck2017Config,
    data_seed: int,
    operator: int,
    op_name: str,
    op: Demonstrations,
    report: Any,
) -> dict[str, Any]:
    """Treat, train and evaluate one operator of one data seed (in a worker process)."""
    import torch

    torch.set_num_threads(1)
    op = op.with_annotations(source_row=np.arange(op.n_frames, dtype=np.int64))
    treated, info, curves = build_treatments(config, op, data_seed, report)
    runs = train_and_evaluate(config, op, treated, data_seed)
    for r in runs:
        r["operator"] = op_name
        r["operator_index"] = operator
    info.update(operator=op_name, operator_index=operator, data_seed=data_seed)
    prefix = f"d{data_seed}_{op_name}"
    return {
        "data_seed": data_seed,
        "operator_index": operator,
        "runs": runs,
        "operator": info,
        "curves": {f"{prefix}_{k}": v.tolist() for k, v in curves.items()},
    }


def _simulated_reviewer(expert: Any, tolerance: float) -> Callable[[Demonstrations, Any], Any]:
    """R-S's reviewer: looks at each flagged frame and removes it when the demonstrated control
    is clearly not what an expert would do there (squared distance > ``tolerance``).
    """

    def review(demos: Demonstrations, rows: Any) -> np.ndarray:
        rows = np.asarray(rows, dtype=np.int64)
        expert_actions = expert.correct(demos, rows)
        demonstrated = np.asarray(demos.actions[rows])
        return ((demonstrated - expert_actions) ** 2).sum(axis=1) > tolerance

    return review


def build_treatments(
    config: Chuck2017Config, op: Demonstrations, data_seed: int, report: Any = None
):
    """Every treated version of one operator's data, plus detection info and curves.

    ``report`` is the operator's slice of the data seed's low-confidence scores, flagged with
    the threshold computed over all operators (see :func:`_operator_datasets`).
    """
    from demosift.clean.coherence import CoherenceFilter
    from demosift.clean.jitter import JitterCorrection
    from demosift.sim.experts import PartExtractionExpert
    from demosift.stats.thresholds import AbsoluteThreshold

    expert = PartExtractionExpert()
    lcc = None
    if report is not None:  # flag exactly what the pooled threshold flagged
        lcc = _lcc(
            config, data_seed, expert, threshold=AbsoluteThreshold(float(report.info["threshold"]))
        )
    wanted = set(config.all_treatments)
    treated: dict[str, Demonstrations] = {"baseline": op}
    info: dict[str, Any] = _demo_quality(op)
    curves: dict[str, np.ndarray] = {}

    jc = JitterCorrection(order=config.filter_order, cutoff_hz=config.cutoff_hz)
    jitter_result = jc.clean(op)
    change = np.asarray(jitter_result.report.scores)
    curves["jitter_change"] = np.sort(change)[::-1]
    mistake = np.asarray(op.annotations["mistake"])
    info["jitter_detection"] = {
        "auroc_vs_jitter": auroc(change, mistake == MISTAKE_JITTER),
        "mean_change": float(change.mean()),
    }
    if "jitter" in wanted:
        treated["jitter"] = jitter_result.demos
    for name in wanted:
        if name.startswith("jitter@"):
            cutoff = float(name.split("@", 1)[1])
            treated[name] = (
                JitterCorrection(order=config.filter_order, cutoff_hz=cutoff).clean(op).demos
            )

    if "jitter_targeted" in wanted:
        treated["jitter_targeted"], info["jitter_targeted"] = _targeted_jitter(op, data_seed)

    if wanted & LCC_TREATMENTS:
        if report is None or lcc is None:
            raise ValueError("LCC treatments need the data seed's low-confidence report")
        scores = np.asarray(report.scores)
        scored = np.isfinite(scores)
        curves["cv_error"] = np.sort(scores[scored])[::-1]
        obstructive = mistake == MISTAKE_OBSTRUCTIVE
        info["lcc_detection"] = {
            **precision_recall(report.is_issue[scored], obstructive[scored]),
            "auroc": auroc(scores, obstructive),
            "threshold": report.info.get("threshold"),
            "scored_frames": int(scored.sum()),
            "flagged_share": float(report.is_issue[scored].mean()) if scored.any() else 0.0,
            "share_above_0.65": float((scores[scored] > 0.65).mean()) if scored.any() else 0.0,
        }
        info["experience"] = _experience(op, scores, change)
        curves.update(_example_paths(op, scores, change))
        for name, treatment in (
            ("lcc", "expert"),
            ("lcc_remove", "remove"),
            ("lcc_select", "select"),
            ("lcc_robot", "robot"),
        ):
            if name in wanted or (name == "lcc" and "combined" in wanted):
                method = dataclasses_replace(lcc, treatment=treatment)
                treated[name] = method.treat(op, report).demos
        if "combined" in wanted:
            treated["combined"] = jc.clean(treated["lcc"]).demos
        if "lcc" not in wanted:
            treated.pop("lcc", None)
    if "cbf" in wanted:
        result = CoherenceFilter(seed=data_seed, n_jobs=1).clean(op)
        treated["cbf"] = result.demos
        dropped = np.asarray(result.report.is_issue, dtype=bool)
        per_episode_obstructive = np.array(
            [(m == MISTAKE_OBSTRUCTIVE).mean() for m in op.split_by_episode(mistake)]
        )
        info["cbf"] = {
            "kept_episodes": int((~dropped).sum()),
            "episodes": int(op.n_episodes),
            "summary": result.report.summary,
            "obstructive_share_kept": float(per_episode_obstructive[~dropped].mean()),
            "obstructive_share_dropped": (
                float(per_episode_obstructive[dropped].mean()) if dropped.any() else None
            ),
            "auroc_vs_obstructive_share": auroc(
                np.asarray(result.report.scores),
                per_episode_obstructive > np.median(per_episode_obstructive),
            ),
        }
    if "oracle" in wanted:
        rows = np.arange(op.n_frames)
        treated["oracle"] = op.with_actions(
            expert.correct(op, rows), step={"step": "oracle_relabel", "expert": "scripted"}
        )
    return treated, info, curves


def _targeted_jitter(op: Demonstrations, data_seed: int) -> tuple[Demonstrations, dict]:
    """Targeted jitter repair of one operator, with its detection quality against the labels."""
    from demosift.clean.jitter_targeted import TargetedJitterCorrection

    result = TargetedJitterCorrection(seed=data_seed).clean(op)
    report = result.report
    mistake = np.asarray(op.annotations["mistake"])
    jitter = mistake == MISTAKE_JITTER
    clean = mistake != MISTAKE_OBSTRUCTIVE
    scores = np.asarray(report.scores)
    check = report.info["check"]
    return result.demos, {
        **precision_recall(report.is_issue, jitter),
        "auroc_vs_jitter": auroc(scores, jitter),
        "auroc_vs_jitter_without_obstructive": auroc(scores[clean], jitter[clean]),
        "precision_vs_any_mistake": (
            float((mistake[report.is_issue] != 0).mean()) if report.is_issue.any() else None
        ),
        "task_band_hz": report.info["task_band_hz"],
        "segments": int(report.summary["segments"]),
        "frames_in_segments": int(report.summary["frames_in_segments"]),
        "refused": bool(check.get("refused", False)),
        "check_difference": check.get("mean_episode_difference"),
        "frames_changed": int(report.summary.get("frames_changed", 0)),
    }


def dataclasses_replace(method: Any, **changes: Any) -> Any:
    """A copy of a cleaning method with some constructor arguments changed."""
    params = method.get_params()
    params.update(changes)
    return type(method)(**params)


def _demo_quality(op: Demonstrations) -> dict[str, Any]:
    """How the operator demonstrated: success, lengths, share of frames per mistake label."""
    mistake = np.asarray(op.annotations["mistake"])
    success = op.meta_column("success").astype(bool)
    return {
        "demo_success": float(success.mean()),
        "frames": int(op.n_frames),
        "mean_length": float(op.episode_lengths.mean()),
        "share_jitter": float((mistake == MISTAKE_JITTER).mean()),
        "share_obstructive": float((mistake == MISTAKE_OBSTRUCTIVE).mean()),
    }


def _experience(op: Demonstrations, cv: np.ndarray, change: np.ndarray) -> dict[str, Any]:
    """Figure 7: per-demonstration mean CV error and jitter change against the demo's index."""
    index = op.meta_column("index").astype(float)
    ep = op.episode_index
    cv_mean = np.full(op.n_episodes, np.nan)
    ch_mean = np.zeros(op.n_episodes)
    for i in range(op.n_episodes):
        rows = ep == i
        vals = cv[rows][np.isfinite(cv[rows])]
        cv_mean[i] = vals.mean() if vals.size else np.nan
        ch_mean[i] = change[rows].mean()
    ok = np.isfinite(cv_mean)
    return {
        "index": index.tolist(),
        "cv_error": cv_mean.tolist(),
        "jitter_change": ch_mean.tolist(),
        "corr_cv": _corr(index[ok], cv_mean[ok]),
        "corr_jitter": _corr(index, ch_mean),
    }


def _example_paths(op: Demonstrations, cv: np.ndarray, change: np.ndarray) -> dict:
    """Figure 3's examples: the episode with the most frames above the LCC threshold's share
    of high error, and the one with the largest mean jitter change, with per-frame scores.
    """
    out: dict[str, np.ndarray] = {}
    if "gripper_xy" not in op.annotations:
        return out
    xy = np.asarray(op.annotations["gripper_xy"], dtype=np.float32)
    cv_filled = np.where(np.isfinite(cv), cv, -np.inf)
    per_ep_cv = np.array([seg.max() for seg in op.split_by_episode(cv_filled)])
    per_ep_change = np.array([seg.mean() for seg in op.split_by_episode(change)])
    for tag, ep, values in (
        ("lcc", int(np.argmax(per_ep_cv)), cv),
        ("jc", int(np.argmax(per_ep_change)), change),
    ):
        rows = op.episode_slices()[ep]
        out[f"fig3_{tag}_xy"] = xy[rows]
        out[f"fig3_{tag}_score"] = np.nan_to_num(values[rows], nan=0.0).astype(np.float32)
        out[f"fig3_{tag}_mistake"] = np.asarray(op.annotations["mistake"][rows], np.float32)
    return out


def _corr(x: np.ndarray, y: np.ndarray) -> float:
    if len(x) < 3 or np.std(x) == 0 or np.std(y) == 0:
        return float("nan")
    return float(np.corrcoef(x, y)[0, 1])


def train_and_evaluate(
    config: Chuck2017Config,
    op: Demonstrations,
    treated: dict[str, Demonstrations],
    data_seed: int,
) -> list[dict[str, Any]]:
    """Train one policy per (treatment, training seed) and roll each out on the test states.

    All the operator's models train together through
    :func:`demosift.policies.training.fit_policies` (one batched ensemble when the policy class
    is faster that way): every treated dataset is a subset of the operator's frames with its
    own controls, so the models share one observation tensor.
    """
    import torch

    from demosift.policies.config import TrainConfig
    from demosift.policies.factory import build_policy
    from demosift.policies.runtime import derive_seeds
    from demosift.policies.training import fit_policies, predict_rows, squared_error

    cfg = TrainConfig().replace(
        iterations=config.iterations, batch_size=config.batch_size, lr=config.lr
    )
    names = [n for n in config.all_treatments if n in treated]
    obs_key = "image" if config.policy == "conv" else "state"
    x_op = torch.from_numpy(np.array(op.frames(obs_key)))  # a writable copy
    source_rows, targets, offsets = [], [], [0]
    for name in names:
        t = treated[name]
        source_rows.append(np.asarray(t.annotations["source_row"], dtype=np.int64))
        targets.append(np.asarray(t.actions, dtype=np.float32))
        offsets.append(offsets[-1] + t.n_frames)
    x = x_op[torch.from_numpy(np.concatenate(source_rows))]
    y = torch.from_numpy(np.concatenate(targets))
    policies, row_sets, batch_seeds, keys = [], [], [], []
    for ti, name in enumerate(names):
        rows = np.arange(offsets[ti], offsets[ti + 1])
        for s in config.train_seeds:
            init_seed, batch_seed = derive_seeds(s, data_seed)
            policies.append(build_policy(config.policy, op, seed=init_seed))
            row_sets.append(rows)
            batch_seeds.append(batch_seed)
            keys.append((name, s))
    backend = policies[0].preferred_backend
    t0 = time.perf_counter()
    fit_policies(policies, x, y, row_sets, batch_seeds, cfg, backend=backend)
    train_seconds = (time.perf_counter() - t0) / len(policies)
    runs = []
    for policy, rows, (name, s) in zip(policies, row_sets, keys):
        pred = predict_rows(policy, x, rows, cfg.eval_batch_size)
        err = float(squared_error(pred, y[torch.from_numpy(rows)]).mean())
        evaluation = evaluate_policy(config, policy)
        t = treated[name]
        original = t.annotations.get("original_actions")
        changed = 0 if original is None else int(np.any(original != t.actions, axis=1).sum())
        runs.append(
            {
                "data_seed": data_seed,
                "treatment": name,
                "train_seed": s,
                "success_rate": float(np.mean(evaluation.successes)),
                "successes": np.asarray(evaluation.successes, dtype=bool).tolist(),
                "lengths": np.asarray(evaluation.lengths).tolist(),
                "training_error": err,
                "n_frames": int(t.n_frames),
                "frames_removed": int(op.n_frames - t.n_frames),
                "frames_changed": changed,
                "train_seconds": train_seconds,
                "eval_seconds": float(evaluation.seconds),
            }
        )
    return runs


def evaluate_policy(config: Chuck2017Config, policy: Any):
    """Roll a policy out on the fixed test initial states."""
    from demosift.policies.evaluation import evaluate
    from demosift.sim.part_extraction import PartExtractionEnv, initial_states

    obs_mode = "image" if config.policy == "conv" else "state"
    env = PartExtractionEnv(
        image_size=config.image_size,
        obs_mode=obs_mode,
        render_mode=None,
        max_steps=config.max_steps,
    )
    try:
        states = initial_states("test")[: config.n_test_states]
        return evaluate(policy, env, states, seed=0)
    finally:
        env.close()


def _expert_success(config: Chuck2017Config) -> dict[str, Any]:
    from demosift.sim.experts import PartExtractionExpert

    class _ExpertPolicy:
        def __init__(self) -> None:
            self.expert = PartExtractionExpert()

        def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
            return self.expert.act(observation["state"])

    from demosift.policies.evaluation import evaluate
    from demosift.sim.part_extraction import PartExtractionEnv, initial_states

    env = PartExtractionEnv(
        image_size=config.image_size,
        obs_mode="state",
        render_mode=None,
        max_steps=config.max_steps,
    )
    try:
        states = initial_states("test")[: config.n_test_states]
        result = evaluate(_ExpertPolicy(), env, states, seed=0)
    finally:
        env.close()
    return {
        "success_rate": float(np.mean(result.successes)),
        "successes": np.asarray(result.successes, dtype=bool).tolist(),
    }


def runs_table(results: Chuck2017Results, metric: str = "success_rate") -> dict[str, np.ndarray]:
    """One metric per (unit, treatment); units are (data seed, operator), seeds averaged.

    Returns a dict ``treatment -> (n_units,)`` array, units in a fixed order, so differences
    between treatments are paired by unit.
    """
    units = sorted({(r["data_seed"], r["operator"]) for r in results.runs})
    values: dict[tuple[str, tuple[int, str]], list[float]] = {}
    for r in results.runs:
        values.setdefault((r["treatment"], (r["data_seed"], r["operator"])), []).append(r[metric])
    treatments = list(dict.fromkeys(r["treatment"] for r in results.runs))
    return {t: np.array([np.mean(values.get((t, u), [np.nan])) for u in units]) for t in treatments}


def seeds_of(results: Chuck2017Results) -> Sequence[int]:
    return sorted({r["train_seed"] for r in results.runs})
