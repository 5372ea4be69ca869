"""A dataset owns its actions and annotations: later writes to the caller's arrays miss it."""

import numpy as np
import pytest

from demosift import Demonstrations


def test_constructor_copies_writable_actions_and_annotations():
    actions = np.zeros((5, 2), np.float32)
    label = np.zeros(5, np.int8)
    demos = Demonstrations(actions, [2, 5], annotations={"mistake": label})
    actions[0, 0] = 99
    label[1] = 2
    assert demos.actions[0, 0] == 0
    assert demos.annotations["mistake"][1] == 0
    with pytest.raises(ValueError):
        demos.actions[0, 0] = 1  # read-only


def test_with_actions_owns_the_new_controls_and_keeps_the_originals():
    demos = Demonstrations(np.zeros((3, 2)), [3])
    new = np.ones((3, 2))
    cleaned = demos.with_actions(new, step={"step": "test"})
    new[0, 0] = -5
    assert cleaned.actions[0, 0] == 1
    np.testing.assert_array_equal(cleaned.annotations["original_actions"], np.zeros((3, 2)))
    assert demos.actions.sum() == 0


def test_derived_datasets_share_read_only_arrays_without_copying():
    demos = Demonstrations(np.zeros((4, 2)), [4])
    assert np.shares_memory(demos.with_meta(control_hz=3.0).actions, demos.actions)
