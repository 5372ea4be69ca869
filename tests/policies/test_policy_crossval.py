"""cross_val_predict: folds over episodes, held-out predictions, outlier frames stand out."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from demosift.data.synthetic import make_demos
from demosift.errors import ConfigError, DatasetError
from demosift.policies import MLPPolicy, assign_folds, cross_val_predict

FAST = {"iterations": 300, "batch_size": 32}


@pytest.fixture(autouse=True)
def _one_thread():
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture(scope="module")
def outlier_demos():
    return make_demos(36, (30, 45), n_operators=2, outlier_fraction=0.06, seed=3)


@pytest.fixture(scope="module")
def grouped_cv(outlier_demos):
    torch.set_num_threads(1)
    return cross_val_predict(
        outlier_demos, "mlp", n_folds=5, seed=0, train_kwargs=FAST, groups="operator"
    )


def test_folds_never_split_an_episode(outlier_demos, grouped_cv):
    cv = grouped_cv
    assert cv.fold.shape == (outlier_demos.n_episodes,)
    for sl, f in zip(outlier_demos.episode_slices(), cv.fold):
        assert np.all(cv.frame_fold[sl] == f)
    # every group has K + 1 folds of near-equal size, the test fold included
    for g in range(len(cv.group_names)):
        counts = np.bincount(cv.fold[cv.episode_group == g], minlength=6)
        assert counts.max() - counts.min() <= 1 and counts.min() >= 1


def test_groups_follow_operator_metadata(outlier_demos, grouped_cv):
    assert grouped_cv.group_names == ["op0", "op1"]
    ops = outlier_demos.meta_column("operator")
    assert np.all(ops[grouped_cv.episode_group == 0] == "op0")
    assert grouped_cv.train_errors.shape == (2, 5)
    assert grouped_cv.loss_curves.shape == (2, 5, FAST["iterations"])


def test_test_fold_is_nan_and_training_folds_are_predicted(outlier_demos, grouped_cv):
    cv = grouped_cv
    assert cv.is_test.any()
    assert np.all(np.isnan(cv.heldout_predictions[cv.is_test]))
    assert np.all(np.isnan(cv.cv_error[cv.is_test]))
    assert np.all(np.isfinite(cv.heldout_predictions[~cv.is_test]))
    expected = (
        (cv.heldout_predictions[~cv.is_test] - outlier_demos.actions[~cv.is_test]) ** 2
    ).sum(1)
    np.testing.assert_allclose(cv.cv_error[~cv.is_test], expected, rtol=1e-5)
    assert np.all(np.isfinite(cv.test_errors))


def test_planted_outlier_frames_get_the_highest_heldout_error(outlier_demos, grouped_cv):
    cv = grouped_cv
    scored = ~cv.is_test
    bad = (outlier_demos.annotations["mistake"] == 2) & scored
    good = (outlier_demos.annotations["mistake"] == 0) & scored
    assert bad.sum() > 20
    # the planted (negated) controls are far worse predicted than clean ones ...
    assert np.median(cv.cv_error[bad]) > 20 * np.median(cv.cv_error[good])
    # ... and the top-scoring frames are mostly planted ones
    top = np.argsort(np.where(scored, cv.cv_error, -np.inf))[::-1][: bad.sum()]
    precision = np.isin(top, np.flatnonzero(bad)).mean()
    assert precision > 0.8


def test_heldout_prediction_comes_from_a_model_that_never_saw_the_episode(outlier_demos):
    # An episode whose actions are replaced wholesale: if its own frames were in training the
    # model would fit them; held out, the prediction follows the other episodes instead.
    actions = np.asarray(outlier_demos.actions).copy()
    sl = outlier_demos.episode_slices()[0]
    actions[sl] = -actions[sl]
    flipped = outlier_demos.with_actions(actions, step={"step": "test"})
    cv = cross_val_predict(
        flipped, "mlp", n_folds=5, seed=0, train_kwargs=FAST, holdout_test_fold=False
    )
    assert cv.cv_error[sl].mean() > 10 * np.median(cv.cv_error)


def test_ensemble_and_sequential_give_the_same_models(outlier_demos):
    kwargs = dict(n_folds=4, seed=1, train_kwargs={"iterations": 120, "batch_size": 16})
    ens = cross_val_predict(outlier_demos, "mlp", training="ensemble", **kwargs)
    seq = cross_val_predict(outlier_demos, "mlp", training="sequential", **kwargs)
    assert ens.training == "ensemble" and seq.training == "sequential"
    np.testing.assert_array_equal(ens.fold, seq.fold)
    np.testing.assert_allclose(ens.heldout_predictions, seq.heldout_predictions, atol=1e-4)
    np.testing.assert_allclose(ens.loss_curves, seq.loss_curves, rtol=1e-4, atol=1e-6)


def test_same_seed_same_result_and_different_seed_different_folds(outlier_demos):
    kwargs = dict(n_folds=4, train_kwargs={"iterations": 60, "batch_size": 16})
    a = cross_val_predict(outlier_demos, "mlp", seed=5, **kwargs)
    b = cross_val_predict(outlier_demos, "mlp", seed=5, **kwargs)
    c = cross_val_predict(outlier_demos, "mlp", seed=6, **kwargs)
    np.testing.assert_array_equal(a.heldout_predictions, b.heldout_predictions)
    assert not np.array_equal(a.fold, c.fold)


def test_ungrouped_folds_match_demonstrations_fold_assignment(outlier_demos):
    cv = cross_val_predict(outlier_demos, "mlp", n_folds=5, seed=2, train_kwargs={"iterations": 5})
    np.testing.assert_array_equal(cv.fold, outlier_demos.fold_assignment(6, seed=2))
    np.testing.assert_array_equal(
        assign_folds(36, 6, np.random.default_rng(2)), outlier_demos.fold_assignment(6, seed=2)
    )


def test_callable_factory_and_per_episode_labels(outlier_demos):
    labels = ["a" if i < 18 else "b" for i in range(outlier_demos.n_episodes)]
    cv = cross_val_predict(
        outlier_demos,
        lambda d: MLPPolicy.from_demos(d, hidden_sizes=(16,)),
        n_folds=3,
        groups=labels,
        train_kwargs={"iterations": 10},
    )
    assert cv.group_names == ["a", "b"]
    assert cv.policy_config["hidden_sizes"] == [16]


def test_joblib_workers_match_in_process(outlier_demos):
    kwargs = dict(n_folds=3, seed=0, train_kwargs={"iterations": 40, "batch_size": 16})
    local = cross_val_predict(outlier_demos, "mlp", training="sequential", **kwargs)
    workers = cross_val_predict(outlier_demos, "mlp", training="sequential", n_jobs=2, **kwargs)
    np.testing.assert_array_equal(local.heldout_predictions, workers.heldout_predictions)


def test_tasks_do_not_depend_on_n_jobs_with_ensembles(outlier_demos):
    # a task is the fold models of one group, whatever n_jobs: the batched ensembles are the
    # same, so the numbers are bit-identical (not only close)
    kwargs = dict(n_folds=3, seed=0, groups="operator", train_kwargs={"iterations": 40})
    one = cross_val_predict(outlier_demos, "mlp", training="ensemble", **kwargs)
    two = cross_val_predict(outlier_demos, "mlp", training="ensemble", n_jobs=2, **kwargs)
    assert one.extra["tasks"] == 2 and one.backend == {"backend": "local", "n_jobs": 1}
    np.testing.assert_array_equal(one.heldout_predictions, two.heldout_predictions)
    np.testing.assert_array_equal(one.train_errors, two.train_errors)


def test_predict_rows_keeps_the_policy_mode(outlier_demos):
    from demosift.policies.runtime import as_tensor
    from demosift.policies.training import predict_rows

    policy = MLPPolicy.from_demos(outlier_demos)
    x = as_tensor(np.asarray(outlier_demos.frames("state")))
    policy.eval()
    predict_rows(policy, x, np.arange(10))
    assert not policy.training
    policy.train()
    predict_rows(policy, x, np.arange(10))
    assert policy.training


def test_old_backend_values_point_to_training(outlier_demos):
    with pytest.raises(ConfigError, match="training='ensemble'"):
        cross_val_predict(outlier_demos, "mlp", backend="ensemble")


def test_cuda_device_without_a_gpu_is_a_clear_error(outlier_demos):
    if torch.cuda.is_available():
        pytest.skip("a GPU is present: the error path cannot be exercised")
    with pytest.raises(ConfigError, match="no CUDA GPU"):
        cross_val_predict(outlier_demos, "mlp", device="cuda")


def test_progress_reaches_the_total(outlier_demos):
    seen = []
    cross_val_predict(
        outlier_demos, "mlp", n_folds=3, train_kwargs={"iterations": 20},
        progress=lambda done, total: seen.append((done, total)),
    )  # fmt: skip
    assert seen[-1] == (3 * 20, 3 * 20)
    assert all(a <= b for (a, _), (b, _) in zip(seen, seen[1:]))


def test_clear_errors(outlier_demos):
    with pytest.raises(DatasetError, match="too few"):
        cross_val_predict(outlier_demos, "mlp", n_folds=20, groups="operator")
    with pytest.raises(ConfigError, match="unknown training option 'iteration'"):
        cross_val_predict(outlier_demos, "mlp", train_kwargs={"iteration": 5})
    with pytest.raises(ConfigError, match="no episode has metadata"):
        cross_val_predict(outlier_demos, "mlp", groups="surgeon")
    with pytest.raises(ConfigError, match="backend"):
        cross_val_predict(outlier_demos, "mlp", backend="gpu")
    with pytest.raises(DatasetError, match="image"):
        cross_val_predict(outlier_demos, "conv")


def test_input_dataset_is_not_modified(outlier_demos):
    before = np.array(outlier_demos.actions), np.array(outlier_demos.observations["state"])
    cross_val_predict(outlier_demos, "mlp", n_folds=3, train_kwargs={"iterations": 5})
    np.testing.assert_array_equal(outlier_demos.actions, before[0])
    np.testing.assert_array_equal(outlier_demos.observations["state"], before[1])
