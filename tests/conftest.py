"""Shared fixtures: small datasets built in memory (fast; no file written unless a test asks)."""

from __future__ import annotations

import pytest

from demosift.data.demonstrations import Demonstrations
from demosift.data.synthetic import make_demos


@pytest.fixture
def small_demos() -> Demonstrations:
    """12 episodes of 5..15 frames, state (4,) + 16x16 RGB images, 3 operators, a filter key."""
    demos = make_demos(12, (5, 15), image_size=16, n_operators=3, outlier_fraction=0.1, seed=3)
    return demos.with_filter_key("odd", [1, 3, 5, 7])


@pytest.fixture
def state_demos() -> Demonstrations:
    """20 episodes of 30 frames, state only, 2 operators (no images)."""
    return make_demos(20, 30, n_operators=2, seed=4)


@pytest.fixture(scope="session")
def run_cli():
    """``run_cli(args) -> exit code`` of ``demosift ARGS`` run in this process (main()); the
    one CLI runner of the tests (session-scoped, so module fixtures can run the CLI too).
    """
    from demosift.cli import main

    def run(args):
        with pytest.raises(SystemExit) as exc:
            main([str(a) for a in args])
        return exc.value.code

    return run
