"""The Chuck et al. protocol on a second task: gymnasium-robotics' FetchPush (``fetchpush``).

The same protocol as :mod:`demosift.experiments.chuck2017`, run on ``demosift/FetchPush-v0``
(:mod:`demosift.sim.fetch_push`) so that no method is judged on one simulator only: 8 simulated
operators (:mod:`demosift.sim.fetch_push_operators`) each demonstrate the same 60 fixed training
starts; for every operator and treatment a state policy (MLP) is trained with the same number of
iterations and rolled out from the same 30 held-out test starts (200 steps); the headline is the
mean success over operators and each treatment's paired difference to the baseline.

What differs from part extraction, each chosen before any result was seen:

- **policy**: the state MLP only (the task has no image observation here);
- **time limit**: 200 steps of 40 ms (see :data:`demosift.sim.fetch_push.MAX_STEPS`);
- **policy recipe** (:data:`POLICY_HIDDEN_SIZES`, :data:`POLICY_ITERATIONS`): chosen on the
  scripted expert's own demonstrations of the 60 training starts, judged on training starts and
  on validation starts drawn with another seed (``initial_states("test", seed=1)``), never on
  the 30 test starts (see :data:`POLICY_ITERATIONS`); the low-confidence fold models keep the
  library's default network and iterations (the detector is not tuned to the task);
- **jitter correction's cutoff**: the paper's 0.2 Hz at part extraction's 2.86 Hz control rate is
  0.07 of the sampling rate; the same share of FetchPush's 25 Hz is :data:`JITTER_CUTOFF_HZ`
  = 1.75 Hz (a 0.2 Hz filter would flatten a whole 4-8 s demonstration), and the cutoff sweep is
  scaled the same way (:data:`CUTOFF_SWEEP_HZ`).

Everything else (treatments, folds, the 5% threshold, training, statistics) is the protocol's.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from demosift.data.demonstrations import Demonstrations
from demosift.errors import ConfigError

TASK_NAME = "fetch_push"
"""The task's name in the protocol's task registry."""
CONTROL_HZ = 25.0
PART_EXTRACTION_HZ = 1 / 0.35
JITTER_CUTOFF_HZ = 0.2 * CONTROL_HZ / PART_EXTRACTION_HZ
"""The paper's 0.2 Hz cutoff as the same share of this task's control rate (1.75 Hz)."""
CUTOFF_SWEEP_HZ = tuple(
    round(c * CONTROL_HZ / PART_EXTRACTION_HZ, 4) for c in (0.1, 0.4, 0.7, 1.0, 1.4)
)
"""Part extraction's cutoff sweep (0.1-1.4 Hz) scaled the same way (0.875-12.25 Hz)."""
MAX_STEPS = 200
POLICY_HIDDEN_SIZES = (256, 256)
POLICY_ITERATIONS = 4000
"""The evaluated state policy's recipe (Adam 3e-3, batch 64, as the library's defaults).

Chosen before any operator data was used: a policy trained on the scripted expert's 60
demonstrations (4,266 frames) and rolled out from 15 training starts and from 30 validation
starts (``initial_states("test", seed=1)``, not the test starts). The library's default MLP
(64 x 64, 500 steps) succeeded on 7-13% of the training starts and 27-33% of the validation
starts; more steps alone helped little (64 x 64, 4,000 steps: 13-33% / 33-37%, training loss
0.005), a wider network more (256 x 256, 4,000 steps: 40% / 53%, loss 0.003; 8,000 steps: 60% /
50% at twice the training cost; 512 x 512 fitted worse at this rate). Every candidate is in
``docs/results/fetchpush/recipe.json``. None reached a clear majority of the starts.
"""


def simulate(
    n_operators: int,
    n_episodes: int,
    image_size: int,
    seed: int,
    n_jobs: int,
    *,
    p_wrong_goal: float = 0.0,
) -> Demonstrations:
    """The operators' demonstrations of the first ``n_episodes`` training starts.

    ``image_size`` is ignored: the task records the state only. ``p_wrong_goal``: the share of
    each operator's episodes pushed toward a misread goal (``with_wrong_goal``; 0: the default
    profiles, data unchanged).
    """
    from demosift.sim.fetch_push_operators import (
        PUSH_OPERATOR_PROFILES,
        simulate_push_demonstrations,
        with_wrong_goal,
    )

    del image_size
    profiles = with_wrong_goal(PUSH_OPERATOR_PROFILES, p_wrong_goal) if p_wrong_goal else None
    return simulate_push_demonstrations(
        n_operators=n_operators, n_episodes=n_episodes, seed=seed, n_jobs=n_jobs, profiles=profiles
    )


def make_expert() -> Any:
    """The task's scripted expert (the protocol's oracle)."""
    from demosift.sim.fetch_push_expert import FetchPushExpert

    return FetchPushExpert()


def make_env(image_size: int, obs_mode: str, max_steps: int) -> Any:
    """The environment policies are rolled out in (``obs_mode`` must be ``"state"``)."""
    from demosift.sim.fetch_push import FetchPushEnv

    del image_size
    if obs_mode != "state":
        raise ConfigError(
            "the fetchpush task records the state only: use policy='mlp', not the image policy"
        )
    return FetchPushEnv(obs_mode="state", max_steps=max_steps)


def test_states(n: int) -> Sequence[Any]:
    """The first ``n`` of the 30 fixed held-out test starts."""
    from demosift.sim.fetch_push import initial_states

    return initial_states("test")[:n]


PRESETS = ("paper", "demo", "tiny")
"""The scales of ``demosift reproduce fetchpush --scale``."""


def fetchpush_config(scale: str = "paper", **changes: Any) -> Any:
    """The protocol's configuration for this task at a preset scale.

    Parameters
    ----------
    scale
        ``"paper"`` (8 operators x 60 demonstrations, 30 test starts, 3 training seeds),
        ``"demo"`` (4 x 30, a few minutes) or ``"tiny"`` (seconds; numbers mean nothing). The
        presets are the part-extraction presets with this task's settings (see the module
        docstring); ``tiny`` keeps rollouts at 60 steps.
    **changes
        Any other :class:`~demosift.experiments.chuck2017.Chuck2017Config` setting.

    Returns
    -------
    Chuck2017Config
    """
    from demosift.errors import did_you_mean
    from demosift.experiments.chuck2017 import Chuck2017Config

    if scale not in PRESETS:
        raise ConfigError(
            f"--scale must be one of {list(PRESETS)}, got {scale!r}." + did_you_mean(scale, PRESETS)
        )
    values: dict[str, Any] = dict(
        task=TASK_NAME,
        policy="mlp",
        image_size=16,
        max_steps=MAX_STEPS,
        cutoff_hz=JITTER_CUTOFF_HZ,
        cutoff_sweep=CUTOFF_SWEEP_HZ if scale == "paper" else (CUTOFF_SWEEP_HZ[2],),
    )
    if scale == "tiny":
        values["max_steps"] = 60
    else:
        from demosift.policies.config import DEFAULT_ITERATIONS

        # the policy recipe; the scoring fold models keep the preset's (the library's) steps
        values["iterations"] = POLICY_ITERATIONS
        values["scoring_iterations"] = 600 if scale == "demo" else DEFAULT_ITERATIONS
    values["hidden_sizes"] = POLICY_HIDDEN_SIZES
    values.update(changes)
    return Chuck2017Config.preset(scale, **values)


# ============================================================================ report
#: Issue 10's targets, set on part extraction (state MLP, 3 data seeds): the share of the oracle's
#: gain each treatment must recover (+16 and +19 points there), and the CI above 0 on any task.
TARGET_SHARES = {"auto": 0.6, "auto_b10": 0.7}


def _points(d: dict[str, Any] | None) -> str:
    if not d:
        return "-"
    return (
        f"{100 * d['mean']:+.1f} ± {100 * d['se']:.1f} "
        f"[{100 * d['ci_low']:+.1f}, {100 * d['ci_high']:+.1f}]"
    )


def _share(v: Any) -> str:
    return "-" if v is None else f"{100 * v:.0f}%"


def _detection(variant: dict[str, Any] | None) -> str:
    if not variant or variant.get("precision") is None:
        return "-"
    return f"P {variant['precision']:.2f}, R {variant['recall']:.2f}"


def target_rows(
    summary: dict[str, Any], reference: dict[str, Any] | None = None
) -> list[dict[str, Any]]:
    """Issue 10's part-extraction targets checked on this task's summary.

    Parameters
    ----------
    summary
        :func:`~demosift.experiments.chuck2017_report.summarize` of a FetchPush run.
    reference
        The same summary of the part-extraction run the targets were set on (optional; its
        values are set beside this task's).

    Returns
    -------
    list of dict
        One row per target: ``target``, ``fetchpush`` and ``part_extraction`` (formatted) and
        ``holds`` (bool, or None when the treatment did not run).
    """
    diffs = summary.get("difference_to_baseline", {})
    variants = summary.get("auto", {}).get("variants", {})
    ref_diffs = (reference or {}).get("difference_to_baseline", {})
    ref_variants = (reference or {}).get("auto", {}).get("variants", {})
    rows: list[dict[str, Any]] = []

    def add(target: str, here: str, there: str, holds: bool | None) -> None:
        rows.append({"target": target, "fetchpush": here, "part_extraction": there, "holds": holds})

    for name, what in (("lcc", "paper LCC (5%)"), ("oracle", "oracle relabel")):
        d = diffs.get(name)
        add(
            f"{what}: gain with its 95% CI above 0",
            _points(d),
            _points(ref_diffs.get(name)),
            None if d is None else d["ci_low"] > 0,
        )
    oracle = diffs.get("oracle")
    # a share of the oracle's gain means something only where relabelling gains
    oracle_gains = oracle is not None and oracle["mean"] > 0
    for name, label in (("auto", "auto, no expert"), ("auto_b10", "auto + expert 10%")):
        v, d = variants.get(name), diffs.get(name)
        share = TARGET_SHARES[name]
        ref = ref_variants.get(name, {})
        own_share = None if v is None or not oracle_gains else v["share_of_oracle_gain"]
        add(
            f"{label}: gain with its 95% CI above 0",
            _points(d),
            _points(ref_diffs.get(name)),
            None if d is None else d["ci_low"] > 0,
        )
        add(
            f"{label}: at least {100 * share:.0f}% of the oracle's gain",
            _share(own_share) if oracle_gains or v is None else "- (the oracle does not gain)",
            _share(ref.get("share_of_oracle_gain")),
            None if own_share is None else own_share >= share,
        )
        add(
            f"{label}: flagged frames vs obstructive labels",
            _detection(v),
            _detection(ref),
            None,
        )
    v = variants.get("auto_b10")
    if v is not None and v.get("versus_auto") is not None:
        ref = ref_variants.get("auto_b10", {})
        add(
            "expert 10%: each query worth more than a deletion (gain over auto, CI above 0)",
            _points(v["versus_auto"]),
            _points(ref.get("versus_auto")),
            v["versus_auto"]["ci_low"] > 0,
        )
        add(
            "expert 10%: queries within the budget (share of frames asked)",
            _share(v["query_share"]),
            _share(ref.get("query_share")),
            v["query_share"] is not None and v["query_share"] <= 0.10 + 1e-9,
        )
    auroc = summary.get("auto", {}).get("auroc_all_frames")
    ref_auroc = (reference or {}).get("auto", {}).get("auroc_all_frames")
    add(
        "every-frame scores rank obstructive frames (AUROC)",
        "-" if auroc is None else f"{auroc:.3f}",
        "-" if ref_auroc is None else f"{ref_auroc:.3f}",
        None,
    )
    return rows


def targets_section(
    summary: dict[str, Any], reference: dict[str, Any] | None = None, notes: Sequence[str] = ()
) -> Any:
    """The report section that checks issue 10's targets on this task (and says why)."""
    from demosift.experiments.document import Bullets, Section, Table

    rows = target_rows(summary, reference)
    mark = {True: "holds", False: "**does not hold**", None: "-"}
    blocks: list[Any] = [
        "Points: paired difference to the baseline ± SE [95% bootstrap CI]. The targets were "
        "set on part extraction (state MLP, 3 data seeds); the share of the oracle's gain is "
        "the part that carries over between tasks, the points do not. P/R: precision and "
        "recall of the flagged frames against the obstructive labels.",
        Table(
            ["target", "FetchPush", "part extraction", "on FetchPush"],
            [[r["target"], r["fetchpush"], r["part_extraction"], mark[r["holds"]]] for r in rows],
        ),
    ]
    if notes:
        blocks.append(Bullets(list(notes)))
    return Section("Issue 10's part-extraction targets on FetchPush", blocks)


def recipe_section(candidates: Sequence[dict[str, Any]]) -> Any:
    """The report section on how the policy recipe was chosen (before any operator data)."""
    from demosift.experiments.document import Section, Table

    rows = [
        [
            "x".join(str(h) for h in c["hidden_sizes"]),
            str(c["iterations"]),
            f"{c['lr']:g}",
            str(c["batch_size"]),
            str(c["train_seed"]),
            f"{100 * c['train_success']:.0f}%",
            f"{100 * c['validation_success']:.0f}%",
            f"{c['final_loss']:.4f}",
        ]
        for c in candidates
    ]
    return Section(
        "Policy recipe (chosen on the expert's demonstrations, not on test starts)",
        [
            "A state MLP trained on the scripted expert's own demonstrations of the 60 training "
            "starts (4,266 frames), rolled out from the first 15 training starts and from 30 "
            'validation starts (`initial_states("test", seed=1)`, a different draw from the 30 '
            "test starts). Candidates measured one or two at a time at `nice -n 6` on the shared "
            "2-core machine (load 8-18). The low-confidence fold models keep the library's "
            "default network (64 x 64, 500 steps, Adam 3e-3, batch 64): the recipe is the "
            "evaluated policy's, the detector is not tuned to the task.",
            Table(
                [
                    "hidden",
                    "steps",
                    "lr",
                    "batch",
                    "seed",
                    "train starts (15)",
                    "validation starts (30)",
                    "final loss",
                ],
                rows,
            ),
            f"Chosen: {'x'.join(str(h) for h in POLICY_HIDDEN_SIZES)}, {POLICY_ITERATIONS} "
            "steps at the library's learning rate and batch (so the detector's training "
            "settings stay the defaults).",
        ],
    )
