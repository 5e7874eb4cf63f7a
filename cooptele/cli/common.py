"""What every command shares: the error console, config loading, progress bars."""

from __future__ import annotations

import os
from enum import Enum
from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from cooptele.errors import ConfigError

err = Console(stderr=True, soft_wrap=True)  # one message, one line; everything a command says goes to stderr; data go to files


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


def prepare_out(out: Path) -> None:
    """Create the output folder, or exit 2 with one line saying why it cannot be."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise fail(ConfigError(f"--out {out}: exists and is not a folder"))
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise fail(ConfigError(f"--out {out}: cannot create the folder ({e.strerror or e})")) from None


def progress():
    """A progress bar on stderr with elapsed time and ETA."""
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"),
                    TimeElapsedColumn(), TimeRemainingColumn(), console=err, transient=False)


class Platform(str, Enum):
    auto = "auto"
    cpu = "cpu"
    gpu = "gpu"


PLATFORM_HELP = ("where the one sample flies: auto = the CPU (one sample is launch bound: 18 us per "
                 "sample-step on 2 CPU cores against 135 on an H100, docs/performance.md) unless "
                 "JAX_PLATFORMS says otherwise; gpu = JAX's default accelerator")


def choose_platform(platform: Platform) -> None:
    """Put a one-sample command (``fly``, ``mission``) on the CPU unless asked otherwise:
    a single flight is thousands of small dependent steps, each a kernel launch on a GPU.
    Takes effect only before JAX's backends start (it does in the CLI); ``JAX_PLATFORMS``
    set by the user wins over ``auto``."""
    import jax
    from jax._src import xla_bridge

    if platform == Platform.gpu or xla_bridge.backends_are_initialized():
        return
    if platform == Platform.auto and os.environ.get("JAX_PLATFORMS"):
        return
    jax.config.update("jax_platforms", "cpu")
