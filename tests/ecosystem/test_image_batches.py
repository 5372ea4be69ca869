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
