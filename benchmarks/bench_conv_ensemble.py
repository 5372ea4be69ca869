"""Can the K conv fold models train faster batched than one after another? (CPU)

Run: ``python benchmarks/bench_conv_ensemble.py [--steps 15] [--repeats 2]`` (about 1-2 minutes).

The same K = 11 ``ConvPolicy`` models (64 x 64 images, batch 64, Adam 3e-3, 1 torch thread),
each with its own minibatches, ``--steps`` steps, interleaved ``--repeats`` times; printed per
variant: sequential time / its time (> 1 = faster than one after another) and the largest
difference of its first forward pass from the per-model loop's (all compute the same function):

- ``loop``: :meth:`ConvPolicy.ensemble_function` (stacked parameters; one plain convolution per
  model, the fully connected layers as batched matrix products): what ``training="ensemble"``
  runs;
- ``unfold``: im2col (``F.unfold``) + one batched matrix product for all K convolutions;
- ``grouped``: one grouped convolution (``groups=K``), what ``torch.func.vmap`` over
  ``functional_call`` turns ``conv2d`` into.

Measured 2026-12-15 00:14 UTC (torch 2.13 CPU, 2 shared cores, load average 14-16 from 7 other
engineers' work): loop x1.23 / x0.81, unfold x0.27 / x0.23, grouped x0.52 / x0.36 (two rounds);
all within 5e-8 of the loop. A profile of one model's step: convolution forward 16%, its
backward 9%, the fully connected layers 15%, image scaling and gathering ~25%: the step is
compute- and memory-bound per model, and no batching of *different* minibatches removes work,
so on a CPU the batched ensemble stays near 1x (the issue's >= 2x target is not reached here).
On a GPU (``device="cuda"``) one launch per layer for all K models is where batching should
pay; untested (no GPU in this session).
"""

from __future__ import annotations

import argparse
import time

import torch
import torch.nn.functional as F

from demosift.policies.base import Policy
from demosift.policies.conv import ConvPolicy


def unfold_forward(params, buffers, obs, kernel=5, stride=3, channels=8):
    k, b = obs.shape[:2]
    x = obs.reshape(k * b, *obs.shape[2:]).to(torch.float32).mul(1 / 255).sub(0.5)
    cols = F.unfold(x.permute(0, 3, 1, 2), kernel, stride=stride)  # (K B) x 75 x L
    n_cols, length = cols.shape[1:]
    cols = cols.reshape(k, b, n_cols, length).permute(0, 1, 3, 2).reshape(k, b * length, n_cols)
    w = params["conv.weight"].reshape(k, channels, n_cols)
    h = torch.relu(torch.baddbmm(params["conv.bias"][:, None], cols, w.transpose(1, 2)))
    h = h.reshape(k, b, length * channels)
    h = torch.relu(
        torch.baddbmm(params["fc1.bias"][:, None], h, params["fc1.weight"].transpose(1, 2))
    )
    z = torch.baddbmm(params["fc2.bias"][:, None], h, params["fc2.weight"].transpose(1, 2))
    return Policy.squash_stacked(z, buffers)


def grouped_forward(params, buffers, obs, stride=3, channels=8):
    k, b, hh, ww = obs.shape[:4]
    x = obs.to(torch.float32).mul(1 / 255).sub(0.5).permute(1, 0, 4, 2, 3).reshape(b, k * 3, hh, ww)
    w = params["conv.weight"].reshape(k * channels, *params["conv.weight"].shape[2:])
    h = torch.relu(F.conv2d(x, w, params["conv.bias"].reshape(-1), stride=stride, groups=k))
    oh, ow = h.shape[-2:]
    h = h.reshape(b, k, channels, oh, ow).permute(1, 0, 3, 4, 2).reshape(k, b, -1)
    h = torch.relu(
        torch.baddbmm(params["fc1.bias"][:, None], h, params["fc1.weight"].transpose(1, 2))
    )
    z = torch.baddbmm(params["fc2.bias"][:, None], h, params["fc2.weight"].transpose(1, 2))
    return Policy.squash_stacked(z, buffers)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", type=int, default=11)
    parser.add_argument("--steps", type=int, default=15)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(1)
    k, b, steps = args.models, 64, args.steps
    gen = torch.Generator().manual_seed(0)
    images = torch.randint(0, 256, (4000, 64, 64, 3), dtype=torch.uint8, generator=gen)
    y = torch.rand(4000, 2, generator=gen) * 2 - 1
    rows = torch.randint(0, 4000, (steps, k, b), generator=gen)

    def sequential() -> float:
        models = [ConvPolicy(64, 2, seed=s) for s in range(k)]
        opts = [torch.optim.Adam(m.parameters(), lr=3e-3, fused=True) for m in models]
        start = time.perf_counter()
        for i in range(steps):
            for m, opt, r in zip(models, opts, rows[i]):
                loss = (m(images[r]) - y[r]).square().sum(-1).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
        return time.perf_counter() - start

    def batched(kind: str) -> tuple[float, float]:
        from torch.func import stack_module_state

        models = [ConvPolicy(64, 2, seed=s) for s in range(k)]
        params, buffers = stack_module_state(models)
        opt = torch.optim.Adam(list(params.values()), lr=3e-3, fused=True)
        loop = models[0].ensemble_function()
        fn = {"loop": loop, "unfold": unfold_forward, "grouped": grouped_forward}[kind]
        with torch.no_grad():
            err = float(
                (fn(params, buffers, images[rows[0]]) - loop(params, buffers, images[rows[0]]))
                .abs()
                .max()
            )
        start = time.perf_counter()
        for i in range(steps):
            r = rows[i]
            loss = (fn(params, buffers, images[r]) - y[r]).square().sum(-1).mean(-1).sum()
            opt.zero_grad()
            loss.backward()
            opt.step()
        return time.perf_counter() - start, err

    print(f"{k} conv models x {steps} steps of 64 frames, 1 thread; ratio = sequential / variant")
    for rep in range(args.repeats):
        seq = sequential()
        parts = [f"round {rep + 1}: sequential {seq:.2f} s"]
        for kind in ("loop", "unfold", "grouped"):
            seconds, err = batched(kind)
            parts.append(f"{kind} x{seq / seconds:.2f} (max diff {err:.1e})")
        print("  " + ", ".join(parts), flush=True)


if __name__ == "__main__":
    main()
