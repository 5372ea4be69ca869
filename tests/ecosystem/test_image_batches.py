"""Image frames through the policies: bounded prediction batches, inputs left unchanged."""

from __future__ import annotations

import numpy as np
import torch

from demosift.policies.conv import ConvPolicy, _scaled
from demosift.policies.training import EVAL_BATCH_BYTES, eval_batch_rows, predict_rows


def test_prediction_batches_of_images_are_bounded_by_bytes():
    assert eval_batch_rows(1024, (96, 96, 3)) == EVAL_BATCH_BYTES // (4 * 96 * 96 * 3)
    assert eval_batch_rows(1024, (96, 96, 3)) * 4 * 96 * 96 * 3 <= EVAL_BATCH_BYTES
    assert eval_batch_rows(1024, (10,)) == 1024  # state frames: the configured batch
    assert eval_batch_rows(1024, (4096, 4096, 3)) == 1  # never zero


def test_bounded_batches_predict_what_one_batch_does():
    rng = np.random.default_rng(0)
    x = torch.from_numpy(rng.integers(0, 256, (700, 96, 96, 3), dtype=np.uint8))
    policy = ConvPolicy(96, 2, seed=1)
    rows = np.arange(0, 700, 2)
    with torch.no_grad():
        whole = policy.eval()(x[torch.from_numpy(rows)])
    batched = predict_rows(policy, x, rows, batch_size=1024)  # 303-frame batches here
    assert torch.allclose(batched, whole, atol=1e-6)


def test_scaling_never_writes_into_its_input():
    images = torch.full((2, 8, 8, 3), 255.0)
    out = _scaled(images)
    assert torch.equal(images, torch.full((2, 8, 8, 3), 255.0))
    assert float(out.max()) == 0.5 and out.shape == (2, 3, 8, 8)


def test_the_eval_batch_size_changes_predictions_by_rounding_only():
    """What TrainConfig.eval_batch_size's docstring says: within float32 rounding, not bits."""
    from demosift.policies.mlp import MLPPolicy

    x = torch.from_numpy(np.random.default_rng(0).normal(size=(3000, 10)).astype(np.float32))
    policy, rows = MLPPolicy(10, 3, seed=0), np.arange(3000)
    large = predict_rows(policy, x, rows, 1024)
    assert torch.equal(large, predict_rows(policy, x, rows, 1024))  # deterministic
    small = predict_rows(policy, x, rows, 7)
    assert torch.allclose(small, large, rtol=0, atol=1e-6)
