"""Many independent policies trained as one batched model (a leading "model" dimension).

The K fold models of cross-validation share an architecture and differ only in weights, input
statistics and minibatches. :func:`fit_ensemble` stacks their parameters
(``torch.func.stack_module_state``) and runs every layer for all models at once
(:meth:`Policy.ensemble_function`: ``torch.func.vmap`` by default, batched matrix products;
:class:`~demosift.policies.ConvPolicy` keeps one plain convolution per model, which is faster on
CPU than the grouped convolution vmap would make), so one step costs one round of Python,
operator dispatch and optimiser work instead of K. Adam works elementwise,
so one Adam over the stacked tensors is exactly K independent Adams, and the sum of per-model
losses gives each model only its own gradient: the models are the ones sequential training
gives, up to floating-point rounding.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch.func import stack_module_state

from demosift.errors import ConfigError
from demosift.policies.base import Policy
from demosift.policies.config import TrainConfig
from demosift.policies.runtime import gather_rows


def fit_ensemble(
    policies: Sequence[Policy],
    x: torch.Tensor,
    y: torch.Tensor,
    schedules: Sequence[torch.Tensor],
    config: TrainConfig,
    tick: Callable[[int], None] | None = None,
    generators: Sequence[torch.Generator] | None = None,
) -> list[np.ndarray]:
    """Train ``policies`` (in place) together; ``schedules[k]`` holds model k's minibatch rows.

    Every schedule must be ``(iterations, b)`` with the same ``b``; ``generators[k]`` draws
    model k's augmentation (``config.random_shift``), as in sequential training. Returns each
    model's loss curve.
    """
    kinds = {type(p) for p in policies}
    if len(kinds) > 1 or len({repr({**p.config, "seed": 0}) for p in policies}) > 1:
        raise ConfigError("an ensemble needs policies of one class and architecture")
    stacked = torch.stack(list(schedules), dim=1)  # iterations x K x b
    iterations = stacked.shape[0]
    params, buffers = stack_module_state(list(policies))
    batched = policies[0].ensemble_function()
    optimizer = torch.optim.Adam(
        list(params.values()), lr=config.lr, weight_decay=config.weight_decay, fused=True
    )
    curves = torch.empty(iterations, len(policies), device=x.device)
    every = max(1, iterations // 100)
    for i in range(iterations):
        rows = stacked[i]
        obs = gather_rows(x, rows)
        if config.random_shift and generators is not None:
            obs = torch.stack(
                [
                    policies[0].augment(o, config.random_shift, g)
                    for o, g in zip(obs.unbind(0), generators)
                ]
            )
        pred = batched(params, buffers, obs)
        per_model = (pred - gather_rows(y, rows)).square().sum(dim=-1).mean(dim=-1)
        optimizer.zero_grad(set_to_none=True)
        per_model.sum().backward()
        optimizer.step()
        curves[i] = per_model.detach()
        if tick is not None and ((i + 1) % every == 0 or i + 1 == iterations):
            tick(i + 1)
    with torch.no_grad():
        for k, policy in enumerate(policies):
            for name, param in policy.named_parameters():
                param.copy_(params[name][k])
    curves = curves.cpu()
    return [curves[:, k].numpy().copy() for k in range(len(policies))]
