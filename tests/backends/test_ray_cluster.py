"""A real two-node Ray cluster on this machine: scoring and filtering across both nodes, and a
node killed mid-run (its raylet and workers, SIGKILL): the run completes by task retries and
gives the undisturbed numbers. The test starts the nodes with ``ray start`` inside a private
network namespace and tears them down itself (it never calls ``ray stop``, which would stop
every Ray process of the user on the machine).

Slow (about 1-2 minutes on 2 shared cores): ``pytest -m slow tests/backends``.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from ray_netns import SRC, inside_private_netns, rerun_in_private_netns

from demosift.clean.coherence import CoherenceFilter
from demosift.data.io import load
from demosift.data.synthetic import make_demos
from demosift.policies import cross_val_predict

PORT = 6391  # private to the test's network namespace


def _ray_start(*args: str, temp_dir: str | None = None) -> subprocess.Popen:
    ray_cli = str(Path(sys.executable).parent / "ray")
    cmd = [ray_cli, "start", "--block", "--node-ip-address=127.0.0.1", "--num-cpus=1"]
    cmd += ["--object-store-memory=100000000", "--disable-usage-stats", *args]
    if temp_dir:
        cmd.append(f"--temp-dir={temp_dir}")
    env = {**os.environ, "PYTHONPATH": SRC, "RAY_USAGE_STATS_ENABLED": "0"}
    # a session of its own: killing its process group kills the node's raylet and workers
    return subprocess.Popen(
        cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )


def _kill(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=30)


def _alive_nodes(ray) -> list[dict]:
    return [n for n in ray.nodes() if n["Alive"]]


@pytest.mark.slow
def test_two_node_cluster_survives_a_killed_node(request, tmp_path):
    if not inside_private_netns():
        rerun_in_private_netns(request.node.nodeid, timeout=900)
        return
    import ray

    from demosift.backends import RayBackend

    torch.set_num_threads(1)
    path = make_demos(45, (20, 30), n_operators=3, outlier_fraction=0.1, seed=7).save(
        tmp_path / "demos.h5"
    )
    demos = load(path)
    kwargs = dict(
        n_folds=3, seed=2, groups="operator", train_kwargs={"iterations": 400}, max_ensemble=1
    )
    undisturbed = cross_val_predict(demos, "mlp", **kwargs)  # = any backend's (tested)
    local_cbf = CoherenceFilter(n_jobs=1).score(demos)

    temp_dir = tempfile.mkdtemp(prefix="dsray", dir="/tmp")  # short: Ray's socket paths
    head = _ray_start("--head", f"--port={PORT}", "--include-dashboard=false", temp_dir=temp_dir)
    worker = None
    try:
        worker = _ray_start(f"--address=127.0.0.1:{PORT}")
        ray.init(address=f"127.0.0.1:{PORT}", log_to_driver=False, configure_logging=False)
        deadline = time.monotonic() + 120
        while len(_alive_nodes(ray)) < 2:
            assert time.monotonic() < deadline, "the second node never joined"
            time.sleep(0.5)
        head_id = ray.get_runtime_context().get_node_id()
        backend = RayBackend(address=f"127.0.0.1:{PORT}", max_retries=3)

        # filtering across both nodes: row blocks of all pairs, small enough to spread
        cbf = CoherenceFilter(n_jobs=1, backend=backend).score(demos)
        np.testing.assert_array_equal(cbf.arrays["ks_statistic"], local_cbf.arrays["ks_statistic"])
        assert cbf.info["candidate_sets"] == local_cbf.info["candidate_sets"]

        # scoring: 9 one-model tasks on 2 one-CPU nodes; when the first finishes, the other
        # node is running one, and that node is killed
        killed = []

        def kill_the_other_node(done: int, total: int) -> None:
            if not killed:
                killed.append((done, total))
                _kill(worker)

        disturbed = cross_val_predict(
            demos, "mlp", backend=backend, progress=kill_the_other_node, **kwargs
        )
        assert killed and killed[0][0] < killed[0][1], "the node was not killed mid-run"
        alive = _alive_nodes(ray)
        deadline = time.monotonic() + 60
        while len(alive) > 1 and time.monotonic() < deadline:
            time.sleep(0.5)
            alive = _alive_nodes(ray)
        assert [n["NodeID"] for n in alive] == [head_id]
        np.testing.assert_array_equal(
            disturbed.heldout_predictions, undisturbed.heldout_predictions
        )
        np.testing.assert_array_equal(disturbed.train_errors, undisturbed.train_errors)
        np.testing.assert_array_equal(disturbed.loss_curves, undisturbed.loss_curves)

        # the command line on the same cluster (its own driver process): the same scores
        from demosift.clean import IssueReport

        ray.shutdown()
        cli = [sys.executable, "-m", "demosift"]
        common = ["--folds", "3", "--iterations", "50", "--seed", "1"]
        address = ["--backend", "ray", "--ray-address", f"127.0.0.1:{PORT}"]
        env = {**os.environ, "PYTHONPATH": SRC}
        for where, extra in (("local", []), ("ray", address)):
            out = tmp_path / f"scores_{where}.h5"
            done = subprocess.run(
                [*cli, "score", str(path), "-o", str(out), *common, *extra],
                env=env, capture_output=True, text=True, timeout=600,
            )  # fmt: skip
            assert done.returncode == 0, done.stdout + done.stderr
        local_scores = IssueReport.load(tmp_path / "scores_local.h5")
        ray_scores = IssueReport.load(tmp_path / "scores_ray.h5")
        np.testing.assert_array_equal(ray_scores.scores, local_scores.scores)
        done = subprocess.run(
            [*cli, "clean", str(path), "-o", str(tmp_path / "kept.h5"), "--cbf", *address],
            env=env, capture_output=True, text=True, timeout=600,
        )  # fmt: skip
        assert done.returncode == 0, done.stdout + done.stderr
        kept = load(tmp_path / "kept.h5")
        assert kept.n_episodes == len(local_cbf.info["kept_episodes"])
    finally:
        if ray.is_initialized():
            ray.shutdown()
        if worker is not None:
            _kill(worker)
        _kill(head)
        shutil.rmtree(temp_dir, ignore_errors=True)
