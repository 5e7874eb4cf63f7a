"""What every command shares: the error console, config loading, progress bars."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from cooptele.errors import ConfigError

err = Console(stderr=True)  # everything a command says goes to stderr; data go to files


def fail(e: ConfigError) -> typer.Exit:
    """Print a ConfigError (one line per problem) and return the exit to raise (code 2)."""
    for line in str(e).splitlines():
        err.print(f"[red]config error[/red] {line}", highlight=False)
    return typer.Exit(2)


def load(config: Path, overrides: list[str] | None):
    """The validated scenario, or exit 2 with one line per mistake."""
    from cooptele.config import load_config, parse_overrides

    try:
        return load_config(config, parse_overrides(overrides))
    except ConfigError as e:
        raise fail(e) from None


def progress():
    """A progress bar on stderr with elapsed time and ETA."""
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"),
                    TimeElapsedColumn(), TimeRemainingColumn(), console=err, transient=False)
