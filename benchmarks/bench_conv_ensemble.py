"""Can the K conv fold models train faster batched than one after another? (CPU)

Run: ``python benchmarks/bench_conv_ensemble.py [--steps 10] [--repeats 2] [--profile]
[--compile]`` (2-4 minutes; ``--compile`` adds torch.compile's warm-up, minutes under load).

Paper scale: K = 11 :class:`ConvPolicy` models (64 x 64 x 3 uint8 images, 8 filters of 5 x 5
stride 3, 64 hidden units), minibatches of 64 rows, Adam 3e-3, 1 torch thread, each model its own
minibatch schedule (``batch_schedule``, as cross-validation draws them) over 4,000 images.

``--profile`` first takes one model's step apart: this CPU's single-thread sgemm rate (the
peak a dense kernel reaches), the step's CPU time at batch 64 and at batch 1 (what remains at
batch 1 is Python, operator dispatch, autograd and Adam: nothing to compute), torch.profiler's
self time by kind of operator, and the FLOP/s achieved by the whole step and by the convolution.

Then each variant trains the same K models for ``--steps`` steps, in rounds (variants
interleaved, ``--repeats`` rounds), and prints per variant its CPU time and wall time as ratios
``before / variant`` (> 1 = faster), median over rounds, and the largest parameter difference of
its trained models from ``before``'s (every variant trains the same models; the library's own
paths are tested for it in ``tests/policies/test_policy_conv_speed.py``):

- ``before``: the training step as it was (``x[rows]`` advanced indexing, ``x / 255 - 0.5`` in
  three allocations);
- ``sequential``: the library's ``training="sequential"`` (``_fit_one``) now: ``index_select``
  gathers and in-place scaling (bit-identical to ``before``);
- ``ensemble``: the library's ``training="ensemble"`` (``fit_ensemble``: stacked parameters,
  one plain convolution per model, fully connected layers as batched matrix products);
- ``vmap``: ``torch.func.vmap`` over ``functional_call`` with ``stack_module_state`` (the torch
  "model ensembling" recipe), which turns the K convolutions into one grouped convolution;
- ``nchw``: sequential with the image copied to contiguous NCHW before the convolution (today's
  input is already a channels-last view; this is the other memory format);
- ``foreach-adam``: sequential with ``foreach=True`` Adam instead of ``fused=True``;
- ``2-threads``: sequential with 2 intra-op threads;
- ``2-processes``: the K models split over 2 worker processes of one thread each (what
  ``n_jobs=2`` / 2 Ray workers do); its CPU time is the workers' own;
- ``compile`` (with ``--compile``): sequential with the forward pass ``torch.compile``-d
  (inductor, C++ through gcc; compiled once, shared by the K models; warm-up timed apart).

CPU-time ratios are robust to other processes on a shared machine (one thread: CPU time is the
work done); wall ratios are what a user sees and are the only meaningful ones for the 2-thread
and 2-process variants.

Measured: see benchmarks/README.md (bench_conv_ensemble.py).
"""

from __future__ import annotations

import argparse
import multiprocessing
import statistics
import time
from collections.abc import Callable

import torch
import torch.nn.functional as F

from demosift.policies.base import Policy
from demosift.policies.config import TrainConfig
from demosift.policies.conv import ConvPolicy
from demosift.policies.ensemble import fit_ensemble
from demosift.policies.training import _fit_one, batch_schedule

K, BATCH, N_IMAGES = 11, 64, 4000


class VmapConvPolicy(ConvPolicy):
    """ConvPolicy whose ensemble is ``vmap(functional_call)`` (the base class's default)."""

    ensemble_function = Policy.ensemble_function


def data(steps: int) -> tuple[torch.Tensor, torch.Tensor, list[torch.Tensor]]:
    gen = torch.Generator().manual_seed(0)
    images = torch.randint(0, 256, (N_IMAGES, 64, 64, 3), dtype=torch.uint8, generator=gen)
    y = torch.rand(N_IMAGES, 2, generator=gen) * 2 - 1
    schedules = [
        torch.from_numpy(batch_schedule(N_IMAGES, steps, BATCH, seed)) for seed in range(K)
    ]
    return images, y, schedules


def models(cls: type[ConvPolicy] = ConvPolicy, ks: range = range(K)) -> list[ConvPolicy]:
    return [cls(64, 2, seed=s) for s in ks]


def flat_params(ms: list[ConvPolicy]) -> list[torch.Tensor]:
    return [torch.cat([p.detach().reshape(-1) for p in m.parameters()]) for m in ms]


def forward_before(m: ConvPolicy, obs: torch.Tensor, nchw: bool = False) -> torch.Tensor:
    """ConvPolicy.forward with the scaling as it was (three allocations)."""
    x = obs.to(torch.float32).mul(1.0 / 255.0).sub(0.5).permute(0, 3, 1, 2)
    if nchw:
        x = x.contiguous()
    h = torch.relu(m.conv(x)).permute(0, 2, 3, 1).flatten(1)
    z = m.fc2(torch.relu(m.fc1(h)))
    return m._action_centre + m._action_half_range * torch.tanh(z)


def nchw_forward(m: ConvPolicy, obs: torch.Tensor) -> torch.Tensor:
    return forward_before(m, obs, nchw=True)


def weights_of(m: ConvPolicy) -> tuple[torch.Tensor, ...]:
    return (
        m.conv.weight,
        m.conv.bias,
        m.fc1.weight,
        m.fc1.bias,
        m.fc2.weight,
        m.fc2.bias,
        m._action_centre,
        m._action_half_range,
    )


def functional_forward(obs, w, b, w1, b1, w2, b2, centre, half_range) -> torch.Tensor:
    """ConvPolicy.forward as a function of its weights (what torch.compile compiles once)."""
    x = obs.to(torch.float32).mul(1.0 / 255.0).sub(0.5).permute(0, 3, 1, 2)
    h = torch.relu(F.conv2d(x, w, b, stride=3)).permute(0, 2, 3, 1).flatten(1)
    z = F.linear(torch.relu(F.linear(h, w1, b1)), w2, b2)
    return centre + half_range * torch.tanh(z)


def loop_custom(step_forward: Callable, adam: dict, gather: str, ks: range, steps: int, d):
    images, y, schedules = d
    ms = models(ks=ks)
    opts = [torch.optim.Adam(m.parameters(), lr=3e-3, **adam) for m in ms]
    for i in range(steps):
        for k, m, opt in zip(ks, ms, opts):
            r = schedules[k][i]
            obs = images[r] if gather == "index" else images.index_select(0, r)
            loss = (step_forward(m, obs) - y[r]).square().sum(-1).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
    return flat_params(ms)


def run_library_sequential(ks: range, steps: int, d) -> list[torch.Tensor]:
    images, y, schedules = d
    ms = models(ks=ks)
    config = TrainConfig(iterations=steps, batch_size=BATCH)
    for k, m in zip(ks, ms):
        _fit_one(m, images, y, schedules[k], config, lambda i: None)
    return flat_params(ms)


def run_library_ensemble(cls: type[ConvPolicy], steps: int, d) -> list[torch.Tensor]:
    images, y, schedules = d
    ms = models(cls)
    fit_ensemble(ms, images, y, schedules, TrainConfig(iterations=steps, batch_size=BATCH))
    return flat_params(ms)


_WORKER_DATA = None


def _worker(args: tuple[range, int]) -> tuple[list[torch.Tensor], float]:
    torch.set_num_threads(1)
    start = time.process_time()
    out = run_library_sequential(args[0], args[1], _WORKER_DATA)
    return out, time.process_time() - start


def timed(fn: Callable[[], list[torch.Tensor]]) -> tuple[float, float, list[torch.Tensor]]:
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - wall, time.process_time() - cpu, out


def profile(steps: int) -> None:
    torch.set_num_threads(1)
    a, b = torch.randn(2048, 2048), torch.randn(2048, 2048)
    a @ b
    start = time.process_time()
    for _ in range(4):
        a @ b
    peak = 4 * 2 * 2048**3 / (time.process_time() - start)
    images, y, schedules = data(max(steps, 40))
    config = TrainConfig(iterations=40, batch_size=BATCH)
    m = ConvPolicy(64, 2, seed=0)
    step_cpu = {}
    for b in (BATCH, 1):
        sched = schedules[0][:, :b].contiguous()
        _fit_one(m, images, y, sched[:5], config, lambda i: None)  # warm up
        start = time.process_time()
        _fit_one(m, images, y, sched, config, lambda i: None)
        step_cpu[b] = (time.process_time() - start) / len(sched)
    conv_macs = 20 * 20 * 8 * 75
    fc_macs = 3200 * 64 + 64 * 2
    # Forward: conv + fc; backward: the conv's weight gradient only (images need none), both
    # gradients of each fully connected layer.
    conv_flop = BATCH * 2 * (conv_macs + conv_macs)
    step_flop = conv_flop + BATCH * 2 * (fc_macs + 2 * fc_macs)
    from torch.profiler import ProfilerActivity
    from torch.profiler import profile as torch_profile

    with torch_profile(activities=[ProfilerActivity.CPU]) as prof:
        _fit_one(m, images, y, schedules[0][:20], config, lambda i: None)
    kinds = {
        "convolution (forward + backward)": ("convolution", "mkldnn_convolution"),
        "fully connected (mm, addmm)": ("aten::mm", "aten::addmm"),
        "input: gather rows, uint8 -> float, scale": ("index", "to_copy", "copy_", "mul", "sub"),
        "Adam (fused kernel, step and zero_grad)": ("adam",),
        "elementwise (relu, tanh, loss, grads)": (
            "threshold",
            "clamp",
            "relu",
            "tanh",
            "pow",
            "sum",
            "add",
        ),
    }
    shares = dict.fromkeys(kinds, 0.0)
    shares["the rest (dispatch, views, allocation, autograd engine)"] = 0.0
    total = 0.0
    for ev in prof.key_averages():
        t = ev.self_cpu_time_total
        total += t
        for kind, keys in kinds.items():
            if any(key in ev.key.lower() for key in keys):
                shares[kind] += t
                break
        else:
            shares["the rest (dispatch, views, allocation, autograd engine)"] += t
    conv_time = shares["convolution (forward + backward)"] / total * step_cpu[BATCH]
    print("profile: one ConvPolicy step, 64 x 64 x 3 images, batch 64, 1 thread")
    print(f"  sgemm 2048^3, 1 thread: {peak / 1e9:.0f} GFLOP/s (this CPU's dense peak)")
    print(
        f"  step: {step_cpu[BATCH] * 1e3:.2f} ms CPU at batch 64, {step_cpu[1] * 1e3:.2f} ms at "
        f"batch 1 (Python + dispatch + autograd + Adam: {step_cpu[1] / step_cpu[BATCH]:.0%})"
    )
    print(
        f"  {step_flop / 1e6:.0f} MFLOP per step: {step_flop / step_cpu[BATCH] / 1e9:.1f} GFLOP/s "
        f"({step_flop / step_cpu[BATCH] / peak:.0%} of sgemm); the convolution "
        f"{conv_flop / conv_time / 1e9:.1f} GFLOP/s"
    )
    for kind, t in shares.items():
        print(f"  {t / total:5.0%}  {kind}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--profile", action="store_true")
    parser.add_argument("--compile", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.profile:
        profile(args.steps)
    steps = args.steps
    d = data(steps)
    global _WORKER_DATA
    _WORKER_DATA = d
    variants: dict[str, Callable[[], list[torch.Tensor]]] = {
        "before": lambda: loop_custom(forward_before, {"fused": True}, "index", range(K), steps, d),
        "sequential": lambda: run_library_sequential(range(K), steps, d),
        "ensemble": lambda: run_library_ensemble(ConvPolicy, steps, d),
        "vmap": lambda: run_library_ensemble(VmapConvPolicy, steps, d),
        "nchw": lambda: loop_custom(
            lambda m, o: forward_before(m, o, nchw=True),
            {"fused": True},
            "index",
            range(K),
            steps,
            d,
        ),
        "foreach-adam": lambda: loop_custom(
            lambda m, o: m(o), {"foreach": True}, "index_select", range(K), steps, d
        ),
    }

    def two_threads() -> list[torch.Tensor]:
        torch.set_num_threads(2)
        try:
            return run_library_sequential(range(K), steps, d)
        finally:
            torch.set_num_threads(1)

    variants["2-threads"] = two_threads
    pool = multiprocessing.get_context("fork").Pool(2)
    pool.map(abs, [0, 1])  # started before timing
    worker_cpu: list[float] = []

    def two_processes() -> list[torch.Tensor]:
        half = (K + 1) // 2
        parts = pool.map(_worker, [(range(0, half), steps), (range(half, K), steps)])
        worker_cpu.append(sum(c for _, c in parts))
        return [p for out, _ in parts for p in out]

    variants["2-processes"] = two_processes
    if args.compile:
        compiled = torch.compile(lambda m, o: m(o))
        start = time.perf_counter()
        warm = models(ks=range(1))[0]
        compiled(warm, d[0][:BATCH]).sum().backward()
        print(
            f"torch.compile warm-up (first forward + backward): {time.perf_counter() - start:.1f} s"
        )
        variants["compile"] = lambda: loop_custom(
            compiled, {"fused": True}, "index_select", range(K), steps, d
        )
    print(f"{K} conv models x {steps} steps of {BATCH} frames; ratio = before / variant")
    ratios: dict[str, list[tuple[float, float]]] = {name: [] for name in variants}
    diffs: dict[str, float] = {}
    for rep in range(args.repeats):
        wall0, cpu0, ref = timed(variants["before"])
        for name, fn in variants.items():
            if name == "before":
                ratios[name].append((1.0, 1.0))
                continue
            wall, cpu, out = timed(fn)
            if name == "2-processes":
                cpu = worker_cpu[-1]
            ratios[name].append((wall0 / wall, cpu0 / cpu))
            diffs[name] = max(float((a - b).abs().max()) for a, b in zip(ref, out))
        print(
            f"  round {rep + 1}: before {wall0:.2f} s wall, {cpu0:.2f} s CPU "
            f"({cpu0 / (K * steps) * 1e3:.1f} ms CPU per model step)",
            flush=True,
        )
    pool.close()
    print(f"  {'variant':14s} {'wall ratio':>10s} {'CPU ratio':>10s}  max |param - before|")
    for name, rs in ratios.items():
        if name == "before":
            continue
        wall = statistics.median(r[0] for r in rs)
        cpu = statistics.median(r[1] for r in rs)
        print(f"  {name:14s} {wall:>9.2f}x {cpu:>9.2f}x  {diffs[name]:.1e}")


if __name__ == "__main__":
    main()
