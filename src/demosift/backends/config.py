"""Where a command's heavy work runs, as configurations.

:class:`ClusterConfig` (``--backend``, ``--ray-address``): which machines run the tasks;
``demosift reproduce chuck2017`` takes it. :class:`ExecutionConfig` adds ``--device`` (where fold
models train and predict); the ``score`` and ``clean`` commands take it. The library takes the
same values as ``backend=`` / ``device=`` arguments.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from demosift.backends.base import BACKEND_NAMES, Backend, get_backend
from demosift.config import Config, option
from demosift.errors import ConfigError, did_you_mean

DEVICES = ("cpu", "cuda", "auto")


@dataclass(frozen=True)
class ClusterConfig(Config):
    """Which machines run the tasks: this one (joblib) or a Ray cluster."""

    backend: str = field(
        default="local",
        metadata=option(
            "--backend",
            help="local (this machine) or ray (a Ray cluster; pip install 'demosift\\[ray]').",
        ),
    )
    ray_address: str | None = field(
        default=None,
        metadata=option(
            "--ray-address",
            help="With --backend ray: auto (the cluster `ray start` made here) or HOST:PORT of "
            "the head node; default RAY_ADDRESS, else a new Ray instance on this machine.",
            type=str | None,
        ),
    )

    def __post_init__(self) -> None:
        if self.backend not in BACKEND_NAMES:
            raise ConfigError(
                f"--backend must be one of {', '.join(BACKEND_NAMES)}, got {self.backend!r}."
                + did_you_mean(str(self.backend), BACKEND_NAMES)
            )
        if self.ray_address is not None and self.backend != "ray":
            raise ConfigError("--ray-address needs --backend ray")

    def make_backend(self) -> Backend:
        """The backend (a :class:`~demosift.backends.RayBackend` connects on first use)."""
        if self.backend == "ray":
            return get_backend("ray", address=self.ray_address)
        return get_backend("local")


@dataclass(frozen=True)
class ExecutionConfig(ClusterConfig):
    """Where fold training, prediction and the KS tests run."""

    device: str = field(
        default="cpu",
        metadata=option("--device", help="Where fold models train and predict: cpu, cuda or auto."),
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.device not in DEVICES and not str(self.device).startswith("cuda:"):
            raise ConfigError(
                f"--device must be cpu, cuda, cuda:N or auto, got {self.device!r}."
                + did_you_mean(str(self.device), DEVICES)
            )

    def make_backend(self) -> Backend:
        """The backend (a :class:`~demosift.backends.RayBackend` connects on first use)."""
        if self.backend == "ray":
            gpus = 1 if str(self.device).startswith("cuda") else 0
            return get_backend("ray", address=self.ray_address, num_gpus=gpus)
        return get_backend("local")

    def method_arguments(self) -> dict[str, Any]:
        """``backend`` and ``device`` for LowConfidenceCorrection."""
        return {"backend": self.make_backend(), "device": self.device}
