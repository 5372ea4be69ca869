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


def test_default_shift_is_the_policys_own():
    """random_shift=None: conv shifts by the image side / 16, a state policy never shifts."""
    from demosift.policies import MLPPolicy

    cfg = TrainConfig()
    assert cfg.random_shift is None
    assert cfg.shift_for(ConvPolicy(64, 2)) == 4
    assert cfg.shift_for(ConvPolicy(16, 2)) == 1
    assert cfg.shift_for(ConvPolicy((32, 84), 2)) == 2
    assert cfg.shift_for(MLPPolicy(5, 2)) == 0
    assert TrainConfig(random_shift=0).shift_for(ConvPolicy(64, 2)) == 0


def test_conv_trains_with_its_default_shift_unless_told_otherwise():
    demos = make_demos(4, 10, image_size=16, seed=2)
    kwargs = dict(n_folds=2, seed=0, holdout_test_fold=False, training="sequential")
    torch.set_num_threads(1)

    def run(**train):
        cv = cross_val_predict(demos, "conv", train_kwargs={"iterations": 15, **train}, **kwargs)
        return cv.heldout_predictions

    default = run()
    np.testing.assert_array_equal(default, run(random_shift=1))  # 16 px -> 1 pixel
    assert not np.allclose(default, run(random_shift=0), atol=1e-5)
