"""``demosift train`` and ``demosift evaluate``: behaviour cloning from a dataset, and rollouts.

``demosift train DATA -o policy.pt`` fits a policy (``--policy conv`` from images, ``mlp`` from
state vectors, ``auto``: conv when the dataset has images) for a fixed number of iterations and
writes it as weights + JSON config (:func:`demosift.policies.save_policy`).

``demosift evaluate policy.pt --env demosift/PartExtraction-v0 --episodes 30`` rolls the policy
out from the environment's test initial states (when its module offers ``initial_states``) and
prints the success rate with per-episode outcomes.
"""

from __future__ import annotations

import inspect
import json
from pathlib import Path
from typing import Any

import typer

from demosift.cli.progress import progress_bar
from demosift.errors import ConfigError


def register(app: typer.Typer) -> None:
    """Add ``train`` and ``evaluate`` to the main app."""
    app.command("train")(train)
    app.command("evaluate")(evaluate)


def train(
    data: Path = typer.Argument(..., help="Dataset: .h5/.hdf5, .npz, or a LeRobot directory."),
    output: Path = typer.Option(..., "--output", "-o", help="Policy file to write (.pt)."),
    policy: str = typer.Option(
        "auto", "--policy", help="conv (images), mlp (state vectors) or auto (conv if images)."
    ),
    iterations: int | None = typer.Option(
        None, "--iterations", help="Training steps (default: TrainConfig, 500)."
    ),
    batch_size: int | None = typer.Option(None, "--batch-size", help="Frames per step (64)."),
    lr: float | None = typer.Option(None, "--lr", help="Adam learning rate (3e-3)."),
    seed: int = typer.Option(0, "--seed", help="Seeds the weights and the minibatch order."),
    threads: int = typer.Option(
        1, "--threads", help="Torch CPU threads (1 measured fastest for these small models)."
    ),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing output file."),
    json_out: bool = typer.Option(False, "--json", help="Print the training record as JSON."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> None:
    """Train a behaviour-cloning policy on DATA and save it (weights + JSON config)."""
    from rich.table import Table

    from demosift.clean.corrections import dataset_fingerprint
    from demosift.cli import console
    from demosift.data.io import load
    from demosift.policies import TrainConfig, build_policy, save_policy
    from demosift.policies import train as train_policy

    if output.exists() and not overwrite:
        raise FileExistsError(f"{output} exists; pass --overwrite or choose another -o path")
    demos = load(data)
    config = TrainConfig().replace(iterations=iterations, batch_size=batch_size, lr=lr)
    model = build_policy(policy, demos, seed=seed)
    with progress_bar(f"training {model.kind} policy", enabled=not quiet) as progress:
        result = train_policy(
            model, demos, config=config, seed=seed, num_threads=threads, progress=progress
        )
    record = {
        "dataset": str(Path(data).resolve()),
        "dataset_fingerprint": dataset_fingerprint(demos),
        "n_episodes": demos.n_episodes,
        "train": result.to_dict(),
        "loss_curve": [float(v) for v in result.loss_curve],
    }
    save_policy(model, output, metadata=record)
    if json_out:
        summary = {k: v for k, v in record.items() if k != "loss_curve"}
        console.print_json(json.dumps({"output": str(output), **summary}))
        return
    table = Table(title=f"trained {model.kind} policy -> {output}", show_header=False)
    table.add_row(
        "observation", f"{model.obs_key} {tuple(demos.observations[model.obs_key].shape[1:])}"
    )
    table.add_row("frames", str(result.n_frames))
    table.add_row("iterations x batch", f"{result.config.iterations} x {result.config.batch_size}")
    table.add_row("learning rate", f"{result.config.lr:g}")
    table.add_row("training error (mean ||u_R - u_H||^2)", f"{result.training_error:.5f}")
    table.add_row("time", f"{result.seconds:.1f} s ({result.frames_per_second:,.0f} frames/s)")
    console.print(table)


def _env_constructor(env_id: str) -> tuple[Any, Any]:
    """The registered entry point's class (or callable) and its module, for ``env_id``."""
    import importlib

    import gymnasium as gym

    import demosift.sim  # noqa: F401  (registers demosift's environments)
    from demosift.errors import did_you_mean

    if env_id not in gym.registry:
        raise ConfigError(
            f"unknown environment {env_id!r}." + did_you_mean(env_id, list(gym.registry))
        )
    entry = gym.spec(env_id).entry_point
    if isinstance(entry, str):
        module_name, _, attr = entry.partition(":")
        module = importlib.import_module(module_name)
        return getattr(module, attr), module
    return entry, inspect.getmodule(entry)


def evaluate(
    policy_path: Path = typer.Argument(..., help="Policy file written by `demosift train`."),
    env_id: str = typer.Option("demosift/PartExtraction-v0", "--env", help="Gymnasium id."),
    episodes: int = typer.Option(30, "--episodes", help="Rollouts (the paper: 30 test states)."),
    split: str = typer.Option(
        "test", "--split", help="Initial-state split when the environment offers them."
    ),
    seed: int = typer.Option(0, "--seed", help="Rollout i resets with seed + i."),
    max_steps: int | None = typer.Option(
        None, "--max-steps", help="Stop each rollout after this many steps (default: the env's)."
    ),
    output: Path | None = typer.Option(
        None, "--output", "-o", help="Also write the outcomes as JSON here."
    ),
    json_out: bool = typer.Option(False, "--json", help="Print the outcomes as JSON."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> None:
    """Roll a saved policy out in a gymnasium environment and report its success rate."""
    import gymnasium as gym
    from rich.table import Table

    from demosift.cli import console
    from demosift.data.atomic import atomic_file
    from demosift.policies import evaluate as evaluate_policy
    from demosift.policies import load_policy

    if episodes < 1:
        raise ConfigError(f"--episodes must be at least 1, got {episodes}")
    model = load_policy(policy_path)
    constructor, module = _env_constructor(env_id)
    try:
        params = inspect.signature(constructor).parameters
    except (TypeError, ValueError):
        params = {}
    kwargs: dict[str, Any] = {}
    if "obs_mode" in params:
        kwargs["obs_mode"] = model.obs_key
    if "image_size" in params and hasattr(model, "image_size"):
        if model.image_size[0] != model.image_size[1]:
            raise ConfigError(
                f"{env_id} renders square images; the policy wants {model.image_size}"
            )
        kwargs["image_size"] = model.image_size[0]
    env = gym.make(env_id, **kwargs)
    try:
        starts: Any = episodes
        source = f"{episodes} seeded resets"
        states_fn = getattr(module, "initial_states", None)
        if callable(states_fn):
            available = list(states_fn(split))
            if episodes > len(available):
                raise ConfigError(
                    f"{env_id} has {len(available)} {split!r} initial states; ask for at most "
                    f"that many --episodes"
                )
            starts = available[:episodes]
            source = f"{episodes} of {len(available)} {split!r} initial states"
        with progress_bar("rollouts", enabled=not quiet) as progress:
            result = evaluate_policy(
                model, env, starts, seed=seed, max_steps=max_steps, progress=progress
            )
    finally:
        env.close()
    record = {
        "policy": str(policy_path),
        "env": env_id,
        "initial_states": source,
        **result.to_dict(),
    }
    if output is not None:
        with atomic_file(output) as tmp:
            tmp.write_text(json.dumps(record, indent=2))
    if json_out:
        console.print_json(json.dumps(record))
        return
    table = Table(title=f"{policy_path} on {env_id} ({source})")
    for col in ("episode", "success", "steps", "return"):
        table.add_column(col, justify="right")
    for i, (ok, n, ret) in enumerate(zip(result.successes, result.lengths, result.returns)):
        table.add_row(str(i), "yes" if ok else "no", str(n), f"{ret:.3g}")
    console.print(table)
    console.print(
        f"success rate [bold]{result.success_rate:.1%}[/] "
        f"({int(result.successes.sum())}/{result.n_episodes}, standard error "
        f"{result.standard_error:.1%})"
    )
