"""``cooptele report RUN_DIR``: the notebook of the run's kind executed on it, as one
self-contained HTML file (``RUN_DIR/report.html``, beside the executed ``report.ipynb``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from cooptele.cli.common import err, fail
from cooptele.errors import ConfigError


def report(
    run_dir: Annotated[Path, typer.Argument(help="a run folder of fly, mission, study or sweep")],
    notebook: Annotated[Optional[str], typer.Option(help="another notebook of notebooks/ on RUN_DIR, e.g. gain_study")] = None,
    out: Annotated[Optional[Path], typer.Option("--out", "-o", help="the HTML file (default RUN_DIR/report.html)")] = None,
    code: Annotated[bool, typer.Option("--code", help="show the notebook's code cells in the HTML")] = False,
) -> None:
    """Write a run folder's HTML report (its notebook executed, figures embedded)."""
    from cooptele.reports import report as rp

    try:
        nb, params = rp.plan(run_dir, notebook)
    except ConfigError as e:
        raise fail(e) from None
    if out is not None and (out.suffix != ".html" or not out.parent.is_dir()):
        raise fail(ConfigError(f"--out {out}: must be an .html file in an existing folder"))
    err.print(f"executing {nb.name} on {run_dir} ({', '.join(f'{k}={v!r}' for k, v in params.items())})",
              highlight=False)
    try:
        html = rp.write_report(run_dir, notebook, out, code)
    except rp.CellFailed as e:
        err.print(f"[red]report failed[/red] {e}", highlight=False)
        raise typer.Exit(1) from None
    err.print(f"wrote {html}", highlight=False)
