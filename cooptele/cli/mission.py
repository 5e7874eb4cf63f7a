"""``cooptele mission CONFIG --out DIR``: one surrogate operator flies the mission of Sec. IV.

Writes ``trajectory.npz``, ``config.yaml``, ``metrics.json``, Figs 6-8 and Fig. 9-like
figures.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer

from cooptele.cli.common import PLATFORM_HELP, Platform, choose_platform, err, fail, load, prepare_out, progress
from cooptele.errors import ConfigError


def _setup(config: Path, overrides, time_limit, platform=Platform.auto):
    cfg = load(config, overrides)
    choose_platform(platform)
    import jax

    jax.config.update("jax_enable_x64", cfg.precision == "float64")
    from cooptele.sim import build
    from cooptele.sim import mission as ms

    s = build.setup(cfg, 1.0)  # the scripted reference is not used
    mp = ms.mission_params(cfg, time_limit)
    return cfg, s, mp


def mission(
    config: Annotated[Path, typer.Argument(help="scenario YAML, e.g. configs/paper.yaml")],
    out: Annotated[Path, typer.Option("--out", "-o", help="output folder")] = Path("runs/mission"),
    overrides: Annotated[Optional[list[str]], typer.Option("--set", help="KEY=VALUE override, repeatable")] = None,
    feedback: Annotated[bool, typer.Option("--feedback/--no-feedback", help="haptic feedback on the master (off: the "
                                           "obstacle and tracking forces; the centring spring stays)")] = True,
    seed: Annotated[Optional[int], typer.Option(min=0, help="draw the subject, its noise, the contact offsets and the plant's random effects from this seed; default: the mean subject, the config's contacts.offsets (nominal when absent), noise key 0, plant.seed")] = None,
    time_limit: Annotated[Optional[float], typer.Option(min=0.01, max=3600, help="s, mission time limit (default: flight.duration)")] = None,
    chunk: Annotated[float, typer.Option(min=0.01, max=600, help="s of simulated time per progress update")] = 5.0,
    figures: Annotated[bool, typer.Option(help="write the figures")] = True,
    platform: Annotated[Platform, typer.Option(help=PLATFORM_HELP)] = Platform.auto,
) -> None:
    """Fly the teleoperated mission with one surrogate operator."""
    cfg, s, mp = _setup(config, overrides, time_limit, platform)
    import jax
    import jax.numpy as jnp

    from cooptele import programs
    from cooptele.master import operator as op
    from cooptele.reports import mission_figures as mf
    from cooptele.sim import mission as ms
    from cooptele.sim import cohort as ch

    if not feedback:
        mp = mp.replace(feedback=ms.information_off(mp.feedback))
    if seed is None:
        subject = op.mean_subject(cfg.operator.to_params(mp.env))
        subject = jax.tree.map(lambda x: x.astype(mp.object_radii.dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x, subject)
        sample, key = s.sample(), jax.random.PRNGKey(0)
    else:
        c = ch.draw_cohort(cfg, mp, 1, seed)
        subject, sample, key = ch.take(c.subject, 0), ch.take(c.sample, 0), c.key[0]
    start = programs.Program(ms.mission_start, "mission.start")
    advance = programs.Program(ms.mission_advance, "mission.advance")
    t_c = s.t_control
    per = max(1, int(round(chunk / t_c)))
    logs = []
    t0 = time.perf_counter()
    ep, carry = start(s.model, s.params, mp, sample, subject, key)
    if not bool(carry.active):  # an invalid start: refused before the flight, nothing written
        d0 = float(carry.source.mis.start_clearance)
        raise fail(ConfigError(f"environment: the team starts {d0:.3f} m from an obstacle, less than "
                               f"environment.start_clearance = {float(mp.env.start_clearance):g} m; move "
                               "initial.position or the boxes, or draw other contact offsets (--seed)"))
    prepare_out(out)
    with progress() as bar:
        task = bar.add_task(f"mission {cfg.name} (first chunk compiles)", total=mp.periods, info="")
        for k0 in range(0, mp.periods, per):
            k1 = min(k0 + per, mp.periods)
            carry, log = advance(ep, carry, jnp.arange(k0, k1))
            logs.append(jax.device_get(log))
            bar.update(task, completed=k1, info=f"t = {k1 * t_c:5.1f} s", description=f"mission {cfg.name}")
            if not bool(carry.active):
                bar.update(task, completed=mp.periods)
                break
    wall = time.perf_counter() - t0
    log = jax.tree.map(lambda *xs: np.concatenate(xs), *logs)
    met = ms.metrics_dict(ms.finalize(carry, s.params, mp), cfg)
    met["feedback"] = feedback
    met["seed"] = seed
    met["wall_time_s"] = wall
    met["time_limit_s"] = mp.periods * t_c
    met["contact_offsets_m"] = np.asarray(sample.offsets).tolist()
    met["subject"] = {k: np.asarray(v).tolist() for k, v in subject.__dict__.items()}
    arrays = ms.log_arrays(log)
    from cooptele.reports.output import write_flight

    written = write_flight(out, arrays, cfg, met, figures)
    if figures:
        written += mf.write_mission(arrays, cfg, out, met, feedback)

    from cooptele.reports.tables import metric_table, report_hint

    items = [(k, met[k]) for k in ("outcome", "t_f_s", "collision_time_s", "collision_part", "collision_obstacle",
                                   "min_clearance_m", "mean_hand_force_N", "mean_feedback_force_N")]
    items += [(k, met["flight"][k]) for k in ("tracking_performance_m", "max_position_error_m", "max_rotor_thrust_N")]
    title = f"mission {cfg.name}, feedback {'on' if feedback else 'off'}: {wall:.1f} s wall"
    err.print(metric_table(title, items), crop=False)
    for p in written:
        err.print(f"wrote {p}", highlight=False)
    err.print(report_hint(out), highlight=False)


