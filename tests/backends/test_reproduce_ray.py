"""``demosift reproduce chuck2017 --backend ray`` gives the local run's results (loopback only).

A tiny run locally, then the same configuration with its jobs on a Ray instance inside a
private network namespace (see ``ray_netns.py``). The Ray run starts from the local run's
simulated datasets and scores (the cache), so what it recomputes is exactly the jobs the backend
runs: treat, train and evaluate each operator. About 30 s on a quiet machine, 1-3 minutes on 2
loaded cores.
"""

from __future__ import annotations

import json
import shutil

import pytest
from ray_netns import inside_private_netns, rerun_in_private_netns

from demosift.cli import main


def _run(argv: list[str]) -> None:
    try:
        main(argv)
    except SystemExit as exc:  # typer's standalone exit on success
        assert exc.code in (0, None), exc


def _untimed(value):
    """``value`` without its timings (``*_seconds``), which differ between any two runs."""
    if isinstance(value, dict):
        return {k: _untimed(v) for k, v in value.items() if not k.endswith("seconds")}
    if isinstance(value, list):
        return [_untimed(v) for v in value]
    return value


def _results(out) -> str:
    """Every number of a report but its timings, as canonical JSON (NaN equals NaN there)."""
    results = json.loads((out / "results.json").read_text())
    kept = {key: results[key] for key in ("runs", "operators", "expert", "config")}
    return json.dumps(_untimed(kept), sort_keys=True)


def test_reproduce_chuck2017_on_ray_equals_local(request, tmp_path):
    if not inside_private_netns():
        rerun_in_private_netns(request.node.nodeid)
        return
    import ray

    common = ["reproduce", "chuck2017", "--scale", "tiny", "--jobs", "1"]
    common += ["--treatments", "baseline,lcc", "--cutoff-sweep", ""]  # scored, then trained
    _run([*common, "-o", str(tmp_path / "local")])
    cache = tmp_path / "ray-cache"
    shutil.copytree(tmp_path / "local" / "cache", cache)
    jobs = sorted(cache.rglob("job_*.json"))
    assert len(jobs) == 2  # one per (data seed, operator)
    for job in jobs:
        job.unlink()  # the Ray run recomputes every job
    for attempt in range(3):  # Ray allows its raylet 30 s to register: short on a loaded machine
        try:
            ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
            break
        except Exception:
            ray.shutdown()
            if attempt == 2:
                raise
    try:
        # joins the instance above (a command with no --ray-address would start its own)
        _run([*common, "-o", str(tmp_path / "ray"), "--cache", str(cache), "--backend", "ray"])
    finally:
        ray.shutdown()
    local, remote = _results(tmp_path / "local"), _results(tmp_path / "ray")
    assert '"training_error"' in local and '"successes"' in local
    assert remote == local
    assert len(sorted(cache.rglob("job_*.json"))) == 2


def test_reproduce_rejects_a_ray_address_without_ray(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(
            [
                "reproduce",
                "chuck2017",
                "--scale",
                "tiny",
                "-o",
                str(tmp_path),
                "--ray-address",
                "auto",
            ]
        )
    assert exit_info.value.code == 2
    assert "--ray-address needs --backend ray" in capsys.readouterr().err
