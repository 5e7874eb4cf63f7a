"""``cooptele study CONFIG --subjects N --out DIR``: a population of surrogate operators,
each flying the mission with and without haptic feedback (same subject, noise and contact
offsets), beside the paper's Table I.

A mission sweep on the batch engine (the scenario's feedback at grid point 0; at point 1
the information forces (24)-(26) off, the device's centring spring (22) kept, or the
terms named by ``--off``; the same Parquet chunks, resume and fingerprint as every sweep), then
``table.md``, ``table.json``, ``subjects.csv`` and ``study.png`` from its rows.
"""

from __future__ import annotations

import csv
import io
import json
import sys
import time
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from cooptele.cli.common import err, fail, load, prepare_out
from cooptele.cli.sweep import SweepProgress
from cooptele.errors import ConfigError
from cooptele.fileio import atomic_write_text


def study(
    config: Annotated[Path, typer.Argument(help="scenario YAML, e.g. configs/mission.yaml")],
    subjects: Annotated[int, typer.Option("--subjects", "-n", min=1, max=10_000_000, help="number of surrogate operators")] = 32,
    out: Annotated[Path, typer.Option("--out", "-o", help="output folder (resumes if it holds this study)")] = Path("runs/study"),
    overrides: Annotated[Optional[list[str]], typer.Option("--set", help="KEY=VALUE override, repeatable")] = None,
    seed: Annotated[int, typer.Option(min=0, help="population seed")] = 0,
    chunk: Annotated[int, typer.Option(min=1, max=1_048_576, help="missions per stored chunk")] = 64,
    lanes: Annotated[int, typer.Option(min=1, max=1_048_576, help="compiled vmap width")] = 16,
    time_limit: Annotated[Optional[float], typer.Option(min=0.01, max=3600, help="s, mission time limit (default: flight.duration)")] = None,
    off: Annotated[Optional[list[str]], typer.Option("--off", help="a term of (21) the feedback-off arm switches off, "
                                                     "repeatable: obstacle, tracking (the default: both), centring")] = None,
) -> None:
    """A population flown with and without haptic feedback, beside the paper's Table I."""
    load(config, overrides)  # a bad scenario or override: one line per mistake, before anything else
    import jax

    from cooptele.batch import run, study_sweep
    from cooptele.batch.spec import INFORMATION_TERMS
    from cooptele.config import parse_overrides
    from cooptele.reports import mission_figures as mf
    from cooptele.reports.study import PAPER, study_rows, summarise, table_markdown

    try:
        sw = study_sweep(config, subjects, seed=seed, chunk=chunk, lanes=lanes, time_limit=time_limit,
                         overrides=parse_overrides(overrides), off=tuple(off) if off else INFORMATION_TERMS)
    except ConfigError as e:
        raise fail(e) from None
    prepare_out(out)
    jax.config.update("jax_enable_x64", sw.base.precision == "float64")
    cols = (TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
            TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TimeRemainingColumn())
    t0 = time.perf_counter()
    try:
        with Progress(*cols, console=err) as bar:
            prog = SweepProgress(bar, "study (missions, both arms)")
            res = run(sw, out, progress=prog, log=lambda msg: err.print(f"[yellow]note[/yellow] {msg}", highlight=False))
    except ConfigError as e:
        raise fail(e) from None
    err.print(prog.summary(), highlight=False)
    wall = time.perf_counter() - t0
    rows = study_rows(res)
    summary = summarise(rows)
    command = "cooptele study " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else f"cooptele study {config} --subjects {subjects}"
    info = {"subjects": subjects, "seed": seed, "time limit s": round(sw.configs[0].flight.duration
                                                                      if time_limit is None else time_limit, 3),
            "wall s": round(wall, 1), "config": str(config),
            "feedback off": ", ".join(off or INFORMATION_TERMS) + " off"}  # fmt: skip
    atomic_write_text(out / "table.md", table_markdown(summary, command, info))
    atomic_write_text(out / "table.json", json.dumps({"command": command, "info": info, "paper": PAPER, "ours": summary},
                                                     indent=2))
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(out / "subjects.csv", buf.getvalue())
    mf.study_figure(rows, out / "study.png")

    from cooptele.reports.tables import report_hint, study_table

    err.print(study_table(summary, f"{subjects} subjects x (feedback on, off) in {wall:.0f} s wall"), crop=False)
    err.print(f"wrote {out}/table.md, table.json, subjects.csv, study.png, results.parquet, summary.csv", highlight=False)
    err.print(report_hint(out), highlight=False)
