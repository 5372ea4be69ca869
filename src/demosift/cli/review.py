"""``demosift review SCORES_OR_DATASET``: the expert's review app (a local web server)."""

from __future__ import annotations

import getpass
import sys
from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    """Add this group's commands to the main app."""
    app.command("review")(review)


def _default_reviewer() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # no user name in a container
        return ""


def review(
    path: Path = typer.Argument(
        ...,
        help="A scores file from `demosift score`, or a dataset with cv_error / "
        "heldout_predictions annotations.",
    ),
    port: int = typer.Option(8765, "--port", help="Port to listen on (0 picks a free one)."),
    host: str = typer.Option(
        "127.0.0.1",
        "--host",
        help="Interface to listen on; keep the default unless others must reach this machine.",
    ),
    corrections: Path | None = typer.Option(
        None,
        "--corrections",
        help="Corrections database (SQLite); default <stem>.corrections.sqlite beside PATH.",
    ),
    export: Path | None = typer.Option(
        None,
        "--export",
        help="Write the saved corrections as JSON to this file and exit (no server).",
    ),
    data: Path | None = typer.Option(
        None, "--data", help="The scored dataset, when it moved since `demosift score` ran."
    ),
    reviewer: str = typer.Option(
        _default_reviewer(), "--reviewer", help="Name stored with every correction."
    ),
    top_fraction: float = typer.Option(
        0.05,
        "--top-fraction",
        help="For a dataset without a scores file: share of highest-error frames to review.",
    ),
    open_browser: bool = typer.Option(False, "--open", help="Open the page in a web browser."),
    episode_scores: Path | None = typer.Option(
        None,
        "--episode-scores",
        help="An episode-level report (`demosift score DATA --method coherence`): the episodes "
        "it flags are reviewed first, each as one whole-episode item.",
    ),
) -> None:
    """Review low-confidence frames in the browser; corrections are saved as you make them.

    Prints the page's URL (it carries the session's token). Apply the corrections with
    `demosift clean DATA --lcc --treatment expert --corrections <file>`.
    """
    from demosift.cli import console
    from demosift.errors import ConfigError
    from demosift.review.session import ReviewSession, default_corrections_path

    if export is not None:
        from demosift.clean.corrections import load_corrections, write_json

        source = corrections if corrections is not None else default_corrections_path(path)
        if not source.exists():
            raise ConfigError(
                f"no corrections to export: {source} does not exist (review first, or pass "
                "--corrections)"
            )
        found = load_corrections(source)
        write_json(found, export)
        console.print(f"wrote {len(found)} corrections from {source} to {export}")
        return
    if not 0 <= port <= 65535:
        raise ConfigError(f"--port must lie in 0..65535, got {port}")
    from demosift.review.server import serve

    session = ReviewSession.open(
        path,
        corrections=corrections,
        data=data,
        reviewer=reviewer,
        top_fraction=top_fraction,
        episode_scores=episode_scores,
    )

    def ready(url: str) -> None:
        console.print(
            f"reviewing {session.n_flagged} flagged frames of {session.demos.source} "
            f"({session.reviewed_count()} already reviewed)",
            highlight=False,
        )
        console.print(f"corrections are saved to {session.corrections_path}", highlight=False)
        if session.episodes is not None:
            n_whole = int(session.episodes.flagged.sum())
            console.print(
                f"{n_whole} whole episode(s) flagged by the {session.episodes.method} report "
                "come first",
                highlight=False,
            )
        if host.strip("[]") not in ("127.0.0.1", "localhost", "::1"):
            console.print(
                f"warning: listening on {host}: whoever reaches this machine can read the "
                "dataset's frames (writes still need the token in the URL)",
                style="yellow",
                highlight=False,
            )
        console.print(f"open {url}", highlight=False, soft_wrap=True)
        console.print("press Ctrl-C to stop", style="dim")
        sys.stdout.flush()
        if open_browser:
            import webbrowser

            webbrowser.open(url)

    serve(session, host=host, port=port, on_ready=ready)
