"""Small synthetic datasets with planted, labelled errors, for tests, examples and benchmarks.

The clean behaviour is a smooth function of the state, so a learner can fit it; planted errors
are labelled in the ``mistake`` annotation (codes from :mod:`demosift.data.labels`) so that a
detector's precision and recall can be measured.
"""

from __future__ import annotations

import numpy as np

from demosift.data.demonstrations import Demonstrations
from demosift.data.labels import MISTAKE_JITTER, MISTAKE_LABELS, MISTAKE_OBSTRUCTIVE


def make_demos(
    n_episodes: int = 24,
    length: int | tuple[int, int] = 40,
    *,
    action_dim: int = 2,
    state_dim: int = 4,
    image_size: int | None = None,
    n_operators: int = 1,
    outlier_fraction: float = 0.0,
    jitter_std: float = 0.0,
    control_hz: float = 1 / 0.35,
    seed: int = 0,
) -> Demonstrations:
    """Build a dataset whose clean actions are ``tanh(W @ state)`` along smooth state paths.

    Parameters
    ----------
    n_episodes, length
        Number of episodes; a fixed length or a ``(low, high)`` range drawn per episode.
    action_dim, state_dim
        Sizes of the action and ``state`` vectors.
    image_size
        If given, adds an ``image`` observation (``image_size`` square RGB uint8) that draws the
        first two state coordinates as a bright square.
    n_operators
        Episodes are dealt round-robin to operators ``op0``, ``op1``, ...
    outlier_fraction
        Share of frames whose action is replaced by its negation (an obstructive segment of
        3 to 6 frames), labelled ``obstructive``.
    jitter_std
        Standard deviation of added white action noise, labelled ``jitter`` where added.
    seed
        Seeds every random draw.
    """
    rng = np.random.default_rng(seed)
    weights = rng.normal(size=(action_dim, state_dim)) / np.sqrt(state_dim)
    episodes_actions, states, mistakes, metas = [], [], [], []
    for i in range(n_episodes):
        t_len = length if isinstance(length, int) else int(rng.integers(length[0], length[1] + 1))
        phase = rng.uniform(0, 2 * np.pi, size=state_dim)
        freq = rng.uniform(0.05, 0.15, size=state_dim)
        t = np.arange(t_len)[:, None]
        state = np.sin(freq * t + phase).astype(np.float32)
        actions = np.tanh(state @ weights.T).astype(np.float32)
        mistake = np.zeros(t_len, dtype=np.int8)
        if jitter_std > 0:
            actions = actions + rng.normal(0, jitter_std, size=actions.shape).astype(np.float32)
            mistake[:] = MISTAKE_JITTER
        n_bad = int(round(outlier_fraction * t_len))
        while n_bad > 0 and t_len > 6:
            seg = min(int(rng.integers(3, 7)), n_bad)
            start = int(rng.integers(0, t_len - seg))
            actions[start : start + seg] = -actions[start : start + seg]
            mistake[start : start + seg] = MISTAKE_OBSTRUCTIVE
            n_bad -= seg
        episodes_actions.append(np.clip(actions, -1, 1))
        states.append(state)
        mistakes.append(mistake)
        metas.append(
            {
                "operator": f"op{i % n_operators}",
                "index": i // n_operators,
                "success": True,
                "source": "synthetic",
            }
        )
    lengths = np.array([len(a) for a in episodes_actions])
    observations: dict[str, np.ndarray] = {"state": np.concatenate(states)}
    if image_size is not None:
        observations["image"] = _draw_squares(observations["state"], image_size)
    return Demonstrations(
        actions=np.concatenate(episodes_actions),
        episode_ends=np.cumsum(lengths),
        observations=observations,
        annotations={"mistake": np.concatenate(mistakes)},
        episode_meta=metas,
        control_hz=control_hz,
        action_low=-np.ones(action_dim),
        action_high=np.ones(action_dim),
        action_names=[f"u{j}" for j in range(action_dim)],
        attrs={
            "label_names": {"mistake": list(MISTAKE_LABELS)},
            "generator": "make_demos",
            "seed": seed,
        },
    )


def _draw_squares(state: np.ndarray, size: int) -> np.ndarray:
    images = np.zeros((len(state), size, size, 3), dtype=np.uint8)
    half = max(1, size // 10)
    centres = ((state[:, :2] + 1) / 2 * (size - 2 * half) + half).astype(int)
    for i, (cx, cy) in enumerate(centres):
        images[i, cy - half : cy + half, cx - half : cx + half] = (220, 40, 40)
    return images


def planted_point_sets(
    n_episodes: int,
    *,
    frames: tuple[int, int] = (40, 80),
    planted_fraction: float = 0.05,
    seed: int = 0,
) -> tuple[list[np.ndarray], np.ndarray]:
    """2-D point sets ``(s_j, a_j)`` of coherent episodes with incoherent ones planted.

    For coherence filtering at scale (:mod:`demosift.stats.ks_graph`). A coherent episode
    follows ``a = A sin(2 pi s) + noise`` over a sensing value ``s`` that advances at its own
    speed (``A`` varies per episode); of the planted episodes, half follow the mirrored
    behaviour ``a = -A sin(2 pi s)`` (together a second coherent set), half act at random around
    a level of their own (each incoherent with every other episode).

    Returns
    -------
    samples
        ``n_episodes`` arrays of shape (T_i, 2).
    kind
        Per episode: 0 coherent, 1 mirrored, 2 random.
    """
    rng = np.random.default_rng(seed)
    kind = np.zeros(n_episodes, np.int64)
    n_planted = int(round(planted_fraction * n_episodes))
    planted = rng.choice(n_episodes, n_planted, replace=False)
    kind[planted[: n_planted // 2]] = 1
    kind[planted[n_planted // 2 :]] = 2
    samples = []
    for k in kind:
        t = int(rng.integers(frames[0], frames[1] + 1))
        speed = rng.uniform(0.8, 1.2)
        s = np.clip(np.linspace(0, 1, t) ** speed + rng.normal(0, 0.02, t), 0, 1)
        amp = rng.uniform(0.4, 0.6)
        if k == 2:
            a = rng.uniform(-0.6, 0.6) + rng.uniform(0.05, 0.3) * rng.standard_normal(t)
        else:
            a = (1 if k == 0 else -1) * amp * np.sin(2 * np.pi * s) + rng.normal(0, 0.05, t)
        samples.append(np.c_[s, a])
    return samples, kind
