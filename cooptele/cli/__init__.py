"""Command line of cooptele: ``fly``, ``mission``, ``study``, ``sweep``, ``tune``, ``report``,
``render`` (``cooptele --help``).

``main`` is the ``cooptele`` command: every mistake in its input (a bad option, a bad
config or sweep file, an output folder that cannot be made) ends in one line naming the
file, key or argument and the rule, exit code 2, before any compile.
"""

from __future__ import annotations

import sys

import typer
from typer._click.exceptions import UsageError
from typer.exceptions import Abort

from cooptele.cli import fly, mission, render, report, study, sweep, tune
from cooptele.cli.common import err
from cooptele.errors import ConfigError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="cooptele: cooperative aerial tele-manipulation, simulated in JAX/MJX.")
app.command("fly")(fly.fly)
app.command("mission")(mission.mission)
app.command("study")(study.study)
app.command("sweep")(sweep.sweep)
app.command("tune")(tune.tune)
app.command("report")(report.report)
app.command("render")(render.render)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns its exit code."""
    try:
        code = typer.main.get_command(app).main(args=argv, prog_name="cooptele", standalone_mode=False)
    except UsageError as e:
        where = f" ({e.ctx.command_path})" if e.ctx is not None else ""
        err.print(f"[red]error[/red] {' '.join(e.format_message().split())}{where}; see --help", highlight=False)
        return 2
    except Abort:
        err.print("aborted", highlight=False)
        return 130
    except ConfigError as e:  # raised outside a command's own handling
        for line in str(e).splitlines():
            err.print(f"[red]config error[/red] {line}", highlight=False)
        return 2
    return int(code or 0)


__all__ = ["app", "main"]

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
