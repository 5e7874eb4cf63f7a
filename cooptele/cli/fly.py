"""``cooptele fly CONFIG --out DIR``: one scripted flight.

Writes the trajectory (``trajectory.npz``), the resolved config (``config.yaml``: its
``contacts.offsets`` those flown, so that ``fly config.yaml`` flies the same flight),
``metrics.json`` (named, with units) and the figures.
"""

from __future__ import annotations

import time
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer

from cooptele.cli.common import PLATFORM_HELP, Platform, choose_platform, err, load, prepare_out, progress


class Offsets(str, Enum):
    config = "config"  # contacts.offsets of the config, nominal when absent
    nominal = "nominal"
    random = "random"  # drawn within contacts.offset_fraction of the object size


def fly(
    config: Annotated[Path, typer.Argument(help="scenario YAML, e.g. configs/paper.yaml")],
    out: Annotated[Path, typer.Option("--out", "-o", help="output folder")] = Path("runs/flight"),
    overrides: Annotated[Optional[list[str]], typer.Option("--set", help="KEY=VALUE override, repeatable")] = None,
    offsets: Annotated[Offsets, typer.Option(help="true contact offsets")] = Offsets.config,
    seed: Annotated[int, typer.Option(min=0, help="PRNG seed for --offsets random (the plant's random effects: plant.seed)")] = 0,
    chunk: Annotated[float, typer.Option(min=0.01, max=600, help="s of simulated time per progress update")] = 4.0,
    figures: Annotated[bool, typer.Option(help="write the figures")] = True,
    platform: Annotated[Platform, typer.Option(help=PLATFORM_HELP)] = Platform.auto,
) -> None:
    """Fly one sample of a scenario and write trajectory, metrics and figures."""
    cfg = load(config, overrides)
    choose_platform(platform)
    import jax

    jax.config.update("jax_enable_x64", cfg.precision == "float64")
    import jax.numpy as jnp
    import numpy as np

    from cooptele import programs
    from cooptele.model.geometry import sample_offsets
    from cooptele.reports import figures as figs
    from cooptele.sim import build, loop
    from cooptele.sim import metrics as mx

    prepare_out(out)
    s = build.setup(cfg)
    n = cfg.vehicles.count
    if offsets == Offsets.random:
        off = sample_offsets(jax.random.key(seed), n, cfg.contacts.offset_fraction * cfg.object.characteristic_size)
    elif offsets == Offsets.nominal:
        off = np.zeros((n, 2))
    else:
        off = None
    sample = s.sample(off)
    if off is not None:  # the config written beside the flight says which contacts it flew
        from cooptele.config import validate

        cfg = validate(cfg.model_dump(), {"contacts.offsets": None if offsets == Offsets.nominal
                                          else np.asarray(off).tolist()})

    start = programs.Program(loop.start, "fly.start")
    advance = programs.Program(loop.advance, "fly.advance")
    per = max(1, int(round(chunk / s.t_control)))
    logs = []
    t0 = time.perf_counter()
    with progress() as bar:
        task = bar.add_task(f"flying {cfg.name} (first chunk compiles)", total=s.steps, info="")
        ep, carry = start(s.model, s.params, sample)
        for k0 in range(0, s.steps, per):
            k1 = min(k0 + per, s.steps)
            carry, log = advance(ep, carry, jnp.arange(k0, k1), s.ref_p[k0:k1], s.ref_v[k0:k1])
            logs.append(jax.device_get(log))
            bar.update(task, completed=k1, info=f"t = {k1 * s.t_control:5.1f} s", description=f"flying {cfg.name}")
    wall = time.perf_counter() - t0
    log = jax.tree.map(lambda *xs: np.concatenate(xs), *logs)
    met = mx.to_dict(loop.finalize(carry, s.params))
    met["wall_time_s"] = wall
    met["team_radius_m"] = figs.team_radius(cfg)
    met["contact_offsets_m"] = np.asarray(sample.offsets).tolist()

    from cooptele.reports.output import write_flight

    arrays = {k: np.asarray(v) for k, v in log.__dict__.items()}
    written = write_flight(out, arrays, cfg, met, figures)

    from cooptele.reports.tables import metric_table, report_hint

    items = [(key, met[key]) for key in ("outcome", "max_position_error_m", "tracking_performance_m",
                                         "max_attitude_error_deg", "saturation_count", "max_rotor_thrust_N",
                                         "max_infeasible_run_s")]
    items += [(f"violated {name}", f"{v['value']:.3%}") for name, v in met["violation_fraction"].items()]
    err.print(metric_table(f"{cfg.name}: {s.steps * s.t_control:.1f} s flown in {wall:.1f} s wall", items), crop=False)
    for p in written:
        err.print(f"wrote {p}", highlight=False)
    err.print(report_hint(out), highlight=False)
    if met["outcome"] != "COMPLETED":  # say why the exit code is 1
        why = (f"diverged at t = {met['diverged_time_s']:.2f} s (position error beyond "
               f"flight.divergence_error = {cfg.flight.divergence_error:g} m)" if met["diverged"] else
               f"the allocation was infeasible for {met['max_infeasible_run_s']:.2f} s in a row")
        err.print(f"[red]verdict {met['outcome']}[/red]: {why}", highlight=False)
        raise typer.Exit(1)


