"""What both simulators' operators share (demosift.sim.teleop): one copy, the same checks."""

import dataclasses

import numpy as np
import pytest

from demosift.errors import ConfigError
from demosift.sim import fetch_push_operators, operators, teleop

PROFILES = [operators.OPERATOR_PROFILES[0], fetch_push_operators.PUSH_OPERATOR_PROFILES[0]]


@pytest.mark.parametrize("profile", PROFILES)
def test_every_task_checks_its_profiles_alike_naming_the_field(profile):
    for field, value, message in [
        ("p_backtrack", 1.5, "p_backtrack must be a probability"),
        (f"p_{profile.error_modes[0]}", -0.1, f"p_{profile.error_modes[0]} must be a probability"),
        ("dead_zone", 1.0, r"dead_zone must lie in \[0, 1\)"),
        ("p_wrong_goal", 1.5, "p_wrong_goal must be a probability"),
        ("gain", 3.0, r"gain must lie in \(0, 3\)"),
    ]:
        with pytest.raises(ConfigError, match=f"^{profile.name}: {message}"):
            dataclasses.replace(profile, **{field: value})
    # one copy of the wrong-goal profiles, whichever module a caller imports it from
    assert operators.with_wrong_goal is fetch_push_operators.with_wrong_goal
    (wrong,) = teleop.with_wrong_goal([profile], 0.25)
    assert type(wrong) is type(profile) and wrong.p_wrong_goal == 0.25
    assert dataclasses.replace(wrong, p_wrong_goal=0.0) == profile


@pytest.mark.parametrize(
    "dead_zone, n_axes",
    [(operators.apply_dead_zone, 2), (fetch_push_operators.apply_dead_zone, 3)],
)
def test_the_dead_zone_is_one_rule_under_each_tasks_norm(dead_zone, n_axes):
    rng = np.random.default_rng(0)
    for command in rng.uniform(-1, 1, (200, n_axes)):
        out = dead_zone(command, 0.265)
        size = np.linalg.norm(command)
        if size <= 0.265:
            assert not out.any()
        else:  # the same direction, the travel beyond the dead zone rescaled to [0, 1]
            np.testing.assert_allclose(out / np.linalg.norm(out), command / size)
            np.testing.assert_allclose(np.linalg.norm(out), min((size - 0.265) / 0.735, 1.0))
