"""Commands of the teleoperated mission, registered on the ``cooptele`` app:

* ``cooptele mission CONFIG --out DIR``: one operator flies the mission of Sec. IV;
  writes ``trajectory.npz``, ``config.yaml``, ``metrics.json``, Figs 6-8 and Fig. 9-like
  figures.
* ``cooptele study CONFIG --subjects N --out DIR``: N surrogate operators, each with
  and without haptic feedback (same subject, same noise, same contact offsets), in
  vmapped chunks; prints our numbers beside the paper's Table I and writes
  ``table.md``, ``table.json`` and ``subjects.csv``.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

err = Console(stderr=True)

# The paper's Table I (10 subjects, HIL): failure fraction; mean (std) over successful trials.
PAPER = {
    "on": {"failure": 0.10, "t_f": (26.88, 5.21), "tracking": (0.134, 0.038)},
    "off": {"failure": 0.20, "t_f": (27.82, 3.92), "tracking": (0.172, 0.038)},
}


# --------------------------------------------------------------------------- statistics


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion k/n."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, mid - half), min(1.0, mid + half))


def bootstrap_mean(x, n_boot: int = 4000, seed: int = 0) -> tuple[float, float]:
    """95 % percentile-bootstrap interval of the mean."""
    x = np.asarray(x, float)
    if len(x) < 2:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, len(x), (n_boot, len(x)))].mean(1)
    return tuple(float(v) for v in np.percentile(means, [2.5, 97.5]))


def summarise(rows: list[dict]) -> dict:
    """Per arm: counts, failure (collision) rate with Wilson CI, t_f and tracking over
    completed trials (mean, std, bootstrap CI of the mean); paired on-off differences."""
    out = {}
    for arm in ("on", "off"):
        r = [x for x in rows if x["feedback"] == arm]
        n = len(r)
        col = sum(x["collided"] for x in r)
        comp = [x for x in r if x["completed"]]
        tf = np.array([x["t_f_s"] for x in comp])
        tp = np.array([x["tracking_performance_m"] for x in comp])

        def stat(v):
            if len(v) == 0:
                return {"mean": None, "std": None, "ci95": [None, None], "n": 0}
            return {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if len(v) > 1 else None,
                    "ci95": list(bootstrap_mean(v)), "n": int(len(v))}  # fmt: skip

        out[arm] = {
            "subjects": n,
            "completed": len(comp),
            "collided": int(col),
            "diverged": int(sum(x["diverged"] for x in r)),
            "incomplete_time_limit": int(sum(x["timed_out"] for x in r)),
            "failure_rate": col / n if n else None,
            "failure_ci95": list(wilson(col, n)),
            "not_completed_rate": (n - len(comp)) / n if n else None,
            "not_completed_ci95": list(wilson(n - len(comp), n)),
            "t_f_s": stat(tf),
            "tracking_performance_m": stat(tp),
            "mean_hand_force_N": stat(np.array([x["mean_hand_force_N"] for x in comp])),
            "min_clearance_m": stat(np.array([x["min_clearance_m"] for x in r])),
        }
    on = {x["subject"]: x for x in rows if x["feedback"] == "on"}
    off = {x["subject"]: x for x in rows if x["feedback"] == "off"}
    both = [s for s in on if s in off and on[s]["completed"] and off[s]["completed"]]
    paired = {"n": len(both)}
    for key in ("t_f_s", "tracking_performance_m"):
        d = np.array([on[s][key] - off[s][key] for s in both])
        paired[key] = {"mean": float(d.mean()) if len(d) else None, "ci95": list(bootstrap_mean(d)) if len(d) > 1 else [None, None]}
    out["paired_on_minus_off"] = paired
    return out


def _fmt(v, nd=3):
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{nd}f}"


def table_markdown(summary: dict, command: str, info: dict) -> str:
    lines = [
        "# Haptic feedback study (surrogate operators) beside the paper's Table I",
        "",
        f"Command: `{command}`",
        "",
        ", ".join(f"{k}: {v}" for k, v in info.items()),
        "",
        "| quantity | paper, feedback on | ours, feedback on | paper, feedback off | ours, feedback off |",
        "| --- | --- | --- | --- | --- |",
    ]

    def ours_rate(a, key, ci):
        return f"{100 * a[key]:.1f} % [{100 * a[ci][0]:.1f}, {100 * a[ci][1]:.1f}]"

    def ours_stat(a, key, nd):
        s = a[key]
        if s["n"] == 0:
            return "– (no completed trial)"
        return f"{_fmt(s['mean'], nd)} ({_fmt(s['std'], nd)}), CI95 of mean [{_fmt(s['ci95'][0], nd)}, {_fmt(s['ci95'][1], nd)}], n = {s['n']}"

    on, off = summary["on"], summary["off"]
    lines.append(f"| failure (collision) | 10 % (1/10) | {ours_rate(on, 'failure_rate', 'failure_ci95')} "
                 f"| 20 % (2/10) | {ours_rate(off, 'failure_rate', 'failure_ci95')} |")  # fmt: skip
    lines.append(f"| not completed (any reason) | – | {ours_rate(on, 'not_completed_rate', 'not_completed_ci95')} "
                 f"| – | {ours_rate(off, 'not_completed_rate', 'not_completed_ci95')} |")  # fmt: skip
    lines.append(f"| t_f, s, mean (std) | 26.88 (5.21) | {ours_stat(on, 't_f_s', 2)} | 27.82 (3.92) | {ours_stat(off, 't_f_s', 2)} |")
    lines.append(f"| tracking (1/t_f)∫‖x̃‖dt, m | 0.134 (0.038) | {ours_stat(on, 'tracking_performance_m', 4)} "
                 f"| 0.172 (0.038) | {ours_stat(off, 'tracking_performance_m', 4)} |")  # fmt: skip
    lines.append(f"| mean hand force, N | – | {ours_stat(on, 'mean_hand_force_N', 2)} | – | {ours_stat(off, 'mean_hand_force_N', 2)} |")
    lines.append(f"| min clearance, m | – | {ours_stat(on, 'min_clearance_m', 3)} | – | {ours_stat(off, 'min_clearance_m', 3)} |")
    lines.append("")
    for arm in ("on", "off"):
        a = summary[arm]
        lines.append(f"feedback {arm}: {a['subjects']} subjects, {a['completed']} completed, {a['collided']} collided, "
                     f"{a['diverged']} diverged, {a['incomplete_time_limit']} still flying at the time limit.")  # fmt: skip
    p = summary["paired_on_minus_off"]
    lines.append("")
    lines.append(f"Paired (same subject completed both arms, n = {p['n']}), on − off: "
                 f"t_f {_fmt(p['t_f_s']['mean'], 2)} s CI95 [{_fmt(p['t_f_s']['ci95'][0], 2)}, {_fmt(p['t_f_s']['ci95'][1], 2)}]; "
                 f"tracking {_fmt(p['tracking_performance_m']['mean'], 4)} m CI95 [{_fmt(p['tracking_performance_m']['ci95'][0], 4)}, "
                 f"{_fmt(p['tracking_performance_m']['ci95'][1], 4)}].")  # fmt: skip
    lines.append("")
    lines.append("Failure-rate intervals: Wilson score; mean intervals: percentile bootstrap (4000 resamples). "
                 "t_f and tracking are over completed trials, as in the paper.")  # fmt: skip
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- commands


def _setup(config: Path, overrides, time_limit):
    from cooptele.cli import _load

    cfg = _load(config, overrides)
    import jax

    jax.config.update("jax_enable_x64", cfg.precision == "float64")
    from cooptele.sim import build
    from cooptele.sim import mission as ms

    s = build.setup(cfg, 1.0)  # the scripted reference is not used
    mp = ms.mission_params(cfg, time_limit)
    return cfg, s, mp


def _progress():
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"),
                    TimeElapsedColumn(), TimeRemainingColumn(), console=err, transient=False)  # fmt: skip


def mission(
    config: Annotated[Path, typer.Argument(help="scenario YAML, e.g. configs/paper.yaml")],
    out: Annotated[Path, typer.Option("--out", "-o", help="output folder")] = Path("runs/mission"),
    overrides: Annotated[Optional[list[str]], typer.Option("--set", help="KEY=VALUE override, repeatable")] = None,
    feedback: Annotated[bool, typer.Option("--feedback/--no-feedback", help="haptic feedback on the master")] = True,
    seed: Annotated[Optional[int], typer.Option(help="draw the subject, its noise and the contact offsets from this seed; default: the mean subject, nominal contacts, noise key 0")] = None,
    time_limit: Annotated[Optional[float], typer.Option(help="s, mission time limit (default: flight.duration)")] = None,
    chunk: Annotated[float, typer.Option(help="s of simulated time per progress update")] = 5.0,
    figures: Annotated[bool, typer.Option(help="write the figures")] = True,
) -> None:
    """Fly the teleoperated mission with one surrogate operator."""
    cfg, s, mp = _setup(config, overrides, time_limit)
    import jax
    import jax.numpy as jnp

    from cooptele.master import operator as op
    from cooptele.reports import mission_figures as mf
    from cooptele.sim import mission as ms

    if not feedback:
        mp = mp.replace(feedback=ms.feedback_off(mp.feedback))
    if seed is None:
        subject = op.mean_subject(cfg.operator.to_params(mp.env))
        subject = jax.tree.map(lambda x: x.astype(mp.object_radii.dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x, subject)
        sample, key = s.sample(), jax.random.PRNGKey(0)
    else:
        c = ms.draw_cohort(cfg, mp, 1, seed)
        subject, sample, key = ms.take(c.subject, 0), ms.take(c.sample, 0), c.key[0]
    out.mkdir(parents=True, exist_ok=True)
    start = jax.jit(ms.mission_start)
    advance = jax.jit(ms.mission_advance, static_argnames="record")
    t_c = s.t_control
    per = max(1, int(round(chunk / t_c)))
    logs = []
    t0 = time.perf_counter()
    with _progress() as bar:
        task = bar.add_task(f"mission {cfg.name} (first chunk compiles)", total=mp.periods, info="")
        m, grasp, rigid, carry = start(s.model, s.params, mp, sample, subject, key)
        for k0 in range(0, mp.periods, per):
            k1 = min(k0 + per, mp.periods)
            carry, log = advance(m, s.params, mp, subject, grasp, rigid, carry, jnp.arange(k0, k1))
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

    table = Table(title=f"mission {cfg.name}, feedback {'on' if feedback else 'off'}: {wall:.1f} s wall")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for k in ("outcome", "t_f_s", "collision_time_s", "collision_part", "collision_obstacle", "min_clearance_m",
              "mean_hand_force_N", "mean_feedback_force_N"):  # fmt: skip
        v = met[k]
        table.add_row(k, f"{v:.4g}" if isinstance(v, float) else str(v))
    for k in ("tracking_performance_m", "max_position_error_m", "max_rotor_thrust_N"):
        table.add_row(k, f"{met['flight'][k]:.4g}")
    err.print(table)
    for p in written:
        err.print(f"wrote {p}", highlight=False)


def _study_chunk(out: Path, c0: int, chunk: int) -> Path:
    return out / "chunks" / f"chunk_{c0 // chunk:06d}.json"


def _study_resume(out: Path, cfg, subjects, seed, chunk, periods, overrides) -> dict:
    """Pin the study in ``out/study.json``; return {first subject: rows} of the chunks already
    written (a chunk file that does not parse or holds other subjects is redone)."""
    import hashlib

    from cooptele.batch import store
    from cooptele.config import ConfigError

    body = {"config": json.loads(cfg.model_dump_json()), "subjects": subjects, "seed": seed, "chunk": chunk,
            "periods": periods}
    fp = hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()[:16]
    man = out / "study.json"
    if man.is_file():
        old = json.loads(man.read_text() or "{}")
        if old.get("fingerprint") != fp:
            raise ConfigError(f"--out {out}: this folder holds a different study (fingerprint "
                              f"{old.get('fingerprint', '?')}); choose another folder or delete it")
    else:
        store.atomic_write_text(man, json.dumps({"fingerprint": fp, "subjects": subjects, "seed": seed,
                                                 "chunk": chunk, "overrides": overrides or []}, indent=2))
    (out / "chunks").mkdir(exist_ok=True)
    done = {}
    for c0 in range(0, subjects, chunk):
        path = _study_chunk(out, c0, chunk)
        try:
            rows = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        want = list(range(c0, min(c0 + chunk, subjects)))
        if sorted({r["subject"] for r in rows}) == want and len(rows) == 2 * len(want):
            done[c0] = rows
    return done


def study(
    config: Annotated[Path, typer.Argument(help="scenario YAML, e.g. configs/mission.yaml")],
    subjects: Annotated[int, typer.Option("--subjects", "-n", help="number of surrogate operators")] = 32,
    out: Annotated[Path, typer.Option("--out", "-o", help="output folder")] = Path("runs/study"),
    overrides: Annotated[Optional[list[str]], typer.Option("--set", help="KEY=VALUE override, repeatable")] = None,
    seed: Annotated[int, typer.Option(help="population seed")] = 0,
    chunk: Annotated[int, typer.Option(help="subjects per vmapped chunk (each flown with and without feedback)")] = 16,
    time_limit: Annotated[Optional[float], typer.Option(help="s, mission time limit (default: flight.duration)")] = None,
    segment: Annotated[float, typer.Option(help="s of simulated time per jit call (early stop when all ended)")] = 5.0,
) -> None:
    """A population flown with and without haptic feedback, beside the paper's Table I."""
    import sys

    cfg, s, mp = _setup(config, overrides, time_limit)
    import jax

    from cooptele.reports import mission_figures as mf
    from cooptele.sim import mission as ms

    from cooptele.batch import store
    from cooptele.config import ConfigError

    out.mkdir(parents=True, exist_ok=True)
    try:
        done_rows = _study_resume(out, cfg, subjects, seed, chunk, mp.periods, overrides)
    except ConfigError as e:
        Console(stderr=True).print(f"[red]config error[/red] {e}", highlight=False)
        raise typer.Exit(2) from None
    cohort = ms.draw_cohort(cfg, mp, subjects, seed)
    runner = ms.BatchRunner(s, mp, segment=max(1, int(round(segment / s.t_control))))
    fb_on, fb_off = mp.feedback, ms.feedback_off(mp.feedback)
    parts, obstacles = ms.part_names(cfg), ms.obstacle_names(cfg)
    rows = []
    t0 = time.perf_counter()
    with _progress() as bar:
        task = bar.add_task("study (first chunk compiles)", total=subjects * mp.periods, info="")
        for c0 in range(0, subjects, chunk):
            idx = np.arange(c0, min(c0 + chunk, subjects))
            if c0 in done_rows:  # resumed: this chunk was written by an earlier run
                rows.extend(done_rows[c0])
                bar.update(task, completed=(c0 + len(idx)) * mp.periods)
                continue
            pad = np.concatenate([idx, np.full(chunk - len(idx), idx[-1])])  # one compiled shape
            first = len(rows)
            part = ms.take(cohort, pad)
            both = ms.concat(part, part)
            fbp = ms.stack_feedback([fb_on] * chunk + [fb_off] * chunk)

            def tick(k1, c0=c0, n=len(idx)):
                bar.update(task, completed=c0 * mp.periods + n * k1,
                           info=f"subjects {c0}-{c0 + n - 1}, t = {k1 * s.t_control:5.1f} s")  # fmt: skip

            met = jax.device_get(runner.run(both, fbp, tick))
            bar.update(task, description="study")
            for arm, off in (("on", 0), ("off", chunk)):
                for j, sub in enumerate(idx):
                    g = lambda x: np.asarray(x)[off + j]  # noqa: E731
                    ip, io = int(g(met.collision_part)), int(g(met.collision_obstacle))
                    rows.append({
                        "subject": int(sub), "feedback": arm, "outcome": ms.Outcome(int(g(met.outcome))).name,
                        "completed": bool(g(met.completed)), "collided": bool(g(met.collided)),
                        "diverged": bool(g(met.diverged)), "timed_out": bool(g(met.timed_out)),
                        "t_f_s": float(g(met.t_f_s)), "collision_time_s": float(g(met.collision_time_s)),
                        "collision_part": parts[ip] if ip >= 0 else "", "collision_obstacle": obstacles[io] if io >= 0 else "",
                        "collision_x": float(g(met.collision_point_m)[0]), "collision_y": float(g(met.collision_point_m)[1]),
                        "collision_z": float(g(met.collision_point_m)[2]),
                        "tracking_performance_m": float(g(met.flight.tracking_performance_m)),
                        "max_position_error_m": float(g(met.flight.max_position_error_m)),
                        "max_attitude_error_deg": float(g(met.flight.max_attitude_error_deg)),
                        "max_rotor_thrust_N": float(g(met.flight.max_rotor_thrust_N)),
                        "min_clearance_m": float(g(met.min_clearance_m)), "final_distance_m": float(g(met.final_distance_m)),
                        "mean_hand_force_N": float(g(met.mean_hand_force_N)), "effort_sq_N2s": float(g(met.effort_sq_N2s)),
                        "mean_feedback_force_N": float(g(met.mean_feedback_force_N)),
                        "route": ["over", "left", "right"][int(np.asarray(cohort.subject.route)[sub])],
                        "delay_s": float(np.asarray(cohort.subject.delay)[sub]),
                        "cruise_speed_mps": float(np.asarray(cohort.subject.cruise_speed)[sub]),
                        **{f"violation_{n}": float(v) for n, v in zip(
                            ("cone", "thrust_max", "thrust_min", "fragility", "slip", "pull_off", "twist", "peel"),
                            g(met.flight.violation_fraction))},
                    })  # fmt: skip
            store.atomic_write_text(_study_chunk(out, c0, chunk), json.dumps(rows[first:]))
            bar.update(task, completed=(c0 + len(idx)) * mp.periods)
    wall = time.perf_counter() - t0
    summary = summarise(rows)
    command = "cooptele study " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else f"cooptele study {config} --subjects {subjects}"
    info = {"subjects": subjects, "seed": seed, "chunk": chunk, "time limit s": round(mp.periods * s.t_control, 3),
            "wall s": round(wall, 1), "config": str(config)}  # fmt: skip
    md = table_markdown(summary, command, info)
    (out / "table.md").write_text(md)
    (out / "table.json").write_text(json.dumps({"command": command, "info": info, "paper": PAPER, "ours": summary}, indent=2))
    import csv

    with open(out / "subjects.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    written = [out / "table.md", out / "table.json", out / "subjects.csv"]
    try:
        import pandas as pd

        pd.DataFrame(rows).to_parquet(out / "subjects.parquet")
        written.append(out / "subjects.parquet")
    except Exception:  # no parquet engine installed: the CSV is the per-subject table
        pass
    mf.study_figure(rows, out / "study.png")
    written.append(out / "study.png")

    table = Table(title=f"{subjects} subjects x (feedback on, off) in {wall:.0f} s wall")
    table.add_column("")
    for col in ("paper on", "ours on", "paper off", "ours off"):
        table.add_column(col, justify="right")

    def rate(a):
        lo, hi = a["failure_ci95"]
        return f"{100 * a['failure_rate']:.1f} % [{100 * lo:.0f}, {100 * hi:.0f}]"

    def st(a, k, nd):
        x = a[k]
        return "–" if x["n"] == 0 else f"{_fmt(x['mean'], nd)} ({_fmt(x['std'], nd)}) [{_fmt(x['ci95'][0], nd)}, {_fmt(x['ci95'][1], nd)}]"

    on, off = summary["on"], summary["off"]
    table.add_row("failure (collision)", "10 %", rate(on), "20 %", rate(off))
    table.add_row("t_f s", "26.88 (5.21)", st(on, "t_f_s", 2), "27.82 (3.92)", st(off, "t_f_s", 2))
    table.add_row("tracking m", "0.134 (0.038)", st(on, "tracking_performance_m", 3), "0.172 (0.038)",
                  st(off, "tracking_performance_m", 3))  # fmt: skip
    table.add_row("completed", "9/10", f"{on['completed']}/{on['subjects']}", "8/10", f"{off['completed']}/{off['subjects']}")
    err.print(table)
    for p in written:
        err.print(f"wrote {p}", highlight=False)


def register(app: typer.Typer) -> None:
    """Add ``mission`` and ``study`` to the ``cooptele`` app."""
    app.command("mission")(mission)
    app.command("study")(study)
