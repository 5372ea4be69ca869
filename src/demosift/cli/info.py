"""``demosift info PATH``: what is in a dataset, as tables (or ``--json``).

``--check`` reads everything (images included) and lists every problem found, one line each,
exiting with code 2 when there is any (see :mod:`demosift.data.check`).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import typer
from rich.table import Table

from demosift.data.frames import ConcatFrames
from demosift.data.io import detect_format, load


def register(app: typer.Typer) -> None:
    app.command("info")(info)


def _bounds(low: float | None, high: float | None) -> str:
    if low is None and high is None:
        return "-"
    lo = "-inf" if low is None else f"{low:.3g}"
    hi = "inf" if high is None else f"{high:.3g}"
    return f"[{lo}, {hi}]"


def info(
    path: Path = typer.Argument(..., help="Dataset: .h5/.hdf5, .npz, or a LeRobot directory."),
    json_out: bool = typer.Option(False, "--json", help="Print the summary as JSON instead."),
    check: bool = typer.Option(
        False,
        "--check",
        help="Read every array (images included) and list every problem found; exit 2 if any.",
    ),
) -> int:
    """Print episodes, frames, observation keys, action statistics and per-operator counts."""
    from demosift.cli import err_console

    if check:
        return _check(path, json_out)
    fmt = detect_format(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        demos = load(path, format=fmt)
        summary = demos.summary()
    for w in caught:  # dataset warnings (e.g. actions outside the bounds) as plain lines
        err_console.print(f"[yellow]warning:[/] {w.message}", highlight=False, soft_wrap=True)
    _print_summary(path, fmt, demos, summary, json_out)
    return 0


def _check(path: Path, json_out: bool) -> int:
    from demosift.cli import console, err_console
    from demosift.data.check import check_dataset

    report = check_dataset(path)
    if json_out:
        console.print_json(
            json.dumps(
                {
                    "path": str(path),
                    "ok": report.ok,
                    "problems": report.problems,
                    "warnings": report.warnings,
                    "frames_read": report.frames_read,
                }
            )
        )
        return 0 if report.ok else 2
    for line in report.warnings:
        err_console.print(f"[yellow]warning:[/] {line}", highlight=False, soft_wrap=True)
    for line in report.problems:
        err_console.print(f"[bold red]problem:[/] {line}", highlight=False, soft_wrap=True)
    if report.ok:
        demos = report.demos
        console.print(
            f"check: read every array of {path} ({demos.n_episodes} episodes, {demos.n_frames} "
            f"frames, {report.frames_read} lazily stored frames decoded): no problems",
            highlight=False,
            soft_wrap=True,
        )
        return 0
    n = len(report.problems)
    err_console.print(
        f"check: {n} problem{'s' * (n != 1)} in {path}", highlight=False, soft_wrap=True
    )
    return 2


def _print_summary(path: Path, fmt: str, demos: Any, summary: dict, json_out: bool) -> None:
    from demosift.cli import console

    lerobot = demos.attrs.get("lerobot") or {}
    if json_out:
        extra = {"format": fmt, "path": str(path)}
        if lerobot:
            extra["lerobot"] = {
                k: lerobot.get(k) for k in ("codebase_version", "robot_type") if k in lerobot
            }
        console.print_json(json.dumps({**extra, **summary}, default=str))
        return

    lengths = summary["episode_length"]
    head = Table(title="dataset", show_header=False, title_justify="left")
    head.add_row("path", str(path))
    version = f" {lerobot['codebase_version']}" if lerobot.get("codebase_version") else ""
    head.add_row("format", fmt + version)
    if lerobot.get("robot_type"):
        head.add_row("robot type", str(lerobot["robot_type"]))
    head.add_row("episodes", str(summary["episodes"]))
    head.add_row("frames", str(summary["frames"]))
    head.add_row(
        "episode length", f"{lengths['min']} .. {lengths['max']} (mean {lengths['mean']:.1f})"
    )
    head.add_row(
        "control rate", "unknown" if demos.control_hz is None else f"{demos.control_hz:.4g} Hz"
    )
    tasks = sorted({t for m in demos.episode_meta for t in (m.get("tasks") or [])})
    if tasks:
        head.add_row("tasks", "; ".join(tasks[:5]) + (" ..." if len(tasks) > 5 else ""))
    if summary["filter_keys"]:
        head.add_row(
            "filter keys",
            ", ".join(f"{k} ({n} episodes)" for k, n in summary["filter_keys"].items()),
        )
    if demos.provenance:
        head.add_row("processing", " -> ".join(str(p.get("step", "?")) for p in demos.provenance))
    console.print(head)

    keys = Table(title="per-frame arrays", title_justify="left")
    for col in ("kind", "key", "shape per frame", "dtype", "stored"):
        keys.add_column(col)
    keys.add_row("action", "actions", str((demos.action_dim,)), str(demos.actions.dtype), "memory")
    for kind, table, arrays in (
        ("observation", summary["observations"], demos.observations),
        ("annotation", summary["annotations"], demos.annotations),
    ):
        for k, v in table.items():
            stored = "read lazily" if isinstance(arrays[k], ConcatFrames) else "memory"
            keys.add_row(kind, k, str(tuple(v["shape"])), v["dtype"], stored)
    console.print(keys)

    acts = Table(title="actions per dimension", title_justify="left")
    for col in ("name", "mean", "std", "min", "max", "declared bounds"):
        acts.add_column(col, justify="right" if col != "name" else "left")
    for a in summary["actions"]:
        acts.add_row(
            a["name"],
            f"{a['mean']:.4f}",
            f"{a['std']:.4f}",
            f"{a['min']:.4f}",
            f"{a['max']:.4f}",
            _bounds(a["low"], a["high"]),
        )
    console.print(acts)

    ops = Table(title="per operator", title_justify="left")
    for col in ("operator", "episodes", "frames"):
        ops.add_column(col, justify="right" if col != "operator" else "left")
    for op, counts in summary["operators"].items():
        ops.add_row(
            "unknown" if op == "None" else op, str(counts["episodes"]), str(counts["frames"])
        )
    console.print(ops)
