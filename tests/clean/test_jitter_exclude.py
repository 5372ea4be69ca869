"""Excluded action dimensions pass through jitter correction bit for bit, even out of bounds."""

import numpy as np
import pytest

from demosift import Demonstrations
from demosift.clean.jitter import JitterCorrection


def test_excluded_channel_is_not_clipped_or_changed():
    rng = np.random.default_rng(0)
    steer = rng.uniform(-1, 1, size=40)
    grip = np.where(np.arange(40) < 20, 1.5, -1.0)  # outside the declared bounds on purpose
    demos = Demonstrations(
        np.stack([steer, grip], axis=1),
        [40],
        control_hz=1 / 0.35,
        action_low=[-1, -1],
        action_high=[1, 1],
        action_names=["steer", "grip"],
        validate=False,
    )
    with pytest.warns(UserWarning):
        demos = Demonstrations(
            demos.actions,
            [40],
            control_hz=demos.control_hz,
            action_low=[-1, -1],
            action_high=[1, 1],
            action_names=["steer", "grip"],
        )
    out = JitterCorrection(exclude=("grip",)).clean(demos).demos
    np.testing.assert_array_equal(out.actions[:, 1], demos.actions[:, 1])
    assert not np.array_equal(out.actions[:, 0], demos.actions[:, 0])
    assert out.actions[:, 0].min() >= -1 and out.actions[:, 0].max() <= 1
