"""``demosift info PATH``: what is in a dataset, as tables."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from demosift.data.io import detect_format, load


def register(app: typer.Typer) -> None:
    app.command("info")(info)


def info(
    path: Path = typer.Argument(..., help="Dataset: .h5/.hdf5, .npz, or a LeRobot directory."),
    json_out: bool = typer.Option(False, "--json", help="Print the summary as JSON instead."),
) -> None:
    """Print episodes, frames, observation keys, action statistics and per-operator counts."""
    from demosift.cli import console

    fmt = detect_format(path)
    demos = load(path, format=fmt)
    summary = demos.summary()
    if json_out:
        import json

        console.print_json(json.dumps({"format": fmt, **summary}))
        return
    lengths = summary["episode_length"]
    head = Table(title=f"{path}", show_header=False)
    head.add_row("format", fmt)
    head.add_row("episodes", str(summary["episodes"]))
    head.add_row("frames", str(summary["frames"]))
    head.add_row(
        "episode length", f"{lengths['min']} .. {lengths['max']} (mean {lengths['mean']:.1f})"
    )
    head.add_row(
        "control rate", "unknown" if demos.control_hz is None else f"{demos.control_hz:.3g} Hz"
    )
    if summary["filter_keys"]:
        head.add_row(
            "filter keys", ", ".join(f"{k} ({n})" for k, n in summary["filter_keys"].items())
        )
    console.print(head)

    keys = Table(title="per-frame arrays")
    for col in ("kind", "key", "shape per frame", "dtype"):
        keys.add_column(col)
    keys.add_row("action", "actions", str((demos.action_dim,)), str(demos.actions.dtype))
    for kind, table in (
        ("observation", summary["observations"]),
        ("annotation", summary["annotations"]),
    ):
        for k, v in table.items():
            keys.add_row(kind, k, str(tuple(v["shape"])), v["dtype"])
    console.print(keys)

    acts = Table(title="actions per dimension")
    for col in ("name", "mean", "std", "min", "max", "declared bounds"):
        acts.add_column(col, justify="right" if col != "name" else "left")
    for a in summary["actions"]:
        bounds = "-" if a["low"] is None else f"[{a['low']:.3g}, {a['high']:.3g}]"
        acts.add_row(
            a["name"],
            f"{a['mean']:.4f}",
            f"{a['std']:.4f}",
            f"{a['min']:.4f}",
            f"{a['max']:.4f}",
            bounds,
        )
    console.print(acts)

    ops = Table(title="per operator")
    for col in ("operator", "episodes", "frames"):
        ops.add_column(col, justify="right" if col != "operator" else "left")
    for op, counts in summary["operators"].items():
        ops.add_row(op, str(counts["episodes"]), str(counts["frames"]))
    console.print(ops)
