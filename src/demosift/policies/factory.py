"""Build a policy by name for a dataset: :func:`build_policy` and the policy registry."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from demosift.errors import ConfigError, did_you_mean
from demosift.policies.base import Policy
from demosift.policies.conv import ConvPolicy
from demosift.policies.mlp import MLPPolicy

#: Registry name -> policy class (the ``kind`` written in saved configs).
POLICY_KINDS: dict[str, type[Policy]] = {"mlp": MLPPolicy, "conv": ConvPolicy}

PolicyFactory = Callable[[Any], Policy]


def policy_class(kind: str) -> type[Policy]:
    """The policy class registered under ``kind`` (``"mlp"``, ``"conv"``)."""
    if kind not in POLICY_KINDS:
        raise ConfigError(
            f"unknown policy {kind!r}; expected one of {sorted(POLICY_KINDS)}."
            + did_you_mean(kind, POLICY_KINDS)
        )
    return POLICY_KINDS[kind]


def resolve_kind(kind: str, demos: Any) -> str:
    """``"auto"`` -> ``"conv"`` when the dataset has ``image`` frames, else ``"mlp"``."""
    if kind != "auto":
        policy_class(kind)
        return kind
    return "conv" if "image" in demos.observations else "mlp"


def build_policy(kind: str, demos: Any, **kwargs: Any) -> Policy:
    """A fresh policy of ``kind`` sized for ``demos`` (observation shape, action box).

    Parameters
    ----------
    kind
        ``"mlp"`` (reads ``state``), ``"conv"`` (reads ``image``) or ``"auto"`` (``conv`` when
        the dataset has images, the paper's choice; else ``mlp``).
    demos
        The dataset the policy will be trained on.
    **kwargs
        Passed to the policy class (``seed``, ``hidden_sizes``, ``conv_channels``...).
    """
    return policy_class(resolve_kind(kind, demos)).from_demos(demos, **kwargs)


def as_factory(make_policy: str | PolicyFactory) -> PolicyFactory:
    """A ``demos -> Policy`` callable from a policy name or a callable."""
    if isinstance(make_policy, str):
        kind = make_policy
        return lambda demos: build_policy(kind, demos)
    if not callable(make_policy):
        raise ConfigError(
            f"make_policy must be 'mlp', 'conv', 'auto' or a callable demos -> Policy, "
            f"got {make_policy!r}"
        )
    return make_policy
