"""Image-based behaviour cloning: :class:`ConvPolicy`, the network of Chuck et al. 2017.

One convolutional layer, then two fully connected layers, with rectified linear units between
them (section IV: "the same architecture as defined in [3], [2]"), from an RGB camera image to the
two controls. The paper gives the layer types, not their sizes; the sizes here are defaults
chosen to train in reasonable time on a CPU at 64 x 64 pixels: on 60 expert demonstrations of
``demosift/PartExtraction-v0`` stride 3 matched stride 2's held-out error (0.071 vs 0.083 at 500
steps) at half the cost, and 16 filters of 8 x 8 / stride 4 or 5 of 7 x 7 / stride 3 were no
better (see :mod:`demosift.policies.config` for the training defaults).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from demosift.errors import ConfigError, DatasetError
from demosift.policies.base import EnsembleFunction, Policy, action_box

CONV_CHANNELS = 8
CONV_KERNEL_SIZE = 5
CONV_STRIDE = 3
CONV_HIDDEN_SIZE = 64


def _conv_out(size: int, kernel: int, stride: int) -> int:
    return (size - kernel) // stride + 1


def _scaled(images: torch.Tensor) -> torch.Tensor:
    """``B x H x W x 3`` uint8 -> ``B x 3 x H x W`` float32 in [-0.5, 0.5], a channels-last view.

    Scaled in place on one fresh copy: the same arithmetic as ``x * (1 / 255) - 0.5`` out of place,
    bit for bit, with one allocation instead of three (the step is memory-bound:
    ``benchmarks/bench_conv_ensemble.py --profile``; a 1,024-frame prediction batch of 96 x 96
    images is 113 MB as float32, and out-of-place arithmetic held three such copies at once).
    """
    return images.to(torch.float32, copy=True).mul_(1.0 / 255.0).sub_(0.5).permute(0, 3, 1, 2)


class ConvPolicy(Policy):
    """Conv -> ReLU -> fully connected -> ReLU -> fully connected, squashed into the action box.

    Inputs are ``H x W x 3`` uint8 images (a batch: ``B x H x W x 3``); the module scales them to
    ``[-0.5, 0.5]`` itself, so callers pass camera frames unchanged.

    Parameters
    ----------
    image_size
        Image side in pixels, or ``(height, width)``.
    action_dim
        Number of control dimensions ``d``.
    action_low, action_high
        The action box (default ``[-1, 1]`` per dimension).
    conv_channels, kernel_size, stride
        The convolutional layer (default 8 filters of 5 x 5, stride 3; no padding).
    hidden_size
        Width of the first fully connected layer (default 64).
    seed
        Seeds weight initialisation.

    References
    ----------
    Chuck et al. 2017, section IV; Laskey et al. 2016 (arXiv:1610.00850) for the architecture.
    """

    kind = "conv"
    obs_key = "image"
    # Convolution is compute- and cache-bound on CPU: training the K fold models one after
    # another measured faster than the batched ensemble (ensemble 0.72x and 0.92x of sequential
    # speed in two runs of benchmarks/bench_crossval.py; 2 joblib workers 0.55-0.71x; in
    # benchmarks/bench_conv_ensemble.py 1.10-1.13x the old step against sequential's 1.30-1.43x,
    # and vmap's grouped convolution 0.43x), unlike the small MLP, whose ensemble is 2.4-6.3x
    # faster.
    preferred_backend = "sequential"

    def __init__(
        self,
        image_size: int | Sequence[int] = 64,
        action_dim: int = 2,
        action_low: Sequence[float] | None = None,
        action_high: Sequence[float] | None = None,
        *,
        conv_channels: int = CONV_CHANNELS,
        kernel_size: int = CONV_KERNEL_SIZE,
        stride: int = CONV_STRIDE,
        hidden_size: int = CONV_HIDDEN_SIZE,
        seed: int = 0,
    ) -> None:
        if isinstance(image_size, int):
            size = [int(image_size), int(image_size)]
        else:
            size = [int(s) for s in image_size]
        if len(size) != 2 or min(size) < 1:
            raise ConfigError(f"image_size must be a side or (height, width), got {image_size!r}")
        for name, value in (
            ("conv_channels", conv_channels),
            ("kernel_size", kernel_size),
            ("stride", stride),
            ("hidden_size", hidden_size),
        ):
            if int(value) < 1:
                raise ConfigError(f"{name} must be at least 1, got {value}")
        if min(size) < int(kernel_size):
            raise ConfigError(f"images of {size} pixels are smaller than the {kernel_size} kernel")
        self.image_size = size
        self.conv_channels = int(conv_channels)
        self.kernel_size = int(kernel_size)
        self.stride = int(stride)
        self.hidden_size = int(hidden_size)
        super().__init__(action_dim, action_low, action_high, seed=seed)

    def _build(self) -> None:
        h = _conv_out(self.image_size[0], self.kernel_size, self.stride)
        w = _conv_out(self.image_size[1], self.kernel_size, self.stride)
        self.conv = nn.Conv2d(3, self.conv_channels, self.kernel_size, stride=self.stride)
        self.fc1 = nn.Linear(self.conv_channels * h * w, self.hidden_size)
        self.fc2 = nn.Linear(self.hidden_size, self.action_dim)

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        # The permuted (channels-last) layout is what the CPU convolution prefers; flattening in
        # the same order keeps the backward pass free of slow strided copies.
        x = torch.relu(self.conv(_scaled(obs))).permute(0, 2, 3, 1).flatten(1)
        x = torch.relu(self.fc1(x))
        return self.fc2(x)

    def augment(self, obs: torch.Tensor, shift: int, generator: torch.Generator) -> torch.Tensor:
        """DrQ's random shift: each image moved by up to ``shift`` pixels, edges replicated.

        Integer shifts drawn from ``generator`` (on the CPU, so CPU and GPU runs draw the same
        shifts); the result has the input's shape and dtype.
        """
        if shift <= 0:
            return obs
        b, h, w = obs.shape[:3]
        offsets = torch.randint(-shift, shift + 1, (2, b), generator=generator).to(obs.device)
        rows = (torch.arange(h, device=obs.device)[None] + offsets[0][:, None]).clamp_(0, h - 1)
        cols = (torch.arange(w, device=obs.device)[None] + offsets[1][:, None]).clamp_(0, w - 1)
        batch = torch.arange(b, device=obs.device)[:, None, None]
        return obs[batch, rows[:, :, None], cols[:, None, :]]

    def ensemble_function(self) -> EnsembleFunction:
        """:meth:`forward` for K stacked models on ``K x B x H x W x 3`` images.

        The convolution runs once per model: the grouped convolution that ``vmap`` turns it
        into measured several times slower on this CPU than K plain ones. The fully connected
        layers run as batched matrix products over the model dimension.
        """
        stride = self.stride

        def forward(
            params: Mapping[str, torch.Tensor],
            buffers: Mapping[str, torch.Tensor],
            obs: torch.Tensor,
        ) -> torch.Tensor:
            # unbind (not indexing) so the backward pass stacks the K gradients in one step.
            layers = zip(
                obs.unbind(0),
                params["conv.weight"].unbind(0),
                params["conv.bias"].unbind(0),
                params["fc1.weight"].unbind(0),
                params["fc1.bias"].unbind(0),
            )
            hidden = []
            for x, w, b, w1, b1 in layers:
                h = torch.relu(F.conv2d(_scaled(x), w, b, stride=stride))
                hidden.append(torch.relu(F.linear(h.permute(0, 2, 3, 1).flatten(1), w1, b1)))
            h = torch.stack(hidden)
            w2, b2 = params["fc2.weight"], params["fc2.bias"]
            z = torch.baddbmm(b2[:, None], h, w2.transpose(1, 2))
            return Policy.squash_stacked(z, buffers)

        return forward

    def architecture(self) -> dict[str, Any]:
        return {
            "image_size": list(self.image_size),
            "conv_channels": self.conv_channels,
            "kernel_size": self.kernel_size,
            "stride": self.stride,
            "hidden_size": self.hidden_size,
        }

    def check_observations(self, shape: tuple[int, ...], dtype: Any, *, source: Any = None) -> None:
        expected = (*self.image_size, 3)
        if shape != expected:
            raise DatasetError(
                f"ConvPolicy expects {expected[0]} x {expected[1]} x 3 images, the dataset's "
                f"'image' frames have shape {shape}",
                path=source,
                key="image",
            )
        if np.dtype(dtype) != np.uint8:
            raise DatasetError(
                f"ConvPolicy expects uint8 images (0..255), got {dtype}", path=source, key="image"
            )

    @classmethod
    def from_demos(cls, demos: Any, **kwargs: Any) -> ConvPolicy:
        """A policy sized for a dataset's ``image`` frames and action box."""
        if "image" not in demos.observations:
            raise DatasetError(
                "ConvPolicy needs an 'image' observation; the dataset has "
                f"{sorted(demos.observations) or 'none'}",
                path=demos.source,
                key="image",
            )
        shape = tuple(demos.observations["image"].shape[1:])
        if len(shape) != 3 or shape[2] != 3:
            raise DatasetError(
                f"'image' frames must be H x W x 3, got {shape}", path=demos.source, key="image"
            )
        low, high = action_box(demos)
        return cls(shape[:2], demos.action_dim, low, high, **kwargs)
