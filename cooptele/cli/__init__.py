"""Command line of cooptele: ``fly``, ``mission``, ``study``, ``sweep`` (``cooptele --help``)."""

from __future__ import annotations

import typer

from cooptele.cli import fly, mission, study, sweep

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="cooptele: cooperative aerial tele-manipulation, simulated in JAX/MJX.")
app.command("fly")(fly.fly)
app.command("mission")(mission.mission)
app.command("study")(study.study)
app.command("sweep")(sweep.sweep)

__all__ = ["app"]
