"""Run a Ray test inside a private network namespace (loopback only), re-executing pytest there.

Ray probes a public address to find its own IP; inside ``unshare -n`` with only ``lo`` up it
binds to 127.0.0.1 and no test traffic leaves the machine. The outer test re-runs itself in
such a namespace and passes when the inner run passes; it skips, with the reason, where
``unshare -n`` is not permitted (an unprivileged container).
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

INSIDE = "DEMOSIFT_TEST_NETNS"
SRC = str(Path(__file__).resolve().parents[2] / "src")


def inside_private_netns() -> bool:
    """True in the inner run (the namespace was made by :func:`rerun_in_private_netns`)."""
    return os.environ.get(INSIDE) == "1"


def rerun_in_private_netns(nodeid: str, timeout: float = 600) -> None:
    """Run test ``nodeid`` again inside ``unshare -n``; fail with its output if it fails."""
    pytest.importorskip("ray")
    probe = subprocess.run(["unshare", "-n", "true"], capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip(
            "Ray tests run only inside a private network namespace and `unshare -n` is not "
            f"permitted here ({probe.stderr.strip() or probe.returncode})"
        )
    root = Path(__file__).resolve().parents[2]
    inner = " ".join(
        [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "-m", "''"]
        + [shlex.quote(nodeid)]
    )
    env = {**os.environ, INSIDE: "1"}
    env["PYTHONPATH"] = os.pathsep.join([SRC, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    result = subprocess.run(
        ["unshare", "-n", "bash", "-c", f"ip link set lo up && exec {inner}"],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    if result.returncode != 0:
        pytest.fail(
            f"inner run in a private network namespace failed ({result.returncode}):\n"
            + result.stdout[-6000:]
            + result.stderr[-3000:]
        )


def init_local_ray(attempts: int = 3, **kwargs) -> None:
    """``ray.init(num_cpus=2, ...)`` of a fresh local instance, tried ``attempts`` times.

    Ray allows its raylet 30 s to register, which is short on a loaded machine.
    """
    import ray

    options = dict(num_cpus=2, include_dashboard=False, log_to_driver=False)
    options.update(kwargs)
    for attempt in range(attempts):
        try:
            ray.init(**options)
            return
        except Exception:
            ray.shutdown()
            if attempt == attempts - 1:
                raise
