"""The Ray backend gives exactly the local backend's numbers (one Ray instance, loopback only).

Runs inside a private network namespace (see ``ray_netns.py``); about 20-30 s, most of it Ray's
start-up on a 2-core machine.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from ray_netns import init_local_ray, inside_private_netns, rerun_in_private_netns

from demosift.backends import LocalBackend, get_backend
from demosift.clean.coherence import CoherenceFilter
from demosift.data.io import load
from demosift.data.synthetic import make_demos
from demosift.errors import ConfigError
from demosift.policies import cross_val_predict


def test_get_backend_names_and_errors():
    assert isinstance(get_backend("local", n_jobs=2), LocalBackend)
    with pytest.raises(ConfigError, match="Did you mean .ray."):
        get_backend("rey")
    with pytest.raises(ConfigError, match="ray only|backend='ray'"):
        get_backend("local", address="auto")


def test_ray_refuses_a_dataset_without_its_file():
    from demosift.backends import DatasetRef

    demos = make_demos(6, 10, seed=0)
    with pytest.raises(ConfigError, match="built in memory"):
        DatasetRef.of(demos)


def test_ray_equals_local_for_scoring_and_filtering(request, tmp_path):
    if not inside_private_netns():
        rerun_in_private_netns(request.node.nodeid)
        return
    import ray

    from demosift.backends import RayBackend

    torch.set_num_threads(1)
    path = make_demos(30, (20, 30), n_operators=2, outlier_fraction=0.1, seed=5).save(
        tmp_path / "demos.h5"
    )
    demos = load(path)
    kwargs = dict(n_folds=3, seed=4, groups="operator", train_kwargs={"iterations": 60})
    local = cross_val_predict(demos, "mlp", **kwargs)
    init_local_ray(configure_logging=False)
    try:
        with RayBackend() as backend:  # joins the session above, leaves it running
            remote = cross_val_predict(demos, "mlp", backend=backend, **kwargs)
            np.testing.assert_array_equal(remote.heldout_predictions, local.heldout_predictions)
            np.testing.assert_array_equal(remote.train_errors, local.train_errors)
            assert remote.backend["backend"] == "ray" and remote.extra["tasks"] == 2
            # a dataset changed in memory is not what the workers would read
            changed = demos.with_actions(np.asarray(demos.actions) * 0.5, step={"step": "t"})
            with pytest.raises(ConfigError, match="differs from its file"):
                cross_val_predict(changed, "mlp", backend=backend, **kwargs)
            for graph in ("all", "knn"):
                params = dict(n_jobs=1, graph=graph, n_neighbors=4)
                here = CoherenceFilter(**params).score(demos)
                there = CoherenceFilter(**params, backend=backend).score(demos)
                np.testing.assert_array_equal(there.scores, here.scores)
                assert there.info["candidate_sets"] == here.info["candidate_sets"]
        assert ray.is_initialized()
    finally:
        ray.shutdown()


def test_execution_config_checks_its_options():
    from demosift.backends.config import ExecutionConfig

    assert ExecutionConfig().method_arguments()["device"] == "cpu"
    with pytest.raises(ConfigError, match="--ray-address needs --backend ray"):
        ExecutionConfig(ray_address="auto")
    with pytest.raises(ConfigError, match="Did you mean 'ray'"):
        ExecutionConfig(backend="rey")
    with pytest.raises(ConfigError, match="--device"):
        ExecutionConfig(device="tpu")
    ray_backend = ExecutionConfig(backend="ray", ray_address="auto", device="cuda").make_backend()
    assert ray_backend.describe()["num_gpus_per_task"] == 1  # connects only when used


def test_cli_refuses_cuda_without_a_gpu(tmp_path, capsys):
    if torch.cuda.is_available():
        pytest.skip("a GPU is present")
    from demosift.cli import main

    path = make_demos(12, 10, seed=0).save(tmp_path / "d.h5")
    with pytest.raises(SystemExit) as exit_info:
        main(["score", str(path), "-o", str(tmp_path / "s.h5"), "--device", "cuda", "--folds", "2"])
    assert exit_info.value.code == 2
    assert "no CUDA GPU" in capsys.readouterr().err


def test_opened_backend_leaves_a_given_backend_open():
    from demosift.backends import opened_backend

    given = LocalBackend(n_jobs=2)
    with opened_backend(given) as runner:
        assert runner is given
    with pytest.raises(ConfigError, match="Did you mean .ray."), opened_backend("rey"):
        pass


def _planted_samples() -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    return [rng.normal(size=(25, 2)) + (k % 3) for k in range(40)]


def test_a_ray_backend_made_from_a_name_is_shut_down(request, monkeypatch, tmp_path):
    """``backend="ray"`` starts a Ray instance for the call and shuts it down on return."""
    if not inside_private_netns():
        rerun_in_private_netns(request.node.nodeid)
        return
    import ray

    from demosift.cli import main
    from demosift.stats.ks_graph import episode_embedding, knn_pairs

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    embedding = episode_embedding(_planted_samples())
    local_pairs = knn_pairs(embedding, 4)
    assert not ray.is_initialized()
    try:
        ray_pairs = knn_pairs(embedding, 4, backend="ray", block_rows=16)
        assert not ray.is_initialized()  # the instance it started is gone
        for a, b in zip(ray_pairs, local_pairs):
            np.testing.assert_array_equal(a, b)
        # the command line: one backend for the command, closed when it ends
        demos = make_demos(16, (15, 20), n_operators=2, seed=2)
        path = demos.save(tmp_path / "demos.h5")
        args = ["--folds", "2", "--iterations", "20", "--backend", "ray"]
        with pytest.raises(SystemExit) as exit_info:
            main(["score", str(path), "-o", str(tmp_path / "scores.h5"), *args])
        assert exit_info.value.code == 0
        assert not ray.is_initialized()
    finally:
        ray.shutdown()


@pytest.mark.slow
def test_the_sparse_graph_and_the_filter_open_one_ray_backend_and_close_it(request, monkeypatch):
    """Every stage of the graph, every group of the filter: one instance, shut down at the end."""
    if not inside_private_netns():
        rerun_in_private_netns(request.node.nodeid)
        return
    import ray

    from demosift.stats.ks_graph import knn_coherence_graph

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    samples = _planted_samples()
    try:
        local_graph = knn_coherence_graph(samples, n_neighbors=4, threshold_pairs=200)
        ray_graph = knn_coherence_graph(samples, n_neighbors=4, threshold_pairs=200, backend="ray")
        assert not ray.is_initialized()
        assert ray_graph.sets == local_graph.sets
        np.testing.assert_array_equal(ray_graph.statistic, local_graph.statistic)
        demos = make_demos(16, (15, 20), n_operators=2, outlier_fraction=0.1, seed=2)
        params = dict(n_jobs=1, graph="knn", n_neighbors=3, group_by="operator")
        here = CoherenceFilter(**params).score(demos)
        there = CoherenceFilter(**params, backend="ray").score(demos)
        assert not ray.is_initialized()
        np.testing.assert_array_equal(there.scores, here.scores)
        assert there.info["candidate_sets"] == here.info["candidate_sets"]
    finally:
        ray.shutdown()


@pytest.mark.slow
def test_auto_clean_on_ray_starts_one_instance_for_every_round_and_closes_it(
    request, monkeypatch, tmp_path
):
    """``AutoClean(backend="ray")``: the local rounds' result, one Ray start, shut down after."""
    if not inside_private_netns():
        rerun_in_private_netns(request.node.nodeid)
        return
    import ray

    from demosift.clean.auto import AutoClean

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    made = make_demos(12, (15, 20), outlier_fraction=0.2, n_operators=2, seed=4)
    demos = load(made.save(tmp_path / "demos.h5"))  # Ray workers read the file
    settings = dict(n_folds=2, max_rounds=2, train_kwargs={"iterations": 20}, seed=1)
    local = AutoClean(**settings).clean(demos)
    starts = []
    real_init = ray.init
    monkeypatch.setattr(ray, "init", lambda *a, **k: starts.append(1) or real_init(*a, **k))
    try:
        on_ray = AutoClean(backend="ray", **settings).clean(demos)
        assert not ray.is_initialized()
        assert len(starts) == 1  # every round scored on the same instance
        np.testing.assert_array_equal(on_ray.demos.frame_ids, local.demos.frame_ids)
        np.testing.assert_array_equal(on_ray.demos.actions, local.demos.actions)
        assert on_ray.reports[-1].info["rounds"] == local.reports[-1].info["rounds"]
    finally:
        ray.shutdown()
