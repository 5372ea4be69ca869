"""``demosift simulate part-extraction ...`` and ``demosift render EPISODE_FILE ...``.

``simulate`` is a command group (one command per simulated task); ``render`` draws one episode
of a dataset with the gripper's path coloured by mistake label, like figure 3 of Chuck et al.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from demosift.errors import ConfigError, DatasetError

simulate_app = typer.Typer(
    help="Generate demonstration datasets with simulated human operators.",
    no_args_is_help=True,
)


def register(app: typer.Typer) -> None:
    """Add the ``simulate`` group and the ``render`` command to the main app."""
    app.add_typer(simulate_app, name="simulate")
    app.command("render")(render)


@simulate_app.command("part-extraction")
def part_extraction(
    output: Path = typer.Option(..., "-o", "--output", help="Dataset to write (.h5, .npz, dir)."),
    operators: int = typer.Option(8, "--operators", help="Simulated operators (at most 8)."),
    episodes: int = typer.Option(60, "--episodes", help="Episodes per operator (at most 60)."),
    image_size: int = typer.Option(64, "--image-size", help="Side of the overhead image."),
    seed: int = typer.Option(0, "--seed", help="Seed of the operators' randomness."),
    obs_mode: str = typer.Option("both", "--obs-mode", help="both, state or image."),
    jobs: int = typer.Option(-1, "--jobs", "-j", help="Worker processes (-1 = all cores)."),
) -> None:
    """Simulate the paper's protocol: every operator demonstrates the same training states."""
    from rich.table import Table

    from demosift.cli import console
    from demosift.cli.progress import progress_bar
    from demosift.data.io import format_for_output
    from demosift.data.labels import MISTAKE_LABELS
    from demosift.sim.operators import OPERATOR_PROFILES, simulate_demonstrations
    from demosift.sim.part_extraction import N_TRAIN

    if not 1 <= operators <= len(OPERATOR_PROFILES):
        raise ConfigError(f"--operators must lie in 1..{len(OPERATOR_PROFILES)}, got {operators}")
    if not 1 <= episodes <= N_TRAIN:
        raise ConfigError(
            f"--episodes must lie in 1..{N_TRAIN} (the fixed training initial states), "
            f"got {episodes}"
        )
    format_for_output(output)  # an unknown extension fails before minutes of simulation
    with progress_bar("simulating episodes") as progress:
        demos = simulate_demonstrations(
            n_operators=operators,
            n_episodes=episodes,
            image_size=image_size,
            seed=seed,
            obs_mode=obs_mode,
            n_jobs=jobs,
            progress=progress,
        )
        progress(operators * episodes, operators * episodes, "writing")
        path = demos.save(output)
    table = Table(title=f"{path}: {demos.n_episodes} episodes, {demos.n_frames} frames")
    for col in ("operator", "episodes", "success", "frames", *MISTAKE_LABELS):
        table.add_column(col, justify="left" if col == "operator" else "right")
    mistake = demos.annotations["mistake"]
    for op, idx in demos.group_indices("operator").items():
        rows = np.isin(demos.episode_index, idx)
        success = np.mean([demos.episode_meta[i]["success"] for i in idx])
        shares = [f"{np.mean(mistake[rows] == k):.1%}" for k in range(len(MISTAKE_LABELS))]
        table.add_row(str(op), str(len(idx)), f"{success:.0%}", str(int(rows.sum())), *shares)
    console.print(table)


def render(
    episode_file: Path = typer.Argument(..., help="Dataset holding the episode."),
    output: Path = typer.Option(..., "-o", "--output", help="Animated .gif or still .png."),
    episode: int = typer.Option(0, "--episode", "-e", help="Episode position in the file."),
    size: int = typer.Option(384, "--size", help="Output side in pixels."),
    fps: float = typer.Option(1 / 0.35, "--fps", help="GIF frame rate (default: real time)."),
) -> None:
    """Draw one episode with the gripper's path coloured by mistake label (paper's figure 3)."""
    from demosift.cli import console
    from demosift.data.io import load

    suffix = output.suffix.lower()
    if suffix not in (".gif", ".png"):
        raise ConfigError(f"--output must end in .gif or .png, got {output.name!r}")
    if size < 32:
        raise ConfigError(f"--size must be at least 32 pixels, got {size}")
    demos = load(episode_file)
    if not -demos.n_episodes <= episode < demos.n_episodes:
        raise ConfigError(
            f"--episode {episode} is out of range: {episode_file} has {demos.n_episodes} "
            f"episodes (0..{demos.n_episodes - 1})"
        )
    frames = episode_frames(demos, episode, size, animate=suffix == ".gif")
    write_frames(frames, output, fps=fps)
    console.print(f"wrote {output} ({len(frames)} frame{'s' if len(frames) > 1 else ''})")


def episode_frames(demos, episode: int, size: int, *, animate: bool):
    """The episode drawn as PIL images: one per frame when ``animate``, else one summary."""
    from PIL import Image

    from demosift.data.labels import MISTAKE_LABELS, decode_labels
    from demosift.sim.part_extraction import STATE_DIM, InitialState, draw_state
    from demosift.sim.rendering import draw_episode_frame

    ep = demos.episode(episode)
    n = len(ep)
    if "mistake" in ep.annotations:
        vocabulary = tuple(demos.attrs.get("label_names", {}).get("mistake", MISTAKE_LABELS))
        labels = list(decode_labels(ep.annotations["mistake"], vocabulary))
    else:
        labels = ["none"] * n
    state = ep.observations.get("state")
    state = None if state is None else np.asarray(state[:])
    if "gripper_xy" in ep.annotations:
        path = np.asarray(ep.annotations["gripper_xy"], dtype=np.float64)
    elif state is not None:
        path = state[:, :2].astype(np.float64)
    else:
        raise DatasetError(
            "episode has neither a gripper_xy annotation nor a state to draw its path from",
            path=demos.source,
            episode=demos.episode_label(episode),
        )
    initial = ep.meta.get("initial_state")
    if state is not None and state.shape[1] == STATE_DIM and isinstance(initial, dict):
        slots = initial.get("slot_order") or InitialState.from_dict(initial).slot_order

        def scene(t: int) -> Image.Image:
            return draw_state(state[t], slots, size)

    elif "image" in ep.observations:
        images = ep.observations["image"]

        def scene(t: int) -> Image.Image:
            img = Image.fromarray(np.asarray(images[t], dtype=np.uint8))
            return img.resize((size, size), Image.Resampling.NEAREST)

    else:
        raise DatasetError(
            "cannot draw this episode: it has no part-extraction state with an initial_state "
            "and no image observation",
            path=demos.source,
            episode=demos.episode_label(episode),
        )
    who = f"{ep.meta.get('operator') or ''} episode {demos.episode_label(episode)}".strip()
    outcome = {True: "success", False: "failure"}.get(ep.meta.get("success"), "")
    if not animate:
        title = f"{who}: {n} steps, {outcome}"
        return [draw_episode_frame(scene(n - 1), path, labels, title=title)]
    return [
        draw_episode_frame(
            scene(t), path, labels, upto=t, title=f"{who}  t={t + 1}/{n}  {labels[t]}"
        )
        for t in range(n)
    ]


def write_frames(frames, output: Path, *, fps: float) -> None:
    """Write one PNG, or an animated GIF of several frames, atomically."""
    from demosift.data.atomic import atomic_file

    with atomic_file(output) as tmp:
        if len(frames) == 1 and output.suffix.lower() == ".png":
            frames[0].save(tmp, format="PNG")
        else:
            frames[0].save(
                tmp,
                format="GIF",
                save_all=True,
                append_images=frames[1:],
                duration=max(int(round(1000 / fps)), 20),
                loop=0,
            )
