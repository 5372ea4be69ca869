"""The conv training step's faster input path computes what the plain one did, bit for bit.

``benchmarks/bench_conv_ensemble.py`` measures the variants; here: ``gather_rows`` is
``x[rows]``, the in-place scaling is ``x / 255 - 0.5``, and the models that sequential and
ensemble training give equal the ones the step as it was gives.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from demosift.policies.config import TrainConfig
from demosift.policies.conv import ConvPolicy, _scaled
from demosift.policies.ensemble import fit_ensemble
from demosift.policies.runtime import gather_rows
from demosift.policies.training import _fit_one, batch_schedule


def _images(n: int = 200, size: int = 16) -> torch.Tensor:
    gen = torch.Generator().manual_seed(3)
    return torch.randint(0, 256, (n, size, size, 3), dtype=torch.uint8, generator=gen)


def test_gather_rows_is_advanced_indexing():
    images = _images()
    floats = torch.randn(200, 5)
    gen = torch.Generator().manual_seed(0)
    for shape in [(7,), (3, 4), (2, 3, 5), (0,)]:
        rows = torch.randint(0, 200, shape, generator=gen)
        for x in (images, floats):
            got = gather_rows(x, rows)
            assert got.shape == x[rows].shape
            assert torch.equal(got, x[rows])


def test_scaling_in_place_is_bitwise_the_plain_formula_and_leaves_its_input():
    images = _images()
    plain = images.to(torch.float32).mul(1.0 / 255.0).sub(0.5).permute(0, 3, 1, 2)
    assert torch.equal(_scaled(images), plain)
    floats = images.to(torch.float32)
    before = floats.clone()
    _scaled(floats)  # a float input is copied, never scaled in place
    assert torch.equal(floats, before)


def _train_before(model: ConvPolicy, x, y, schedule, lr=3e-3):
    """The training step as it was before the faster input path."""
    opt = torch.optim.Adam(model.parameters(), lr=lr, fused=True)
    for rows in schedule:
        obs = x[rows].to(torch.float32).mul(1.0 / 255.0).sub(0.5).permute(0, 3, 1, 2)
        h = torch.relu(model.conv(obs)).permute(0, 2, 3, 1).flatten(1)
        z = model.fc2(torch.relu(model.fc1(h)))
        pred = model._action_centre + model._action_half_range * torch.tanh(z)
        loss = (pred - y[rows]).square().sum(-1).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()


def test_sequential_and_ensemble_train_the_models_the_old_step_trained():
    torch.set_num_threads(1)
    x = _images()
    y = torch.rand(200, 2, generator=torch.Generator().manual_seed(1)) * 2 - 1
    config = TrainConfig(iterations=6, batch_size=16)
    schedules = [torch.from_numpy(batch_schedule(200, 6, 16, seed)) for seed in range(3)]
    before = [ConvPolicy(16, 2, seed=s) for s in range(3)]
    for model, schedule in zip(before, schedules):
        _train_before(model, x, y, schedule)
    sequential = [ConvPolicy(16, 2, seed=s) for s in range(3)]
    for model, schedule in zip(sequential, schedules):
        _fit_one(model, x, y, schedule, config, lambda i: None)
    ensemble = [ConvPolicy(16, 2, seed=s) for s in range(3)]
    fit_ensemble(ensemble, x, y, schedules, config)
    for old, seq, ens in zip(before, sequential, ensemble):
        for p_old, p_seq, p_ens in zip(old.parameters(), seq.parameters(), ens.parameters()):
            assert torch.equal(p_old, p_seq)  # the same operations on the same values
            assert torch.allclose(p_old, p_ens, rtol=0, atol=1e-6)
        assert not torch.equal(old.conv.weight, ConvPolicy(16, 2, seed=old.seed).conv.weight)
    # and the step computes the convolution it claims to
    obs = _scaled(x[:4])
    direct = F.conv2d(obs.contiguous(), before[0].conv.weight, before[0].conv.bias, stride=3)
    assert torch.allclose(before[0].conv(obs), direct, atol=1e-6)
