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

Run: ``python benchmarks/bench_jitter_detection.py --seeds 0 1 2 --bound`` (part extraction,
8 operators x 60 episodes, state only; about a minute per seed on an idle core);
``--task fetch`` runs FetchPush's simulated operators instead.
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


def simulate(task: str, seed: int, n_operators: int, n_episodes: int) -> Demonstrations:
    """One data seed of the task's simulated operators (state observations only)."""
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
    report = TargetedJitterCorrection(check=False).score(op)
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
    args = parser.parse_args()
    started = time.perf_counter()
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
