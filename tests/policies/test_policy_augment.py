"""DrQ random-shift augmentation of image policies: shifts, seeding, ensemble == sequential."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from demosift.data.synthetic import make_demos
from demosift.errors import ConfigError
from demosift.policies import ConvPolicy, TrainConfig, cross_val_predict
from demosift.policies.training import augmentation_generator


def test_random_shift_moves_images_by_at_most_shift_pixels():
    policy = ConvPolicy(16, 2)
    img = torch.zeros(50, 16, 16, 3, dtype=torch.uint8)
    img[:, 8, 8] = 255  # one bright pixel in the middle
    out = policy.augment(img, 3, augmentation_generator(0))
    assert out.shape == img.shape and out.dtype == torch.uint8
    where = [np.argwhere(o[..., 0].numpy() == 255)[0] for o in out]
    offsets = np.array(where) - 8
    assert np.abs(offsets).max() <= 3 and len({tuple(o) for o in offsets}) > 5
    again = policy.augment(img, 3, augmentation_generator(0))
    assert torch.equal(out, again)
    assert torch.equal(policy.augment(img, 0, augmentation_generator(0)), img)


def test_random_shift_is_validated():
    with pytest.raises(ConfigError, match="random_shift"):
        TrainConfig(random_shift=-1)


def test_augmented_ensemble_equals_augmented_sequential():
    demos = make_demos(12, 12, image_size=16, seed=1)
    kwargs = dict(
        n_folds=3, seed=0, holdout_test_fold=False,
        train_kwargs={"iterations": 20, "batch_size": 8, "random_shift": 2},
    )  # fmt: skip
    torch.set_num_threads(1)
    seq = cross_val_predict(demos, "conv", training="sequential", **kwargs)
    ens = cross_val_predict(demos, "conv", training="ensemble", **kwargs)
    plain = cross_val_predict(
        demos,
        "conv",
        training="sequential",
        **{**kwargs, "train_kwargs": {"iterations": 20, "batch_size": 8}},
    )
    np.testing.assert_allclose(ens.heldout_predictions, seq.heldout_predictions, atol=1e-4)
    assert not np.allclose(plain.heldout_predictions, seq.heldout_predictions, atol=1e-4)
