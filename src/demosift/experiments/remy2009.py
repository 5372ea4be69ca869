"""Remy, Park & Howard: coherence-based filtering before training the per-axis networks.

For every seed of data generation: the simulated expert gives 9 good and 3 bad demonstrations of
each behaviour (:mod:`demosift.sim.reach_grasp_operator`); coherence-based filtering runs on each
behaviour's 12 trajectories (as in the paper's figures 12 and 13); the paper's per-axis networks
(:mod:`demosift.experiments.remy2009_nets`) are trained on the expert's good set, on all
demonstrations and on the sets CBF keeps; each network is rolled out on the simulator from
random targets.

Sets (the paper's letters): behaviour 1: ``A`` = good (1-9), ``B`` = all (1-9, 19-21), ``CBF1`` =
kept by CBF (in the paper this was exactly A); behaviour 2: ``C`` = good (10-18), ``D`` = all
(10-18, 22-24), ``E`` = kept by CBF (the paper: 10-18 and 24). ``CBF1-M`` and ``E-M``: kept by
CBF with the majority rule (``set_rule="majority"``: every member coherent with half its set)
instead of the paper's union of sets, at the same median threshold. ``CBF1-P`` and ``E-P``:
kept by CBF with the phase distance (``statistic="phase"``: the demonstrations compared point by
point at a common phase, :mod:`demosift.stats.phase`) instead of the 2-D KS statistic, with the
majority rule (``Remy2009Config.phase_rule``, chosen on the pilot seeds 0-9).

Measured per seed: Table I (Type I = good demonstrations CBF excluded, of 9; Type II = bad ones it
kept, of 3), Table II (learn rate and MSE per axis and tolerance), Table III (grasp success from
random targets: the paper's 9 (behaviour 1) or 12 (behaviour 2) rollouts and 200 more for
statistical power; the same targets for every set of a behaviour, so differences are paired).
:func:`run_remy2009` returns a :class:`Remy2009Results`; :mod:`.remy2009_report` writes the report.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from demosift.errors import ConfigError, did_you_mean
from demosift.experiments.stats import proportion_ci as wilson_interval
from demosift.progress import Progress
from demosift.progress import report as report_progress

PAPER_TABLE1 = {1: {"type_i": (0, 9), "type_ii": (0, 3)}, 2: {"type_i": (0, 9), "type_ii": (1, 3)}}
"""Table I of the paper: (count, of) per behaviour."""

PAPER_TABLE2 = {
    # set: tolerance: (learn rate x, y, z in %, MSE x, y, z)
    "A": {
        0.01: (40.6, 83.2, 58.6, 0.153, 0.040, 0.111),
        0.02: (66.6, 97.0, 79.5, 0.154, 0.040, 0.113),
        0.05: (90.7, 100.0, 95.4, 0.155, 0.066, 0.115),
        0.1: (98.7, 100.0, 97.9, 0.149, 0.066, 0.112),
    },
    "B": {
        0.01: (28.3, 62.4, 35.3, 0.377, 0.129, 0.326),
        0.02: (41.0, 80.3, 57.2, 0.393, 0.132, 0.323),
        0.05: (70.2, 94.5, 84.1, 0.394, 0.131, 0.322),
        0.1: (88.1, 99.1, 92.7, 0.386, 0.129, 0.312),
    },
    "C": {
        0.01: (36.6, 66.9, 46.7, 0.259, 0.099, 0.221),
        0.02: (56.3, 83.4, 64.4, 0.258, 0.098, 0.215),
        0.05: (79.5, 97.4, 85.9, 0.255, 0.098, 0.217),
        0.1: (95.0, 99.8, 96.8, 0.257, 0.098, 0.221),
    },
    "D": {
        0.01: (19.3, 34.6, 28.9, 0.581, 0.485, 0.530),
        0.02: (32.7, 43.6, 43.5, 0.578, 0.510, 0.513),
        0.05: (57.4, 70.5, 71.0, 0.558, 0.517, 0.493),
        0.1: (76.9, 87.5, 85.5, 0.543, 0.482, 0.535),
    },
    "E": {
        0.01: (33.0, 60.0, 37.9, 0.304, 0.110, 0.255),
        0.02: (48.6, 80.7, 55.8, 0.308, 0.108, 0.254),
        0.05: (74.4, 96.0, 79.9, 0.310, 0.107, 0.260),
        0.1: (92.4, 99.7, 94.4, 0.313, 0.108, 0.255),
    },
}
"""Table II of the paper (the paper's CBF set for behaviour 1 was A itself)."""

PAPER_TABLE3 = {"A": (7, 9), "B": (4, 9), "C": (12, 12), "D": (7, 12), "E": (11, 12)}
"""Table III of the paper: successes of on-robot tests."""

SETS = {1: ("A", "B", "CBF1", "CBF1-M", "CBF1-P"), 2: ("C", "D", "E", "E-M", "E-P")}
"""Per behaviour: good, all, kept by the paper's CBF rule, kept by the majority rule, kept with
the phase distance."""
SET_ROLE = {
    "A": "good",
    "B": "all",
    "CBF1": "cbf",
    "CBF1-M": "cbf_majority",
    "C": "good",
    "D": "all",
    "E": "cbf",
    "E-M": "cbf_majority",
    "CBF1-P": "cbf_phase",
    "E-P": "cbf_phase",
}
PAPER_EQUIVALENT = {
    "A": "A",
    "B": "B",
    "CBF1": "A",
    "CBF1-M": "A",
    "C": "C",
    "D": "D",
    "E": "E",
    "E-M": "E",
    "CBF1-P": "A",
    "E-P": "E",
}
PHASE_RULES = ("components", "majority", "outlier", "gamma_null")
"""The set rules Table I reports for the phase distance (the paper's, the majority, the robust
outlier rule at k = 3, the Gamma null at family-wise 0.05). Results written before a rule was
added lack it; :meth:`Remy2009Results.table1` reports the rules every run has."""


def paper_cbf_filter_params() -> dict[str, Any]:
    """The paper's CBF setting as :class:`~demosift.clean.coherence.CoherenceFilter` arguments.

    Sensing = the camera's (X, Y, W) with the time step ("sensor values with temporal markers",
    four dimensions), action = (dx, dy, dz, grasp) (four dimensions); both reduced to one
    dimension by PCA and quantised to 100 and 25 values; threshold at the median D.
    """
    return {
        "sensing": "state",
        "sensing_columns": ["image_x", "image_y", "image_w"],
        "include_time": True,
        "levels": (100, 25),
        "threshold": "median",
    }


@dataclass
class Remy2009Config:
    """Everything the experiment depends on (saved beside the report as ``config.json``).

    Parameters
    ----------
    seeds
        Seeds of data generation; each gives a fresh set of 24 demonstrations. The default
        (10-14) is disjoint from seeds 0 and 1, on which the network size and epochs were
        piloted (10 hidden units / 100 epochs and 5 / 200 were tried; the paper gives neither).
    n_good, n_bad
        Demonstrations per behaviour (the paper: 9 good, 3 bad).
    cbf
        :class:`~demosift.clean.coherence.CoherenceFilter` arguments (default: the paper's).
    alpha_ablation
        Also run CBF with ``threshold="alpha"`` at this level for Table I (None: skip).
    majority_rule
        Also run CBF with the majority rule (Table I) and train on its kept set (``CBF1-M``,
        ``E-M``).
    phase_statistic, phase_rule
        Also run CBF with the phase distance (``statistic="phase"``) under each of
        :data:`PHASE_RULES` (Table I), and train on the kept set of ``phase_rule`` (``CBF1-P``,
        ``E-P``). Chosen on the pilot seeds 0-9 before the report seeds were run
        (``docs/results/remy2009/runs/pilot/statistics_pilot.txt``): with the majority rule it
        kept exactly the 9 good demonstrations in 10 of 10 seeds for both behaviours (exactly:
        the paper's rule on the phase distance 8 and 4 of 10, the outlier rule 9 and 6; Type I
        0 and Type II <= 1: 9 and 9, 10 and 10; the KS statistic with the majority rule: 6 and
        3).
    epochs, n_hidden, batch_size, learning_rate, tolerances, grasp_rule
        The per-axis networks and their grasp rule
        (:class:`~demosift.experiments.remy2009_nets.AxisNetsConfig`).
    n_restarts, select_by, n_folds
        Networks trained per axis and tolerance (each from its own seeded initial weights) and
        the error that picks the one the controller uses: ``"train"`` (training MSE, the
        paper's "best networks in terms of error") or ``"heldout"`` (MSE on demonstrations left
        out, ``n_folds`` folds of episodes) or ``"rollout"`` (closed-loop grasps from the
        training demonstrations' own situations; ours).
    combine
        ``"best"`` (one network per axis, the paper) or ``"mean"`` (the mean output of every
        restart's network for the axis; ours). The defaults (10 restarts, ``"mean"``) were
        chosen on the pilot seeds 0-5 (good sets, 40 targets each): against one network per
        axis and tolerance, behaviour 1 grasped 217 of 240 targets instead of 175, behaviour 2
        199 instead of 213; 10 restarts picked by training MSE (the paper's criterion) gave
        78 and 117 of 160 instead of 141 and 135, picked by held-out MSE or by closed-loop
        grasps from the training situations no better (``docs/results/remy2009``).
    rollouts_paper
        Rollouts per set as in the paper (behaviour 1: 9, behaviour 2: 12).
    rollouts
        Rollouts per set for statistical power (the first ``rollouts_paper`` are the paper-size
        test, so the two share targets).
    max_steps
        Rollout time limit (steps of 100 ms).
    n_jobs
        Threads for the pairwise tests.
    """

    seeds: tuple[int, ...] = (10, 11, 12, 13, 14)
    n_good: int = 9
    n_bad: int = 3
    cbf: dict[str, Any] = field(default_factory=paper_cbf_filter_params)
    alpha_ablation: float | None = 0.05
    majority_rule: bool = True
    phase_statistic: bool = True
    phase_rule: str = "majority"
    epochs: int = 200
    n_hidden: int = 5
    batch_size: int = 8
    learning_rate: float = 0.10
    tolerances: tuple[float, ...] = (0.01, 0.02, 0.05, 0.1)
    grasp_rule: str = "box"
    n_restarts: int = 10
    select_by: str = "train"
    n_folds: int = 3
    combine: str = "mean"
    rollouts_paper: dict[int, int] = field(default_factory=lambda: {1: 9, 2: 12})
    rollouts: int = 200
    max_steps: int = 300
    n_jobs: int | None = None

    def __post_init__(self) -> None:
        self.seeds = tuple(int(s) for s in self.seeds)
        self.tolerances = tuple(float(t) for t in self.tolerances)
        self.rollouts_paper = {int(k): int(v) for k, v in self.rollouts_paper.items()}
        if not self.seeds:
            raise ConfigError("seeds must name at least one seed")
        if self.cbf.get("statistic", "ks2d") != "ks2d":
            raise ConfigError(
                "cbf is the paper's filter (2-D KS statistic); the phase distance is the "
                "experiment's own arm: set phase_statistic=True instead"
            )
        if self.n_good < 2 or self.n_bad < 0:
            raise ConfigError("n_good must be >= 2 and n_bad >= 0")
        if self.rollouts < max(self.rollouts_paper.values()):
            raise ConfigError(
                f"rollouts ({self.rollouts}) must be at least the paper's "
                f"{max(self.rollouts_paper.values())} (they are its first ones)"
            )
        if self.epochs < 1:
            raise ConfigError("epochs must be >= 1")
        if self.phase_rule not in PHASE_RULES:
            raise ConfigError(
                f"phase_rule must be one of {PHASE_RULES}, got {self.phase_rule!r}"
                + did_you_mean(str(self.phase_rule), PHASE_RULES)
            )

    @classmethod
    def small(cls) -> Remy2009Config:
        """A configuration that runs in seconds (for tests; its numbers mean little)."""
        return cls(seeds=(0,), epochs=3, rollouts=12, max_steps=150, n_restarts=2)

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["cbf"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.cbf.items()}
        return out

    def nets_config(self, seed: int) -> Any:
        """The per-axis networks' :class:`~demosift.experiments.remy2009_nets.AxisNetsConfig`
        for data seed ``seed`` (every set of the run trains with it).
        """
        from demosift.experiments.remy2009_nets import AxisNetsConfig

        return AxisNetsConfig(
            n_hidden=self.n_hidden,
            learning_rate=self.learning_rate,
            tolerances=self.tolerances,
            epochs=self.epochs,
            batch_size=self.batch_size,
            seed=seed,
            grasp_rule=self.grasp_rule,
            n_restarts=self.n_restarts,
            select_by=self.select_by,
            n_folds=self.n_folds,
            combine=self.combine,
        )


@dataclass
class Remy2009Results:
    """What :func:`run_remy2009` measured.

    Attributes
    ----------
    config
        The :class:`Remy2009Config` used.
    runs
        One dict per seed: ``seed``, ``cbf`` (per behaviour: trajectories, labels, the D matrix,
        p-values, adjacency, candidate sets, kept trajectories, why, type I / II counts, and the
        alpha ablation), ``sets`` (per set: trajectories, ``fit`` = Table II figures, ``rollouts``
        = outcomes, successes in the paper-size and the large test), ``examples`` (trajectories
        for the figures).
    timings
        Seconds per stage, summed over seeds.
    """

    config: Remy2009Config
    runs: list[dict[str, Any]]
    timings: dict[str, float]

    # ------------------------------------------------------------------ tables
    def table1(self) -> dict[int, dict[str, Any]]:
        """Per behaviour: type I and type II counts per seed, their means and spreads."""
        out = {}
        for b in (1, 2):
            cbf = [r["cbf"][b] for r in self.runs]
            row = {
                **_error_counts([c["type_i"] for c in cbf], [c["type_ii"] for c in cbf]),
                "n_good": self.config.n_good,
                "n_bad": self.config.n_bad,
            }
            if self.config.alpha_ablation is not None:
                alpha = _error_counts(
                    [c["alpha"]["type_i"] for c in cbf], [c["alpha"]["type_ii"] for c in cbf]
                )
                keys = ("type_i_mean", "type_ii_mean", "type_i", "type_ii")
                row["alpha"] = {k: alpha[k] for k in keys}
            if self.config.majority_rule:
                row["majority"] = _error_counts(
                    [c["majority"]["type_i"] for c in cbf],
                    [c["majority"]["type_ii"] for c in cbf],
                )
            if all("phase" in c for c in cbf):
                row["phase"] = {
                    rule: _error_counts(
                        [c["phase"]["rules"][rule]["type_i"] for c in cbf],
                        [c["phase"]["rules"][rule]["type_ii"] for c in cbf],
                    )
                    for rule in PHASE_RULES
                    if all(rule in c["phase"]["rules"] for c in cbf)
                }
            out[b] = row
        return out

    def table2(self) -> dict[str, dict[float, dict[str, list[float]]]]:
        """Per set and tolerance: learn rate and MSE per axis, mean and std over seeds."""
        out: dict[str, dict[float, dict[str, list[float]]]] = {}
        for name in self.set_names():
            out[name] = {}
            for k, tol in enumerate(self.config.tolerances):
                lr = np.array([r["sets"][name]["fit"]["learn_rate"][k] for r in self.runs])
                mse = np.array([r["sets"][name]["fit"]["mse"][k] for r in self.runs])
                sd = (lambda a: a.std(axis=0, ddof=1)) if len(self.runs) > 1 else np.zeros_like
                out[name][tol] = {
                    "learn_rate_mean": lr.mean(axis=0).tolist(),
                    "learn_rate_std": np.asarray(sd(lr)).reshape(-1).tolist(),
                    "mse_mean": mse.mean(axis=0).tolist(),
                    "mse_std": np.asarray(sd(mse)).reshape(-1).tolist(),
                }
        return out

    def table3(self) -> dict[str, dict[str, Any]]:
        """Per set: successes in the paper-size test and in the large test, pooled and per seed."""
        out = {}
        for name in self.set_names():
            small = np.array([r["sets"][name]["success_paper"] for r in self.runs])
            large = np.array([r["sets"][name]["success_large"] for r in self.runs])
            n_small = self.runs[0]["sets"][name]["n_paper"]
            n_large = self.config.rollouts
            pooled = int(large.sum())
            total = n_large * len(self.runs)
            low, high = wilson_interval(pooled, total)
            out[name] = {
                "paper_size": {
                    "successes": small.tolist(),
                    "n": n_small,
                    "rate_mean": float(small.mean() / n_small),
                    "rate_std": float((small / n_small).std(ddof=1)) if len(small) > 1 else 0.0,
                },
                "large": {
                    "successes": large.tolist(),
                    "n": n_large,
                    "rate_pooled": pooled / total,
                    "ci95": [low, high],
                    "rate_std": float((large / n_large).std(ddof=1)) if len(large) > 1 else 0.0,
                },
            }
        return out

    def paired_differences(self) -> dict[str, dict[str, float]]:
        """Large-test success differences on the same targets (good - all, cbf - all), pooled."""
        out = {}
        for good, every, *filtered in SETS.values():
            pairs = {f"{good}-{every}": (good, every)}
            for cbf in filtered:
                if cbf in self.runs[0]["sets"]:
                    pairs[f"{cbf}-{every}"] = (cbf, every)
                    pairs[f"{good}-{cbf}"] = (good, cbf)
            for label, (x, y) in pairs.items():
                diffs = np.concatenate(
                    [
                        np.asarray(r["sets"][x]["outcomes"], float)
                        - np.asarray(r["sets"][y]["outcomes"], float)
                        for r in self.runs
                    ]
                )
                se = float(diffs.std(ddof=1) / np.sqrt(len(diffs))) if len(diffs) > 1 else 0.0
                out[label] = {"mean": float(diffs.mean()), "se": se, "n": int(len(diffs))}
        return out

    def set_names(self) -> list[str]:
        """The sets this run trained, in :data:`SETS` order (older runs lack the majority's)."""
        return [n for names in SETS.values() for n in names if n in self.runs[0]["sets"]]

    def score_ranking(self) -> dict[int, dict[str, Any]]:
        """How well CBF's episode score (mean D to the others) ranks bad above good.

        Per behaviour and seed: the AUROC (probability a bad demonstration scores above a good
        one; 0.5 = no signal), whether the 3 top-scored are the bad ones, and the median D of
        good-good and good-bad pairs beside the median threshold. Separates "the statistic
        sees the difference" from "the graph rule turns it into the right sets".
        """
        out = {}
        for b in (1, 2):
            rows = []
            for r in self.runs:
                c = r["cbf"][b]
                d = np.asarray(c["ks_statistic"], dtype=float)
                lab = np.asarray(c["labels"])
                score = d.sum(axis=1) / max(len(d) - 1, 1)
                good, bad = score[lab == "good"], score[lab == "bad"]
                if len(bad) == 0 or len(good) == 0:
                    continue
                auc = _auroc(bad, good)
                g = lab == "good"
                phase: dict[str, Any] = {}
                if "phase" in c:
                    pd = np.asarray(c["phase"]["distance"], dtype=float)
                    ps = pd.sum(axis=1) / max(len(pd) - 1, 1)
                    phase = {
                        "phase_auroc": _auroc(ps[~g], ps[g]),
                        "phase_bad_are_top": bool(ps[~g].min() > ps[g].max()),
                    }
                gg = d[np.ix_(g, g)][np.triu_indices(int(g.sum()), 1)]
                gb = d[np.ix_(g, ~g)].ravel()
                top = set(np.argsort(-score, kind="stable")[: len(bad)].tolist())
                rows.append(
                    {
                        "seed": r["seed"],
                        "auroc": auc,
                        "bad_are_top": top == set(np.flatnonzero(~g).tolist()),
                        "median_d_good_good": float(np.median(gg)),
                        "median_d_good_bad": float(np.median(gb)),
                        "threshold": c["threshold_value"],
                        "closest_good_d_per_bad": d[np.ix_(~g, g)].min(axis=1).tolist(),
                        **phase,
                    }
                )
            aucs = np.array([row["auroc"] for row in rows])
            out[b] = {
                "per_seed": rows,
                "auroc_mean": float(aucs.mean()) if len(aucs) else float("nan"),
                "auroc_std": float(aucs.std(ddof=1)) if len(aucs) > 1 else 0.0,
            }
            if rows and all("phase_auroc" in row for row in rows):
                pa = np.array([row["phase_auroc"] for row in rows])
                out[b]["phase_auroc_mean"] = float(pa.mean())
                out[b]["phase_auroc_std"] = float(pa.std(ddof=1)) if len(pa) > 1 else 0.0
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Remy2009Results:
        """Rebuild from :meth:`to_dict` output (``results.json``), e.g. to re-render a report."""
        cfg_data = dict(data["config"])
        cfg_data["cbf"] = {
            k: tuple(v) if k == "levels" and v is not None else v
            for k, v in cfg_data["cbf"].items()
        }
        config = Remy2009Config(**cfg_data)
        runs = []
        for r in data["runs"]:
            r = dict(r)
            r["cbf"] = {int(k): v for k, v in r["cbf"].items()}
            ex = dict(r.get("examples", {}))
            if "targets" in ex:
                ex["targets"] = {int(k): v for k, v in ex["targets"].items()}
            if "demos" in ex:
                ex["demos"] = {int(k): v for k, v in ex["demos"].items()}
            r["examples"] = ex
            runs.append(r)
        return cls(config, runs, dict(data.get("timings", {})))

    def to_dict(self) -> dict[str, Any]:
        from demosift.data.metadata import to_jsonable

        return to_jsonable(
            {
                "config": self.config.to_dict(),
                "timings": self.timings,
                "table1": self.table1(),
                "table2": {k: {str(t): v for t, v in d.items()} for k, d in self.table2().items()},
                "table3": self.table3(),
                "paired_differences": self.paired_differences(),
                "score_ranking": self.score_ranking(),
                "runs": self.runs,
            }
        )


def _auroc(bad: np.ndarray, good: np.ndarray) -> float:
    """The probability that a bad demonstration scores above a good one (ties count half)."""
    return float(((bad[:, None] > good[None, :]) + 0.5 * (bad[:, None] == good[None, :])).mean())


def merge_results(parts: list[Remy2009Results]) -> Remy2009Results:
    """One result from runs of the same configuration on different seeds (in the given order).

    Lets a long run be made seed by seed (each part a separate process) and reported as one.
    """
    if not parts:
        raise ConfigError("merge_results needs at least one result")
    first = parts[0].config.to_dict()
    seeds: list[int] = []
    for part in parts:
        other = part.config.to_dict()
        diff = sorted(k for k in first if k != "seeds" and other.get(k) != first[k])
        if diff:
            raise ConfigError(f"cannot merge runs whose configurations differ in {diff}")
        seeds += list(part.config.seeds)
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"a seed appears in more than one part: {seeds}")
    config = Remy2009Config(**{**asdict(parts[0].config), "seeds": tuple(seeds)})
    timings: dict[str, float] = {}
    for part in parts:
        for k, v in part.timings.items():
            timings[k] = timings.get(k, 0.0) + v
    return Remy2009Results(config, [r for part in parts for r in part.runs], timings)


def run_remy2009(
    config: Remy2009Config | None = None, *, progress: Progress | None = None
) -> Remy2009Results:
    """Run the whole experiment (see the module docstring).

    Parameters
    ----------
    config
        :class:`Remy2009Config`; default: the full run (5 seeds, 200 rollouts per set).
    progress
        Called as ``progress(done, total, stage)`` (:mod:`demosift.progress`; stages:
        ``"seeds"``, ``"training"``, ``"rollouts"``).
    """
    from demosift.clean.coherence import CoherenceFilter
    from demosift.experiments.remy2009_nets import AxisNets, rollout
    from demosift.policies.runtime import torch_threads
    from demosift.sim.reach_grasp import sample_start, sample_target
    from demosift.sim.reach_grasp_operator import simulate_reach_grasp_demos

    cfg = config or Remy2009Config()
    timings = {"simulate": 0.0, "cbf": 0.0, "training": 0.0, "rollouts": 0.0}
    runs = []
    roles = {"good", "all", "cbf"}
    roles |= {"cbf_majority"} if cfg.majority_rule else set()
    roles |= {"cbf_phase"} if cfg.phase_statistic else set()
    n_sets = sum(SET_ROLE[name] in roles for names in SETS.values() for name in names)
    total_train = len(cfg.seeds) * n_sets
    total_roll = total_train * cfg.rollouts
    done_train = done_roll = 0
    with torch_threads(1):
        for si, seed in enumerate(cfg.seeds):
            t0 = time.perf_counter()
            demos = simulate_reach_grasp_demos(cfg.n_good, cfg.n_bad, seed=seed)
            timings["simulate"] += time.perf_counter() - t0
            behaviour = demos.meta_column("behaviour")
            labels = demos.meta_column("label")
            trajectories = demos.meta_column("trajectory")
            run: dict[str, Any] = {"seed": seed, "cbf": {}, "sets": {}, "examples": {}}
            for b in (1, 2):
                members = np.flatnonzero(behaviour == b)
                sub = demos.select(members)
                t0 = time.perf_counter()
                report = CoherenceFilter(**cfg.cbf, n_jobs=cfg.n_jobs).score(sub)
                alpha_kept = None
                if cfg.alpha_ablation is not None:
                    params = {**cfg.cbf, "threshold": "alpha", "alpha": cfg.alpha_ablation}
                    alpha_report = CoherenceFilter(**params, n_jobs=cfg.n_jobs).score(sub)
                    alpha_kept = ~alpha_report.is_issue
                majority_report = None
                if cfg.majority_rule:
                    params = {**cfg.cbf, "set_rule": "majority"}
                    majority_report = CoherenceFilter(**params, n_jobs=cfg.n_jobs).score(sub)
                phase_reports = {}
                if cfg.phase_statistic:
                    for rule in PHASE_RULES:
                        params = {**cfg.cbf, "statistic": "phase", "set_rule": rule}
                        phase_reports[rule] = CoherenceFilter(**params).score(sub)
                timings["cbf"] += time.perf_counter() - t0
                kept = ~report.is_issue
                lab = labels[members]
                group = report.info["groups"][0]
                entry = {
                    "trajectories": trajectories[members].tolist(),
                    "labels": lab.tolist(),
                    "ks_statistic": report.arrays["ks_statistic"].tolist(),
                    "p_value": report.arrays["p_value"].tolist(),
                    "adjacency": report.arrays["adjacency"].tolist(),
                    "threshold_value": group["threshold_value"],
                    "candidate_sets": [
                        trajectories[members[s]].tolist() for s in report.info["candidate_sets"]
                    ],
                    "kept": trajectories[members[kept]].tolist(),
                    "why": group["why"],
                    "type_i": int((~kept & (lab == "good")).sum()),
                    "type_ii": int((kept & (lab == "bad")).sum()),
                    "sensing_reduction": group["sensing_reduction"],
                    "action_reduction": group["action_reduction"],
                }
                if alpha_kept is not None:
                    entry["alpha"] = {
                        "alpha": cfg.alpha_ablation,
                        "kept": trajectories[members[alpha_kept]].tolist(),
                        "candidate_sets": [
                            trajectories[members[s]].tolist()
                            for s in alpha_report.info["candidate_sets"]
                        ],
                        "type_i": int((~alpha_kept & (lab == "good")).sum()),
                        "type_ii": int((alpha_kept & (lab == "bad")).sum()),
                    }
                chosen = {
                    "good": members[lab == "good"],
                    "all": members,
                    "cbf": members[kept],
                }
                if majority_report is not None:
                    m_kept = ~majority_report.is_issue
                    entry["majority"] = {
                        "kept": trajectories[members[m_kept]].tolist(),
                        "candidate_sets": [
                            trajectories[members[s]].tolist()
                            for s in majority_report.info["candidate_sets"]
                        ],
                        "why": majority_report.info["groups"][0]["why"],
                        "type_i": int((~m_kept & (lab == "good")).sum()),
                        "type_ii": int((m_kept & (lab == "bad")).sum()),
                        "robust_z": majority_report.arrays["robust_z"].tolist(),
                        "coherent_share": majority_report.arrays["coherent_share"].tolist(),
                    }
                    chosen["cbf_majority"] = members[m_kept]
                if phase_reports:
                    first = phase_reports[PHASE_RULES[0]]
                    entry["phase"] = {
                        "distance": first.arrays["phase_distance"].tolist(),
                        "threshold_value": first.info["groups"][0]["threshold_value"],
                        "rule": cfg.phase_rule,
                        "rules": {},
                    }
                    for rule, phase_report in phase_reports.items():
                        p_kept = ~phase_report.is_issue
                        entry["phase"]["rules"][rule] = {
                            "kept": trajectories[members[p_kept]].tolist(),
                            "candidate_sets": [
                                trajectories[members[s]].tolist()
                                for s in phase_report.info["candidate_sets"]
                            ],
                            "why": phase_report.info["groups"][0]["why"],
                            "type_i": int((~p_kept & (lab == "good")).sum()),
                            "type_ii": int((p_kept & (lab == "bad")).sum()),
                        }
                    chosen["cbf_phase"] = members[~phase_reports[cfg.phase_rule].is_issue]
                run["cbf"][b] = entry
                # the same random targets (and starts) for every set of this behaviour
                rng = np.random.default_rng([seed, b, 2009])
                targets = [sample_target(rng) for _ in range(cfg.rollouts)]
                starts = [sample_start(b, t, rng) for t in targets]
                n_paper = cfg.rollouts_paper.get(b, cfg.rollouts)
                cache: dict[tuple[int, ...], dict[str, Any]] = {}
                for name in SETS[b]:
                    if SET_ROLE[name] not in chosen:
                        continue
                    episodes = chosen[SET_ROLE[name]]
                    key = tuple(int(i) for i in episodes)
                    if key not in cache:
                        t0 = time.perf_counter()
                        net = AxisNets(cfg.nets_config(seed))
                        fit = net.fit(demos.select(episodes))
                        timings["training"] += time.perf_counter() - t0
                        t0 = time.perf_counter()
                        outs = []
                        for k, (target, start) in enumerate(zip(targets, starts)):
                            outs.append(
                                rollout(
                                    net,
                                    b,
                                    target=target,
                                    start=start,
                                    seed=k,
                                    max_steps=cfg.max_steps,
                                )
                            )
                            done_roll += 1
                            if k % 10 == 9:
                                report_progress(progress, done_roll, total_roll, "rollouts")
                        timings["rollouts"] += time.perf_counter() - t0
                        fit_dict = fit.to_dict()
                        fit_dict.pop("loss_curve")
                        cache[key] = {
                            "fit": fit_dict,
                            "loss_curve_chosen": [
                                fit.loss_curve[cfg.tolerances.index(t)][a]
                                for a, t in enumerate(fit.chosen)
                            ],
                            "outcomes": [bool(o.success) for o in outs],
                            "outcome_kinds": [o.outcome for o in outs],
                            "steps": [int(o.steps) for o in outs],
                            "example_paths": [o.path.tolist() for o in outs[:3]],
                        }
                    else:
                        done_roll += cfg.rollouts
                    res = cache[key]
                    run["sets"][name] = {
                        "behaviour": b,
                        "role": SET_ROLE[name],
                        "trajectories": trajectories[episodes].tolist(),
                        "n_frames": int(demos.episode_lengths[episodes].sum()),
                        "n_paper": n_paper,
                        "success_paper": int(sum(res["outcomes"][:n_paper])),
                        "success_large": int(sum(res["outcomes"])),
                        **res,
                    }
                    done_train += 1
                    report_progress(progress, done_train, total_train, "training")
                    report_progress(progress, done_roll, total_roll, "rollouts")
                run["examples"]["targets"] = run["examples"].get("targets", {})
                run["examples"]["targets"][b] = [t.tolist() for t in targets[:3]]
            if si == 0:
                run["examples"]["demos"] = {
                    int(trajectories[i]): {
                        "label": str(labels[i]),
                        "behaviour": int(behaviour[i]),
                        "ee": demos.episode(int(i)).observations["state"][:, :3].tolist(),
                        "target": demos.episode_meta[int(i)]["target"],
                    }
                    for i in range(demos.n_episodes)
                }
            runs.append(run)
            report_progress(progress, si + 1, len(cfg.seeds), "seeds")
    return Remy2009Results(cfg, runs, timings)


def _error_counts(type_i: Sequence[float], type_ii: Sequence[float]) -> dict[str, Any]:
    """Table I's figures for one rule over the seeds: the counts, their means and spreads, the
    seeds split exactly (no error) and the seeds meeting the target (Type I 0, Type II <= 1).
    """
    t1, t2 = np.asarray(type_i, dtype=float), np.asarray(type_ii, dtype=float)
    return {
        "type_i": t1.tolist(),
        "type_ii": t2.tolist(),
        "type_i_mean": float(t1.mean()),
        "type_i_std": float(t1.std(ddof=1)) if len(t1) > 1 else 0.0,
        "type_ii_mean": float(t2.mean()),
        "type_ii_std": float(t2.std(ddof=1)) if len(t2) > 1 else 0.0,
        "exact": int(np.sum((t1 == 0) & (t2 == 0))),
        "target_met": int(np.sum((t1 == 0) & (t2 <= 1))),
    }
