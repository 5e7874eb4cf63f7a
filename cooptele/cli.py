"""Command line: ``cooptele fly CONFIG --out DIR``.

Writes the trajectory (``trajectory.npz``), the resolved config
(``config.yaml``), ``metrics.json`` (named, with units) and the figures.
"""

from __future__ import annotations

import sys
import time
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

app = typer.Typer(add_completion=False, no_args_is_help=True, help=__doc__)
err = Console(stderr=True)


class Offsets(str, Enum):
    config = "config"  # contacts.offsets of the config, nominal when absent
    nominal = "nominal"
    random = "random"  # drawn within contacts.offset_fraction of the object size


def _load(config: Path, overrides: list[str] | None):
    from cooptele.config import ConfigError, load_config, parse_overrides

    try:
        return load_config(config, parse_overrides(overrides))
    except ConfigError as e:
        for line in str(e).splitlines():
            err.print(f"[red]config error[/red] {line}", highlight=False)
        raise typer.Exit(2) from None


@app.callback()
def main() -> None:
    """cooptele: cooperative aerial tele-manipulation, simulated in JAX/MJX."""


@app.command()
def fly(
    config: Annotated[Path, typer.Argument(help="scenario YAML, e.g. configs/paper.yaml")],
    out: Annotated[Path, typer.Option("--out", "-o", help="output folder")] = Path("runs/flight"),
    overrides: Annotated[Optional[list[str]], typer.Option("--set", help="KEY=VALUE override, repeatable")] = None,
    offsets: Annotated[Offsets, typer.Option(help="true contact offsets")] = Offsets.config,
    seed: Annotated[int, typer.Option(help="PRNG seed for --offsets random")] = 0,
    chunk: Annotated[float, typer.Option(help="s of simulated time per progress update")] = 4.0,
    figures: Annotated[bool, typer.Option(help="write the figures")] = True,
) -> None:
    """Fly one sample of a scenario and write trajectory, metrics and figures."""
    cfg = _load(config, overrides)
    import jax

    jax.config.update("jax_enable_x64", cfg.precision == "float64")
    import jax.numpy as jnp
    import numpy as np

    from cooptele.model.geometry import sample_offsets
    from cooptele.reports import figures as figs
    from cooptele.sim import build, loop
    from cooptele.sim import metrics as mx

    out.mkdir(parents=True, exist_ok=True)
    s = build.setup(cfg)
    n = cfg.vehicles.count
    if offsets == Offsets.random:
        off = sample_offsets(jax.random.key(seed), n, cfg.contacts.offset_fraction * cfg.object.characteristic_size)
    elif offsets == Offsets.nominal:
        off = np.zeros((n, 2))
    else:
        off = None
    sample = s.sample(off)

    start = jax.jit(loop.start)
    advance = jax.jit(loop.advance, static_argnames="record")
    per = max(1, int(round(chunk / s.t_control)))
    logs = []
    t0 = time.perf_counter()
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.fields[simt]}"),
                  TimeElapsedColumn(), TimeRemainingColumn(), console=err, transient=False) as bar:
        task = bar.add_task(f"flying {cfg.name} (first chunk compiles)", total=s.steps, simt="")
        m, grasp, carry = start(s.model, s.params, sample)
        for k0 in range(0, s.steps, per):
            k1 = min(k0 + per, s.steps)
            carry, log = advance(m, s.params, grasp, carry, jnp.arange(k0, k1), s.ref_p[k0:k1], s.ref_v[k0:k1])
            logs.append(jax.device_get(log))
            bar.update(task, completed=k1, simt=f"t = {k1 * s.t_control:5.1f} s", description=f"flying {cfg.name}")
    wall = time.perf_counter() - t0
    log = jax.tree.map(lambda *xs: np.concatenate(xs), *logs)
    met = mx.to_dict(mx.finalize(carry.acc, s.t_control))
    met["wall_time_s"] = wall
    met["team_radius_m"] = figs.team_radius(cfg)
    met["contact_offsets_m"] = np.asarray(sample.offsets).tolist()

    from cooptele.reports.output import write_flight

    arrays = {k: np.asarray(v) for k, v in log.__dict__.items()}
    written = write_flight(out, arrays, cfg, met, figures)

    table = Table(title=f"{cfg.name}: {s.steps * s.t_control:.1f} s flown in {wall:.1f} s wall")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for key in ("max_position_error_m", "tracking_performance_m", "max_attitude_error_deg",
                "saturation_count", "max_rotor_thrust_N", "diverged"):
        table.add_row(key, f"{met[key]:.4g}" if isinstance(met[key], float) else str(met[key]))
    for name, v in met["violation_fraction"].items():
        table.add_row(f"violated {name}", f"{v['value']:.3%}")
    err.print(table)
    for p in written:
        err.print(f"wrote {p}", highlight=False)
    if met["diverged"]:
        raise typer.Exit(1)


class _SweepProgress:
    """rich progress bar with samples per second and ETA."""

    def __init__(self, bar: Progress, name: str):
        self.bar, self.name, self.task = bar, name, None

    def start(self, total: int, done: int) -> None:
        self.task = self.bar.add_task(f"{self.name}", total=total, completed=done, rate="")

    def advance(self, n: int, seconds: float) -> None:
        self.bar.update(self.task, advance=n, rate=f"{n / max(seconds, 1e-9):,.0f} samples/s")


@app.command()
def sweep(
    sweep_file: Annotated[Path, typer.Argument(help="sweep YAML, e.g. configs/sweeps/offsets_mc.yaml")],
    out: Annotated[Path, typer.Option("--out", "-o", help="output folder (resumes if it holds this sweep)")],
    chunk: Annotated[Optional[int], typer.Option(help="samples per stored chunk (overrides the file)")] = None,
    lanes: Annotated[Optional[int], typer.Option(help="compiled vmap width (overrides the file)")] = None,
    coordinator: Annotated[Optional[str], typer.Option(help="multi-host: coordinator host:port (jax.distributed)")] = None,
    num_processes: Annotated[int, typer.Option(help="multi-host: number of processes")] = 1,
    process_id: Annotated[int, typer.Option(help="multi-host: this process's index")] = 0,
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
        for line in str(e).splitlines():
            err.print(f"[red]config error[/red] {line}", highlight=False)
        raise typer.Exit(2) from None
    jax.config.update("jax_enable_x64", sw.base.precision == "float64")
    cols = (TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
            TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TimeRemainingColumn())
    t0 = time.perf_counter()
    try:
        with Progress(*cols, console=err) as bar:
            res = run(sw, out, process_index=process_id, process_count=num_processes,
                      progress=_SweepProgress(bar, sw.spec.name))
    except ConfigError as e:
        err.print(f"[red]config error[/red] {e}", highlight=False)
        raise typer.Exit(2) from None
    if res is None:
        err.print(f"process {process_id}: chunks written to {out}; process 0 merges")
        return
    import pandas as pd

    summ = pd.read_csv(out / "summary.csv")
    table = Table(title=f"{sw.spec.name}: {sw.total} samples in {time.perf_counter() - t0:.1f} s")
    show = ["point"] + [c for c in summ.columns if c.startswith("grid.")] + [
        "failure_rate", "max_position_error_m.mean", "max_position_error_m.q95", "tracking_performance_m.mean",
        "max_attitude_error_deg.mean",  # mode: reference
        "completed_rate", "collided_rate", "t_f_s.mean", "flight.tracking_performance_m.mean"]  # mode: mission
    show = [c for c in show if c in summ.columns]
    for c in show:
        table.add_column(c, justify="right")
    for _, row in summ.iterrows():
        table.add_row(*[f"{row[c]:.4g}" if isinstance(row[c], float) else str(row[c]) for c in show])
    err.print(table)
    extra = ", timeseries.parquet" if sw.spec.timeseries is not None else ""
    err.print(f"wrote {out}/results.parquet{extra}, summary.csv, summary.json, versions.json, memory.json",
                    highlight=False)


from cooptele import mission_cli  # noqa: E402

mission_cli.register(app)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(app())
