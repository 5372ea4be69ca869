"""Every registered method follows the estimator conventions (scikit-learn's checks, in small).

Parameters round trip through get_params / set_params / clone; an invalid parameter is a
ConfigError naming it, raised when the method runs; ``score`` never changes the method; every
report carries the ids of the dataset it scored.
"""

import copy

import numpy as np
import pytest
from sklearn.base import clone

from demosift.clean.issues import METHODS, method_class
from demosift.data.synthetic import make_demos
from demosift.errors import ConfigError

FAST = {
    "low_confidence": {
        "n_folds": 2,
        "treatment": "none",
        "group_by": None,
        "make_policy": "mlp",
        "train_kwargs": {"iterations": 5, "batch_size": 16},
    },
    "jitter": {},
    "jitter_targeted": {},
    "coherence": {"n_jobs": 1},
    "idle_trim": {},
}
INVALID = {
    "low_confidence": {"treatment": "relabel"},
    "jitter": {"order": 0},
    "jitter_targeted": {"null_p": 1.5},
    "idle_trim": {"side": "middle"},
    "coherence": {"alpha": 1.5},
}


@pytest.fixture(scope="module")
def demos():
    return make_demos(6, 20, jitter_std=0.1, seed=2)


def test_every_registered_method_is_covered_here():
    assert set(FAST) == set(METHODS) == set(INVALID)


@pytest.mark.parametrize("name", sorted(METHODS))
def test_params_round_trip_and_clone(name):
    method = method_class(name)(**FAST[name])
    params = method.get_params(deep=False)
    twin = clone(method)
    assert twin is not method and twin.get_params(deep=False).keys() == params.keys()
    for key, value in params.items():
        assert twin.get_params(deep=False)[key] == value
    changed = clone(method).set_params(seed=7) if "seed" in params else clone(method)
    assert method.get_params(deep=False) == params  # the original is untouched
    if "seed" in params:
        assert changed.seed == 7
    with pytest.raises(ConfigError, match="has no parameter"):
        method.set_params(no_such_parameter=1)


@pytest.mark.parametrize("name", sorted(METHODS))
def test_score_never_changes_the_method_and_fills_ids(name, demos):
    method = method_class(name)(**FAST[name])
    before = {k: copy.copy(v) for k, v in vars(method).items()}
    report = method.score(demos)
    assert vars(method).keys() == before.keys()
    for key, value in vars(method).items():
        assert value is before[key] or value == before[key], key
    ids = demos.frame_ids if report.level == "frame" else demos.episode_ids
    np.testing.assert_array_equal(report.ids, ids)


@pytest.mark.parametrize("name", sorted(METHODS))
def test_invalid_parameters_fail_when_the_method_runs(name, demos):
    ((param, value),) = INVALID[name].items()
    method = method_class(name)(**{**FAST[name], param: value})  # __init__ only stores
    assert getattr(method, param) == value
    with pytest.raises(ConfigError, match=param):
        method.score(demos)
