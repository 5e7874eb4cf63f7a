"""``cooptele tune TUNE --out DIR``: tune traced gains by gradient through the closed loop."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from cooptele.cli.common import err, fail, prepare_out


class TuneProgress:
    """rich progress bar over the optimizer steps, with the objective and ETA."""

    def __init__(self, bar: Progress, name: str):
        self.bar, self.name, self.task = bar, name, None

    def start(self, total: int, done: int) -> None:
        self.task = self.bar.add_task(self.name, total=total, completed=done,
                                      info=f"{done} resumed" if done else "compiling")

    def advance(self, row: dict) -> None:
        self.bar.update(self.task, advance=1, info=f"J {row['objective']:.4g}  |g| {row['grad_norm']:.2g}  "
                                                   f"window {row['window']}")


def tune(
    tune_file: Annotated[Path, typer.Argument(help="tune YAML, e.g. configs/tune/stressed.yaml")],
    out: Annotated[Path, typer.Option("--out", "-o", help="output folder (resumes if it holds this tune run)")],
    steps: Annotated[int | None, typer.Option(min=1, help="optimizer steps (overrides the file)")] = None,
    stop_after: Annotated[int | None, typer.Option(min=1, help="stop after this many steps, as a kill "
                                                      "would (resume with the same command)")] = None,
) -> None:
    """Tune gains by gradient on Monte Carlo windows; validate, compare with black-box search."""
    import jax

    from cooptele.config import ConfigError
    from cooptele.tune import load_tune, run

    try:
        tn = load_tune(tune_file, {"optimizer.steps": steps} if steps is not None else None)
    except ConfigError as e:
        raise fail(e) from None
    prepare_out(out)
    jax.config.update("jax_enable_x64", tn.base.precision == "float64")
    cols = (TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
            TextColumn("{task.fields[info]}"), TimeElapsedColumn(), TimeRemainingColumn())
    try:
        with Progress(*cols, console=err) as bar:
            rep = run(tn, out, progress=TuneProgress(bar, tn.spec.name), stop_after=stop_after)
    except ConfigError as e:
        raise fail(e) from None
    if rep is None:
        err.print(f"stopped after {stop_after} steps; checkpoint in {out} (resume with the same command)")
        return
    err.print(f"winner on the validation set: {rep['winner']}; wrote {out}/tuned.yaml, history.parquet, "
              "validation.parquet, report.md, report.json, tuning.png", highlight=False)
