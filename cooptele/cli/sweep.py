"""``cooptele sweep SWEEP --out DIR``: a Monte Carlo batch or grid on the batch engine."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from cooptele.cli.common import err, fail, prepare_out


class SweepProgress:
    """rich progress bar with samples per second and ETA; remembers what was computed and
    what was resumed, for the closing line."""

    def __init__(self, bar: Progress, name: str):
        self.bar, self.name, self.task = bar, name, None
        self.resumed = self.computed = 0
        self.seconds = 0.0
        self.split = None

    def start(self, total: int, done: int) -> None:
        self.resumed = done
        self.task = self.bar.add_task(f"{self.name}", total=total, completed=done,
                                      rate=f"{done} resumed" if done else "")

    def advance(self, n: int, seconds: float) -> None:
        self.computed += n
        self.seconds += seconds
        self.bar.update(self.task, advance=n, rate=f"{n / max(seconds, 1e-9):,.0f} samples/s")

    def timing(self, t: dict) -> None:
        """The engine's split of its time (timing.json), for the closing line."""
        self.split = t

    def summary(self) -> str:
        """One line: computed samples and their throughput (compile included) with the split
        of that time, resumed ones."""
        parts = []
        if self.computed:
            split = ""
            if self.split:
                t = self.split
                split = (f": set-up {t['setup_s']:.1f} s, trace {t['lower_s']:.1f} s, compile {t['compile_s']:.1f} s, "
                         f"run {t['run_s']:.1f} s, results {t['fetch_s'] + t['write_s']:.1f} s")
            parts.append(f"{self.computed} samples computed in {self.seconds:.1f} s "
                         f"({self.computed / max(self.seconds, 1e-9):,.1f} samples/s, compile included{split})")
        if self.resumed:
            parts.append(f"{self.resumed} resumed from the chunks already written")
        return "; ".join(parts) or "nothing to compute"


def sweep(
    sweep_file: Annotated[Path, typer.Argument(help="sweep YAML, e.g. configs/sweeps/offsets_mc.yaml")],
    out: Annotated[Path, typer.Option("--out", "-o", help="output folder (resumes if it holds this sweep)")],
    chunk: Annotated[Optional[int], typer.Option(min=1, max=1_048_576, help="samples per stored chunk (overrides the file)")] = None,
    lanes: Annotated[Optional[int], typer.Option(min=1, max=1_048_576, help="compiled vmap width (overrides the file)")] = None,
    coordinator: Annotated[Optional[str], typer.Option(help="multi-host: coordinator host:port (jax.distributed)")] = None,
    num_processes: Annotated[int, typer.Option(min=1, help="multi-host: number of processes")] = 1,
    process_id: Annotated[int, typer.Option(min=0, help="multi-host: this process's index")] = 0,
) -> None:
    """Run a sweep / Monte Carlo batch; killed runs resume with the same command."""
    import jax

    if coordinator:  # before anything touches a JAX backend
        jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes, process_id=process_id)
        num_processes, process_id = jax.process_count(), jax.process_index()
        jax.config.update("jax_default_device", jax.local_devices()[0])  # each host computes on its own devices
    from cooptele.batch import load_sweep, run
    from cooptele.config import ConfigError

    try:
        sw = load_sweep(sweep_file, chunk, lanes)
    except ConfigError as e:
        raise fail(e) from None
    prepare_out(out)
    jax.config.update("jax_enable_x64", sw.base.precision == "float64")
    cols = (TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
            TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TimeRemainingColumn())
    t0 = time.perf_counter()
    try:
        with Progress(*cols, console=err) as bar:
            prog = SweepProgress(bar, sw.spec.name)
            res = run(sw, out, process_index=process_id, process_count=num_processes, progress=prog,
                      log=lambda msg: err.print(f"[yellow]note[/yellow] {msg}", highlight=False))
    except ConfigError as e:
        raise fail(e) from None
    err.print(prog.summary(), highlight=False)
    if res is None:
        err.print(f"process {process_id}: chunks written to {out}; process 0 merges")
        return
    import pandas as pd

    from cooptele.reports.tables import report_hint, sweep_tables

    summ = pd.read_csv(out / "summary.csv")
    err.print(sweep_tables(summ, f"{sw.spec.name}: {sw.total} samples in {time.perf_counter() - t0:.1f} s",
                           sw.spec.mode), crop=False)
    extra = ", timeseries.parquet" if sw.spec.timeseries is not None else ""
    err.print(f"wrote {out}/results.parquet{extra}, summary.csv, summary.json, versions.json, memory.json, timing.json",
              highlight=False)
    err.print(report_hint(out), highlight=False)


