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
starts; more steps alone did not help (64 x 64, 4,000 steps: 13% / 37%, training loss 0.0054),
a wider network did (see ``docs/results/fetchpush/README.md`` for every candidate measured).
"""


def simulate(
    n_operators: int, n_episodes: int, image_size: int, seed: int, n_jobs: int
) -> Demonstrations:
    """The operators' demonstrations of the first ``n_episodes`` training starts.

    ``image_size`` is ignored: the task records the state only.
    """
    from demosift.sim.fetch_push_operators import simulate_push_demonstrations

    del image_size
    return simulate_push_demonstrations(
        n_operators=n_operators, n_episodes=n_episodes, seed=seed, n_jobs=n_jobs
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
