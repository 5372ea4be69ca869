"""What ``score`` and ``clean`` do for users of other tools: control rate, keep lists.

``clean --control-hz HZ`` sets (or overrides) the dataset's control rate before any method
runs (the jitter methods read it; ``score`` does not, so it has no such option).
After ``clean`` writes its output, a run that dropped whole source episodes also writes
``OUT.keep.json`` and ``OUT.commands.txt`` (see :mod:`demosift.data.keep_lists`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from demosift.errors import ConfigError

CONTROL_HZ_HELP = (
    "With --jitter or --jitter-targeted (the methods that read it): the control rate in Hz, "
    "when the dataset does not state it (or states it wrongly); LeRobot's fps and robomimic's "
    "control_freq are read otherwise. OUT records it."
)


def control_hz_option() -> Any:
    return typer.Option(None, "--control-hz", help=CONTROL_HZ_HELP)


def with_control_hz(demos: Any, control_hz: float | None) -> Any:
    """``demos`` with the rate ``--control-hz`` gives (unchanged without one)."""
    if control_hz is None:
        return demos
    if not control_hz > 0:
        raise ConfigError(f"--control-hz must be a positive rate in Hz, got {control_hz}")
    return demos.with_meta(control_hz=float(control_hz))


def write_keep_list(source: Any, cleaned: Any, output: Path, data: Path) -> list[Path]:
    """The keep list and commands beside ``output`` when ``cleaned`` dropped source episodes."""
    from demosift.data import keep_lists
    from demosift.data.io import detect_format

    decisions = keep_lists.episode_decisions(source, cleaned)
    if not len(decisions.dropped):
        return []
    why = [p for p in cleaned.provenance[len(source.provenance) :] if isinstance(p, dict)]
    paths = keep_lists.write_keep_list(
        source,
        cleaned,
        output,
        source_path=data,
        source_format=detect_format(data),
        why={"steps": why},
    )
    return list(paths)
