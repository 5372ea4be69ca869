"""Jitter detection against the simulators' labels (issue 11): what the detectors find, and what
the labels allow.

For each data seed, every operator's demonstrations (one unit, as the Chuck experiment treats
them) are scored by

- ``targeted``: :class:`~demosift.clean.jitter_targeted.TargetedJitterCorrection`'s per-frame
  score (energy above the typical episode's band), with its flags (precision / recall);
- ``targeted lead``: the same method with ``detector="lead"`` (each frame's deviation from the
  control given 0.3 s later, :func:`~demosift.clean.jitter_targeted.lead_deviation`);
- ``targeted response``: ``detector="response"`` (the deviation from the control one response
  time later, the response time read from each unit's own controls,
  :func:`~demosift.clean.jitter_targeted.response_time`; reversals ranked down), with its
  mixture flags;
- ``paper JC change``: the paper's 0.2 Hz filter's per-frame control change;
- ``oracle deviation``: ``|u - u*|`` against the simulator's intended control ``u*`` (no
  detector can see ``u*``; it is the label's own variable);

and the AUROC against the ``jitter`` label is printed per unit (mean, min-max) and pooled, with
and without the obstructive frames among the negatives, and against the obstructive frames alone
(``vs obstr.``: how often a jitter frame outranks an obstructive one). The overall AUROC is the
two partial ones weighted by the negatives' counts, so the last two columns say which negatives
hold a detector back. Then the label's anatomy: the share of
jitter frames within two steps of an intended switch (``|u*_t - u*_(t-1)| > 0.5``), the share
whose deviation is within 0.1 of the label's 0.25 tolerance, and the mean deviation of jitter
and obstructive frames.

``--bound`` adds what the controls themselves say about the label: a gradient-boosted
classifier fitted to the *labels* of the dev seed (``--dev-seed``, default 100) on each frame's
controls at offsets -3..+3 (no state, no intent), scored per unit on the report seeds. It is
not a method (it learns this simulator's labels); it bounds what a rule reading only the
controls around a frame could reach.

``--flag-rules`` measures instead what the response detector's flag rules flag where there is
no jitter and where there is (issue 11): share flagged, precision, recall and AUROC of
``flag_rule="mixture"`` (the remnant test first) and ``"split"`` (the mixture alone) on the
task's operators, on its jitter-free operators (op0-op2's profiles with the steering made ideal:
no delay, lag, remnant or dead zone; op0's without error modes, op1's and op2's with theirs) and
on both after the paper's filter (0.2 Hz part extraction, 2 Hz FetchPush; their labels are not
recomputed, so only the share flagged is meaningful there). Use dev seeds:
``--flag-rules --seeds 100`` (part extraction), ``--task fetch --flag-rules --seeds 0
--episodes 10``.

``--combinations`` ranks the frames by a rank combination of the response score with another
score that sees no label (the lead and band scores, each frame's second difference
``|u(t+1) - 2 u(t) + u(t-1)|``): the mean of per-unit ranks, equal weights, and the rank-wise
maximum; AUROC per unit. Dev seeds only (``--combinations --seeds 100``; ``--task fetch
--combinations --seeds 0 --episodes 10``).

``--selftrain`` adds the self-trained detectors (issue 11, session 6; no label is used to fit
them, :func:`selftrain_scores`): on each unit the response score's mixture flags are the
pseudo-label "jitter", frames whose controls differ most from what the other episodes do in the
same state (:func:`neighbour_residual`, a cross-fitted k-nearest-neighbour regression of the
controls on the observations: no policy training) and are not flagged the pseudo-label "mistake
of intent", the rest "clean"; a gradient-boosted classifier on the bound's control windows,
cross-fitted by episode (5 folds: a frame is scored by a model not fitted on its own episode),
gives each frame P(jitter). Rows: that probability, its rank-sum with the response score, and
the response rank damped by the neighbour residual's rank (no classifier). Its flags are the
frames whose most probable class is jitter. ``--selftrain-variants`` prints the variants tried
on the dev seeds (pseudo-label shares, scores derived from the classifier).

Run: ``python benchmarks/bench_jitter_detection.py --seeds 0 1 2 --bound`` (part extraction,
8 operators x 60 episodes, state only; about a minute per seed on an idle core);
``--task fetch`` runs FetchPush's simulated operators instead.
``--cache DIR`` keeps each simulated data seed there (HDF5) and reads it back on the next run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from demosift.clean.jitter import JitterCorrection
from demosift.clean.jitter_targeted import DETECTORS as DETECTOR_NAMES
from demosift.clean.jitter_targeted import TargetedJitterCorrection
from demosift.data import Demonstrations
from demosift.data.labels import MISTAKE_JITTER, MISTAKE_OBSTRUCTIVE
from demosift.experiments.stats import auroc, precision_recall

CACHE: dict[str, str | None] = {"dir": None}
"""``--cache DIR``: where :func:`simulate` keeps the datasets it simulated (None: nowhere)."""


def simulate(task: str, seed: int, n_operators: int, n_episodes: int) -> Demonstrations:
    """One data seed of the task's simulated operators (state observations only), read from
    ``--cache DIR`` when it was simulated there before (the simulation is seeded)."""
    if CACHE["dir"] is None:
        return _simulate(task, seed, n_operators, n_episodes)
    from pathlib import Path

    from demosift.data import load
    from demosift.experiments.cache import config_fingerprint

    # the key hashes demosift's source too: a changed simulator never reads stale data
    key = config_fingerprint({"task": task, "seed": seed, "size": [n_operators, n_episodes]}, 1)
    path = Path(CACHE["dir"]) / f"{task}_seed{seed}_{n_operators}x{n_episodes}_{key}.h5"
    if path.exists():
        return load(path)
    demos = _simulate(task, seed, n_operators, n_episodes)
    path.parent.mkdir(parents=True, exist_ok=True)
    demos.save(path)
    return demos


def _simulate(task: str, seed: int, n_operators: int, n_episodes: int) -> Demonstrations:
    if task == "part":
        from demosift.sim.operators import simulate_demonstrations

        return simulate_demonstrations(n_operators, n_episodes, seed=seed, obs_mode="state")
    from demosift.sim.fetch_push_operators import simulate_push_demonstrations

    return simulate_push_demonstrations(n_operators, n_episodes, seed=seed)


def jitter_free_profiles(task: str) -> list:
    """op0-op2's profiles with ideal steering; op0's without error modes (nothing labelled)."""
    import dataclasses

    if task == "part":
        from demosift.sim.operators import ERROR_MODES, OPERATOR_PROFILES
    else:
        from demosift.sim.fetch_push_operators import ERROR_MODES
        from demosift.sim.fetch_push_operators import PUSH_OPERATOR_PROFILES as OPERATOR_PROFILES
    ideal = dict(
        gain=1.0, delay=0.0, neuromotor_lag=1e-4, observation_noise=0.0, motor_noise=0.0,
        dead_zone=0.0,
    )  # fmt: skip
    no_modes = {f"p_{m}": 0.0 for m in ERROR_MODES}
    return [
        dataclasses.replace(p, name=f"free{i}", **ideal, **(no_modes if i == 0 else {}))
        for i, p in enumerate(OPERATOR_PROFILES[:3])
    ]


def flag_rules(args: argparse.Namespace) -> None:
    """Share flagged / precision / recall / AUROC per flag rule, with and without jitter."""
    datasets = {}
    for seed in args.seeds:
        demos = simulate(args.task, seed, args.operators, args.episodes)
        if args.task == "part":
            from demosift.sim.operators import simulate_demonstrations

            free = simulate_demonstrations(
                3, args.episodes, seed=seed, obs_mode="state", profiles=jitter_free_profiles("part")
            )
        else:
            from demosift.sim.fetch_push_operators import simulate_push_demonstrations

            free = simulate_push_demonstrations(
                3, args.episodes, seed=seed, profiles=jitter_free_profiles("fetch")
            )
        for key, data in (("operators", demos), ("jitter-free operators", free)):
            datasets.setdefault(key, []).append(data)
    cutoff = 0.2 if args.task == "part" else 2.0
    print(f"{args.task}: seeds {args.seeds}, {args.episodes} episodes per operator")
    for key, parts in datasets.items():
        for filtered in (False, True):
            for rule in ("split", "mixture"):
                flags, labels, aurocs, rough = [], [], [], []
                for data in parts:
                    for _, op in units(data):
                        if filtered:
                            op = JitterCorrection(cutoff_hz=cutoff).clean(op).demos
                        jitter = np.asarray(op.annotations["mistake"]) == MISTAKE_JITTER
                        report = TargetedJitterCorrection(check=False, flag_rule=rule).score(op)
                        flags.append(np.asarray(report.arrays["above_threshold"], dtype=bool))
                        labels.append(jitter)
                        if 0 < jitter.sum() < len(jitter):
                            aurocs.append(auroc(report.scores, jitter))
                        if "remnant" in report.info["null"]:
                            rough.append(report.info["null"]["remnant"]["steady_roughness"])
                f, j = np.concatenate(flags), np.concatenate(labels)
                shares = [x.mean() for x in flags]
                name = key + (f" after the paper's {cutoff:g} Hz filter" if filtered else "")
                line = (
                    f"{name:54s} {rule:8s} {len(flags):2d} units {len(f):6,d} frames "
                    f"jitter {j.mean():5.1%}  flagged {f.mean():5.1%} "
                    f"({min(shares):.1%}-{max(shares):.1%})"
                )
                if j.any() and not filtered:
                    pr = precision_recall(f, j)
                    line += (
                        f"  P {pr['precision']:.3f} R {pr['recall']:.3f}"
                        f"  AUROC/unit {np.mean(aurocs):.3f}"
                    )
                if rough:
                    line += f"  steady roughness {min(rough):.2f}-{max(rough):.2f}"
                print(line)


def second_difference(op: Demonstrations) -> np.ndarray:
    """Each frame's ``|u(t+1) - 2 u(t) + u(t-1)|`` (travel units; 0 at an episode's ends)."""
    from demosift.clean.action_error import action_scale

    x = np.asarray(op.actions, dtype=np.float64)
    x = x / action_scale(x, method="box", low=op.action_low, high=op.action_high)
    ep = op.episode_index
    out = np.zeros(len(x))
    out[1:-1] = np.linalg.norm(x[2:] - 2 * x[1:-1] + x[:-2], axis=1)
    out[1:-1][(ep[2:] != ep[1:-1]) | (ep[:-2] != ep[1:-1])] = 0.0
    return out


def combinations(args: argparse.Namespace) -> None:
    """AUROC per unit of rank combinations of the response score with label-free scores."""
    from scipy.stats import rankdata

    per_unit: dict[str, list[float]] = {}
    for seed in args.seeds:
        for _, op in units(simulate(args.task, seed, args.operators, args.episodes)):
            jitter = np.asarray(op.annotations["mistake"]) == MISTAKE_JITTER
            scores = {
                name: TargetedJitterCorrection(check=False, detector=name).score(op).scores
                for name in DETECTOR_NAMES
            }
            scores["second difference"] = second_difference(op)
            rank = {k: rankdata(v) / len(v) for k, v in scores.items()}
            candidates = {k: rank[k] for k in rank}
            for other in ("lead", "band", "second difference"):
                candidates[f"response + {other}"] = rank["response"] + rank[other]
            candidates["response + lead + band"] = rank["response"] + rank["lead"] + rank["band"]
            candidates["max(response, lead)"] = np.maximum(rank["response"], rank["lead"])
            for name, value in candidates.items():
                per_unit.setdefault(name, []).append(auroc(value, jitter))
    print(f"{args.task}: seeds {args.seeds}, {len(per_unit['response'])} units")
    for name, values in per_unit.items():
        v = np.asarray(values)
        print(f"{name:28s} AUROC/unit {np.nanmean(v):.3f} ({np.nanmin(v):.2f}-{np.nanmax(v):.2f})")


def units(demos: Demonstrations):
    """``(operator, demonstrations)`` per operator, in order."""
    ops = demos.meta_column("operator")
    for name in dict.fromkeys(ops.tolist()):
        yield name, demos.select(np.flatnonzero(ops == name))


def shifted(values: np.ndarray, k: int, episode: np.ndarray) -> np.ndarray:
    """``values`` at row ``t + k`` of the same episode (the row's own value where that leaves)."""
    out = values.copy()
    n = len(values)
    src = np.arange(n) + k
    ok = (src >= 0) & (src < n)
    ok[ok] = episode[src[ok]] == episode[ok]
    out[ok] = values[src[ok]]
    return out


def window_features(op: Demonstrations, reach: int = 3) -> np.ndarray:
    """Each frame's controls at offsets ``-reach..reach`` (the information bound's input)."""
    u = np.asarray(op.actions, dtype=np.float64)
    ep = op.episode_index
    return np.hstack([shifted(u, k, ep) for k in range(-reach, reach + 1)])


def mode_of_frame(op: Demonstrations) -> np.ndarray:
    """Each frame's active error mode from the episodes' ``events`` ("" where none)."""
    mode = np.full(op.n_frames, "", dtype=object)
    starts = op.episode_ends - op.episode_lengths
    for e, meta in enumerate(op.episode_meta):
        for event in meta.get("events", []):
            if "mode" not in event or "start" not in event:
                continue
            stop = event.get("end", int(op.episode_lengths[e]) - 1)
            mode[starts[e] + event["start"] : starts[e] + stop + 1] = event["mode"]
    return mode


def score_unit(op: Demonstrations) -> dict[str, np.ndarray]:
    """The detectors' per-frame scores of one operator's data, and the label's variables."""
    u = np.asarray(op.actions, dtype=np.float64)
    report = TargetedJitterCorrection(check=False, detector="band").score(op)
    lead = TargetedJitterCorrection(check=False, detector="lead").score(op)
    response = TargetedJitterCorrection(check=False, detector="response").score(op)
    smooth = np.asarray(JitterCorrection(cutoff_hz=0.2).clean(op).demos.actions, np.float64)
    out = {
        "targeted": np.asarray(report.scores),
        "targeted_flag": np.asarray(report.is_issue, dtype=bool),
        "targeted lead": np.asarray(lead.scores),
        "lead_flag": np.asarray(lead.is_issue, dtype=bool),
        "targeted response": np.asarray(response.scores),
        "response_flag": np.asarray(response.is_issue, dtype=bool),
        "response_time_s": np.asarray(response.info["reaction_delay_s"]),
        "paper JC change": np.linalg.norm(u - smooth, axis=1),
    }
    if "intended_actions" in op.annotations:
        intended = np.asarray(op.annotations["intended_actions"], dtype=np.float64)
        out["oracle deviation"] = np.linalg.norm(u - intended, axis=1)
        step = np.linalg.norm(intended - shifted(intended, -1, op.episode_index), axis=1)
        switch = step > 0.5
        near = switch.copy()
        for k in (-2, -1, 1, 2):
            near |= shifted(switch, k, op.episode_index)
        out["near_switch"] = near
    return out


SELFTRAIN_FOLDS = 5
"""Episode folds of the self-trained classifier's cross-fitting."""
INTENT_SHARE = 0.2
"""Share of frames (the largest neighbour residuals, unflagged) pseudo-labelled "intent"."""


def neighbour_residual(op: Demonstrations, *, k: int = 10, n_folds: int = 5) -> np.ndarray:
    """Each frame's distance (travel units) from the controls that the other episodes give in the
    nearest states: a ``k``-nearest-neighbour regression of the controls on the standardised
    observations, fitted on the other episode folds (scikit-learn's ``KNeighborsRegressor``)."""
    from sklearn.neighbors import KNeighborsRegressor

    from demosift.clean.action_error import action_scale
    from demosift.clean.jitter_targeted import _check_features  # the held-out check's features
    from demosift.data.demonstrations import assign_folds

    x = np.asarray(op.actions, dtype=np.float64)
    x = x / action_scale(x, method="box", low=op.action_low, high=op.action_high)
    features = _check_features(op, None)
    folds = assign_folds(op.n_episodes, n_folds, np.random.default_rng(0))[op.episode_index]
    predicted = np.zeros_like(x)
    for f in range(n_folds):
        fit, held = folds != f, folds == f
        predicted[held] = KNeighborsRegressor(k).fit(features[fit], x[fit]).predict(features[held])
    return np.linalg.norm(x - predicted, axis=1)


def crossfit_proba(
    features: np.ndarray, labels: np.ndarray, episode: np.ndarray, *, n_folds: int, seed: int = 0
) -> np.ndarray:
    """Class probabilities (columns: the sorted labels >= 0) of a gradient-boosted classifier,
    each frame's from a model fitted on the other episode folds; labels < 0 are not fitted."""
    from sklearn.ensemble import HistGradientBoostingClassifier

    from demosift.data.demonstrations import assign_folds

    folds = assign_folds(int(episode.max()) + 1, n_folds, np.random.default_rng(seed))[episode]
    classes = np.unique(labels[labels >= 0])
    proba = np.zeros((len(labels), len(classes)))
    for f in range(n_folds):
        fit, held = (folds != f) & (labels >= 0), folds == f
        model = HistGradientBoostingClassifier(max_iter=100, random_state=seed)
        model.fit(features[fit], labels[fit])
        columns = np.searchsorted(classes, model.classes_)
        proba[np.ix_(held, columns)] = model.predict_proba(features[held])
    return proba


def selftrain_scores(
    op: Demonstrations,
    response: np.ndarray,
    flags: np.ndarray,
    *,
    intent_share: float = INTENT_SHARE,
    n_folds: int = SELFTRAIN_FOLDS,
) -> dict[str, np.ndarray]:
    """The self-trained detectors' scores of one unit (see the module); no label is read.

    Pseudo-labels: 1 "jitter" (``flags``, the response score's), 2 "intent" (the
    ``intent_share`` largest :func:`neighbour_residual` among the unflagged frames), 0 "clean";
    features: the controls at offsets -3..+3 in travel units (:func:`window_features`).
    """
    from scipy.stats import rankdata

    from demosift.clean.action_error import action_scale

    n = len(response)
    residual = neighbour_residual(op)
    residual_rank = rankdata(residual) / n
    response_rank = rankdata(response) / n
    labels = np.asarray(flags, dtype=np.int64).copy()
    labels[(residual_rank > 1 - intent_share) & ~flags] = 2
    u = np.asarray(op.actions, dtype=np.float64)
    travel = action_scale(u, method="box", low=op.action_low, high=op.action_high)
    features = window_features(op) / np.tile(travel, 7)
    out: dict[str, np.ndarray] = {"residual": residual, "labels": labels}
    if len(np.unique(labels)) < 3:  # nothing flagged (or everything): no classes to learn
        out["proba"] = np.full((n, 3), np.nan)
    else:
        out["proba"] = crossfit_proba(features, labels, op.episode_index, n_folds=n_folds)
    p_jitter = out["proba"][:, 1]
    out["selftrain"] = p_jitter
    out["selftrain + response"] = rankdata(p_jitter) / n + response_rank
    out["selftrain_flag"] = np.argmax(np.nan_to_num(out["proba"], nan=-1.0), axis=1) == 1
    out["response damped by residual"] = response_rank * (1.0 - 0.25 * residual_rank)
    return out


def selftrain_variants(args: argparse.Namespace) -> None:
    """AUROC per unit (overall, no obstr., vs obstr.) of the self-training variants (dev seeds)."""
    from scipy.stats import rankdata

    per_unit: dict[str, list[tuple[float, float, float]]] = {}
    for seed in args.seeds:
        for _, op in units(simulate(args.task, seed, args.operators, args.episodes)):
            mistake = np.asarray(op.annotations["mistake"])
            jitter, obstructive = mistake == MISTAKE_JITTER, mistake == MISTAKE_OBSTRUCTIVE
            report = TargetedJitterCorrection(check=False).score(op)
            response = np.asarray(report.scores)
            flags = np.asarray(report.arrays["above_threshold"], dtype=bool)
            n = len(response)
            candidates = {"response": response}
            for share in (0.2, 0.3):
                st = selftrain_scores(op, response, flags, intent_share=share)
                p = st["proba"]
                candidates[f"intent {share:.0%}: P(jitter)"] = p[:, 1]
                candidates[f"intent {share:.0%}: P(jitter | mistake)"] = p[:, 1] / (
                    p[:, 1] + p[:, 2] + 1e-12
                )
                candidates[f"intent {share:.0%}: P(jitter) + response"] = st["selftrain + response"]
                candidates[f"intent {share:.0%}: response x (1 - P(intent))"] = response * (
                    1 - p[:, 2]
                )
                candidates[f"intent {share:.0%}: response - P(intent), ranks"] = (
                    rankdata(response) - rankdata(p[:, 2])
                ) / n
            residual_rank = rankdata(st["residual"]) / n
            for w in (0.25, 0.5, 1.0):
                candidates[f"response rank x (1 - {w:g} residual rank)"] = (
                    rankdata(response) / n * (1 - w * residual_rank)
                )
            either = jitter | obstructive
            for name, value in candidates.items():
                per_unit.setdefault(name, []).append(
                    (
                        auroc(value, jitter),
                        auroc(value[~obstructive], jitter[~obstructive]),
                        auroc(value[either], jitter[either]),
                    )
                )
    print(f"{args.task}: seeds {args.seeds}, {len(per_unit['response'])} units")
    print(f"{'score':52s} {'AUROC/unit':>10s} {'min':>5s} {'no obstr.':>9s} {'vs obstr.':>9s}")
    for name, values in per_unit.items():
        v = np.asarray(values)
        print(
            f"{name:52s} {np.nanmean(v[:, 0]):10.3f} {np.nanmin(v[:, 0]):5.2f} "
            f"{np.nanmean(v[:, 1]):9.3f} {np.nanmean(v[:, 2]):9.3f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", choices=("part", "fetch"), default="part")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--dev-seed", type=int, default=100)
    parser.add_argument("--operators", type=int, default=8)
    parser.add_argument("--episodes", type=int, default=60)
    parser.add_argument("--bound", action="store_true", help="fit the label-trained bound")
    parser.add_argument(
        "--flag-rules", action="store_true", help="the flag rules with and without jitter"
    )
    parser.add_argument(
        "--combinations", action="store_true", help="rank combinations of the response score"
    )
    parser.add_argument(
        "--selftrain", action="store_true", help="add the self-trained detectors' rows"
    )
    parser.add_argument(
        "--selftrain-variants", action="store_true", help="the self-training variants (dev seeds)"
    )
    parser.add_argument(
        "--cache", default=None, help="keep the simulated datasets in this folder, reuse them"
    )
    args = parser.parse_args()
    CACHE["dir"] = args.cache
    started = time.perf_counter()
    if args.selftrain_variants:
        selftrain_variants(args)
        print(f"wall time {time.perf_counter() - started:.0f} s")
        return
    if args.combinations:
        combinations(args)
        print(f"wall time {time.perf_counter() - started:.0f} s")
        return
    if args.flag_rules:
        flag_rules(args)
        print(f"wall time {time.perf_counter() - started:.0f} s")
        return

    bound_model = None
    if args.bound:
        from sklearn.ensemble import HistGradientBoostingClassifier

        dev = simulate(args.task, args.dev_seed, args.operators, args.episodes)
        x = np.vstack([window_features(op) for _, op in units(dev)])
        y = np.concatenate(
            [np.asarray(op.annotations["mistake"]) == MISTAKE_JITTER for _, op in units(dev)]
        )
        bound_model = HistGradientBoostingClassifier(max_iter=300, random_state=0).fit(x, y)

    detectors = [
        "targeted",
        "targeted lead",
        "targeted response",
        "paper JC change",
        "oracle deviation",
    ]
    selftrain_rows = ("selftrain", "selftrain + response", "response damped by residual")
    if args.selftrain:
        detectors.extend(selftrain_rows)
    if bound_model is not None:
        detectors.append("bound: label-trained on controls -3..+3")
    ceiling = "ceiling: mistakes known, response order"
    detectors.append(ceiling)
    by_mode: dict[str, list[float]] = {}
    by_size: dict[str, list[float]] = {"<= 0.35": [], "> 0.35": []}
    mode_frames: dict[str, int] = {}
    per_unit: dict[str, list[float]] = {d: [] for d in detectors}
    per_unit_clean: dict[str, list[float]] = {d: [] for d in detectors}
    per_unit_obstructive: dict[str, list[float]] = {d: [] for d in detectors}
    pooled: dict[str, list[np.ndarray]] = {d: [] for d in detectors}
    labels, obstructive_all, near_all, deviation_all = [], [], [], []
    flag_sets: dict[str, list[np.ndarray]] = {
        "targeted": [],
        "targeted lead": [],
        "targeted response": [],
    }
    if args.selftrain:
        flag_sets["selftrain"] = []
    # per-unit scoring, side by side, in CPU seconds of this process (time.process_time: the
    # machine is shared, and wall time measures the other sessions as much as this one)
    seconds = {"response": 0.0, "selftrain": 0.0}
    response_times: list[float] = []
    timings: dict[str, float] = {}
    for seed in args.seeds:
        demos = simulate(args.task, seed, args.operators, args.episodes)
        if not timings:  # detection + repair of the whole first seed, side by side, best of 3
            for name in DETECTOR_NAMES:
                method = TargetedJitterCorrection(check=False, detector=name)
                runs = []
                for _ in range(3):
                    start = time.perf_counter()
                    method.clean(demos)
                    runs.append(time.perf_counter() - start)
                timings[name] = min(runs)
            n_timed = demos.n_frames
        for _, op in units(demos):
            mistake = np.asarray(op.annotations["mistake"])
            jitter = mistake == MISTAKE_JITTER
            obstructive = mistake == MISTAKE_OBSTRUCTIVE
            scores = score_unit(op)
            if bound_model is not None:
                scores[detectors[-2]] = bound_model.predict_proba(window_features(op))[:, 1]
            if args.selftrain:
                start = time.process_time()
                TargetedJitterCorrection(check=False).score(op)
                seconds["response"] += time.process_time() - start
                start = time.process_time()
                st = selftrain_scores(op, scores["targeted response"], scores["response_flag"])
                seconds["selftrain"] += time.process_time() - start
                scores.update({name: st[name] for name in selftrain_rows})
                flag_sets["selftrain"].append(st["selftrain_flag"])
            # every mistake frame (jitter or obstructive) known, ranked among themselves by the
            # response score: what is left is telling jitter from obstructive frames
            order = np.argsort(np.argsort(scores["targeted response"])) / max(len(jitter), 1)
            scores[ceiling] = (jitter | obstructive) + order
            if "oracle deviation" in scores:
                # jitter frames near the label's tolerance against the frames without a mistake
                none = ~jitter & ~obstructive
                small = scores["oracle deviation"] <= 0.35
                for key, part in (("<= 0.35", jitter & small), ("> 0.35", jitter & ~small)):
                    if part.any() and none.any():
                        mixed = part | none
                        by_size[key].append(auroc(scores["targeted response"][mixed], part[mixed]))
            mode = mode_of_frame(op)
            for name in sorted(set(mode[obstructive])):
                rows = obstructive & (mode == name)
                if rows.sum() < 5 or not jitter.any():
                    continue
                mixed = jitter | rows
                value = auroc(scores["targeted response"][mixed], jitter[mixed])
                by_mode.setdefault(name, []).append(value)
                mode_frames[name] = mode_frames.get(name, 0) + int(rows.sum())
            for d in detectors:
                if d not in scores:
                    continue
                per_unit[d].append(auroc(scores[d], jitter))
                per_unit_clean[d].append(auroc(scores[d][~obstructive], jitter[~obstructive]))
                either = jitter | obstructive
                per_unit_obstructive[d].append(auroc(scores[d][either], jitter[either]))
                # pooled: each unit's scores as ranks within the unit (units scale differently)
                ranks = np.argsort(np.argsort(scores[d])) / max(len(jitter) - 1, 1)
                pooled[d].append(ranks)
            labels.append(jitter)
            obstructive_all.append(obstructive)
            flag_sets["targeted"].append(scores["targeted_flag"])
            flag_sets["targeted lead"].append(scores["lead_flag"])
            flag_sets["targeted response"].append(scores["response_flag"])
            response_times.append(float(scores["response_time_s"]))
            if "near_switch" in scores:
                near_all.append(scores["near_switch"])
                deviation_all.append(scores["oracle deviation"])
    jitter = np.concatenate(labels)
    obstructive = np.concatenate(obstructive_all)
    n_units = len(labels)
    print(
        f"{args.task}: seeds {args.seeds}, {n_units} units (operator x seed), "
        f"{len(jitter):,} frames; jitter {jitter.mean():.1%}, obstructive {obstructive.mean():.1%}"
    )
    head = (
        f"{'AUROC/unit':>11s} {'min-max':>11s} {'pooled':>7s} {'no obstr.':>10s} {'vs obstr.':>10s}"
    )
    print(f"{'detector':44s} {head}")
    for d in detectors:
        if not per_unit[d]:
            continue
        v = np.asarray(per_unit[d])
        c = np.asarray(per_unit_clean[d])
        o = np.asarray(per_unit_obstructive[d])
        p = auroc(np.concatenate(pooled[d]), jitter)
        print(
            f"{d:44s} {np.nanmean(v):11.3f} {np.nanmin(v):5.2f}-{np.nanmax(v):.2f} {p:7.3f} "
            f"{np.nanmean(c):10.3f} {np.nanmean(o):10.3f}"
        )
    if by_mode:
        total = sum(mode_frames.values())
        print(
            "response: jitter ranked above the obstructive frames of each error mode (AUROC per "
            "unit; share of obstructive frames): "
            + ", ".join(
                f"{name} {np.mean(v):.3f} ({mode_frames[name] / total:.0%})"
                for name, v in sorted(by_mode.items())
            )
        )
    if by_size["<= 0.35"]:
        print(
            "response: jitter ranked above the frames without a mistake, by the jitter frame's "
            "deviation |u - u*|: "
            + ", ".join(f"{key} {np.mean(v):.3f}" for key, v in by_size.items())
        )
    print(
        f"detection + repair of {n_timed:,} frames (no check), best of 3: "
        + ", ".join(f"{name} {t:.2f} s" for name, t in timings.items())
        + f"; response / band {timings['response'] / timings['band']:.2f}"
    )
    if args.selftrain:
        print(
            f"scoring every unit once, side by side (CPU s): response {seconds['response']:.2f}, "
            f"selftrain on top of the response score {seconds['selftrain']:.2f}; "
            f"ratio {(seconds['response'] + seconds['selftrain']) / seconds['response']:.1f}"
        )
    times = np.asarray(response_times)
    print(
        f"response time read from the data: {times.mean():.3f} s per unit "
        f"({times.min():.3f}-{times.max():.3f})"
    )
    for name, flagged in flag_sets.items():
        flagged = np.concatenate(flagged)
        pr = precision_recall(flagged, jitter)
        print(
            f"{name} flags: {flagged.mean():.1%} of frames; "
            + ", ".join(f"{k} {v:.3f}" for k, v in pr.items() if isinstance(v, float))
        )
    if near_all:
        near = np.concatenate(near_all)
        deviation = np.concatenate(deviation_all)
        print(
            f"label anatomy: {near[jitter].mean():.1%} of jitter frames within 2 steps of an "
            f"intended switch; {(deviation[jitter] <= 0.35).mean():.1%} deviate <= 0.35 "
            f"(tolerance 0.25); mean deviation jitter {deviation[jitter].mean():.2f}, "
            f"obstructive {deviation[obstructive].mean():.2f}, none "
            f"{deviation[~jitter & ~obstructive].mean():.2f}"
        )
    print(f"wall time {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
