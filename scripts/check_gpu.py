"""CPU vs CUDA for demosift's fold training: agreement and speed, as one table (about 2 minutes).

Run on a machine with a CUDA GPU: ``python scripts/check_gpu.py`` (``scripts/check_gpu.sh`` runs
it after the ``gpu`` tests). For each policy (MLP on states, conv on 64 x 64 images) and each
training path (``sequential``, ``ensemble``), K = 11 fold models of one group train on CPU and on
CUDA from the same seeds; printed: wall time on each device, the ratio, the largest difference of
the held-out predictions and the Spearman correlation of the per-frame errors. Then the paper-scale
conv question of ``benchmarks/bench_conv_ensemble.py`` on the GPU: the 11 conv models trained one
after another vs as one batched ensemble (and vmap), same minibatches.

Agreement is float32 against float32 (TF32 off). ``--iterations`` sets the training length; the
tolerance the tests assert (``tests/policies/test_policy_gpu.py``) is for 40 steps: longer
training amplifies rounding, which the table shows.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from scipy.stats import spearmanr

from demosift.data.synthetic import make_demos
from demosift.policies import cross_val_predict


def sync() -> None:
    if torch.cuda.is_available():
        torch.cuda.synchronize()


def timed_cv(demos, policy: str, device: str, training: str, iterations: int):
    sync()
    start = time.perf_counter()
    result = cross_val_predict(
        demos,
        policy,
        n_folds=11,
        seed=0,
        training=training,
        device=device,
        train_kwargs={"iterations": iterations, "batch_size": 64},
    )
    sync()
    return time.perf_counter() - start, result


def agreement_table(iterations: int, dev: str) -> None:
    data = {
        "mlp": make_demos(60, (40, 60), outlier_fraction=0.06, seed=3),
        "conv": make_demos(60, (40, 60), image_size=64, outlier_fraction=0.06, seed=4),
    }
    print(f"K = 11 fold models, 60 episodes, {iterations} steps of 64 frames")
    print(
        f"{'policy':6s} {'training':10s} {'cpu s':>8s} {'cuda s':>8s} {'cpu/cuda':>9s} "
        f"{'max |pred diff|':>16s} {'spearman':>9s}"
    )
    for policy, demos in data.items():
        for training in ("sequential", "ensemble"):
            timed_cv(demos, policy, dev, training, 5)  # warm-up: CUDA context, kernels
            cpu_s, cpu = timed_cv(demos, policy, "cpu", training, iterations)
            gpu_s, gpu = timed_cv(demos, policy, dev, training, iterations)
            held = ~np.isnan(cpu.heldout_predictions).any(axis=1)
            diff = np.abs(cpu.heldout_predictions[held] - gpu.heldout_predictions[held]).max()
            rho = spearmanr(cpu.cv_error[held], gpu.cv_error[held]).statistic
            print(
                f"{policy:6s} {training:10s} {cpu_s:8.2f} {gpu_s:8.2f} {cpu_s / gpu_s:8.2f}x "
                f"{diff:16.2e} {rho:9.5f}",
                flush=True,
            )


def conv_paper_scale(steps: int, dev: str) -> None:
    """11 conv models, batch 64, 64 x 64 images on the GPU: sequential vs batched."""
    from demosift.policies.base import Policy
    from demosift.policies.config import TrainConfig
    from demosift.policies.conv import ConvPolicy
    from demosift.policies.ensemble import fit_ensemble
    from demosift.policies.training import _fit_one, batch_schedule

    class VmapConvPolicy(ConvPolicy):
        ensemble_function = Policy.ensemble_function

    gen = torch.Generator().manual_seed(0)
    images = torch.randint(0, 256, (4000, 64, 64, 3), dtype=torch.uint8, generator=gen).to(dev)
    y = (torch.rand(4000, 2, generator=gen) * 2 - 1).to(dev)
    schedules = [torch.from_numpy(batch_schedule(4000, steps, 64, s)).to(dev) for s in range(11)]
    config = TrainConfig(iterations=steps, batch_size=64)

    def sequential() -> list[ConvPolicy]:
        models = [ConvPolicy(64, 2, seed=s).to(dev) for s in range(11)]
        for m, sched in zip(models, schedules):
            _fit_one(m, images, y, sched, config, lambda i: None)
        return models

    def batched(cls) -> list[ConvPolicy]:
        models = [cls(64, 2, seed=s).to(dev) for s in range(11)]
        fit_ensemble(models, images, y, schedules, config)
        return models

    variants = {
        "sequential": sequential,
        "ensemble": lambda: batched(ConvPolicy),
        "vmap": lambda: batched(VmapConvPolicy),
    }
    for fn in variants.values():  # warm-up
        fn()
    print(f"11 conv models x {steps} steps of 64 frames (64 x 64 x 3) on {dev}")
    times, params = {}, {}
    for name, fn in variants.items():
        sync()
        start = time.perf_counter()
        models = fn()
        sync()
        times[name] = time.perf_counter() - start
        params[name] = torch.cat([p.detach().reshape(-1) for m in models for p in m.parameters()])
    for name in variants:
        diff = float((params[name] - params["sequential"]).abs().max())
        print(
            f"  {name:10s} {times[name]:7.2f} s  sequential / it: "
            f"{times['sequential'] / times[name]:5.2f}x  max |param - sequential| {diff:.1e}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=40)
    parser.add_argument("--conv-steps", type=int, default=200)
    parser.add_argument(
        "--device", default="cuda", help="cuda (default); cpu only to try the script itself"
    )
    args = parser.parse_args()
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        raise SystemExit(f"no CUDA GPU: torch {torch.__version__} sees none")
    torch.backends.cuda.matmul.allow_tf32 = torch.backends.cudnn.allow_tf32 = False
    torch.set_num_threads(1)
    name = torch.cuda.get_device_name() if args.device.startswith("cuda") else "no GPU"
    print(f"torch {torch.__version__}, {name}, CPU side 1 thread")
    agreement_table(args.iterations, args.device)
    conv_paper_scale(args.conv_steps, args.device)


if __name__ == "__main__":
    main()
