"""Closed-loop throughput: the JAX/MJX batch flight against MuJoCo C + NumPy on all cores.

Rate = samples x simulated seconds per wall second of the FULL closed loop (1 kHz
physics, 100 Hz pose control + allocation + attitude control + mixer, margins chi and
metrics in the carry); also per sample-step (physics steps per wall second).

* JAX: ``jax.jit(jax.vmap(loop.fly(..., record=False)))`` over contact-offset samples
  (``--mode mission``: ``mission.fly_mission`` over a drawn cohort), per batch of
  ``--batches`` and per ``--precision``; compile time (lower + compile) reported apart,
  then the median of ``--repeats`` timed calls (``block_until_ready``). Memory per
  sample: XLA's ``memory_analysis`` of the compiled program (arguments + outputs +
  temporaries) / batch, the device's ``peak_bytes_in_use`` where it reports one (GPU),
  and the growth of the process's peak RSS (CPU).
* Baseline (``experiments/baseline_numpy.py``): the same loop in MuJoCo C
  (``mj_step`` or ``mujoco.rollout`` per control period) with the controllers in NumPy,
  one sample at a time, over ``--workers`` (default ``os.cpu_count()``) processes
  (spawn) and threads; the fastest variant is the reference of the ratio. Always
  float64 (MuJoCo C is double). The first ``--baseline-samples`` samples of the JAX
  batch are flown, and their metrics are compared with the JAX ones.

``--plant ideal realistic`` (the default) times the JAX loop on the team of the paper's
equations (every plant effect off: the loop the baseline flies, and the rows its ratio
and agreement use) and with every plant effect on (rotor lag, delays, sensing, object
mismatch, joint friction; the mission adds the channel), in the same run: the cost of the
effects is the ratio of the two.

No downloads; runs unchanged on a GPU machine.

Usage:
  python -m experiments.bench_closed_loop --batches 1 8 64 512 --duration 2 --physics-only \
      --out runs/bench/closed_loop_cpu.json
  python -m experiments.bench_closed_loop --mode mission --config configs/mission.yaml \
      --batches 1024 10000 --precision float32 --duration 30 --out runs/bench/closed_loop_gpu_mission.json
"""

from __future__ import annotations

import argparse
import importlib.metadata as md
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

import jax
import numpy as np

from experiments import baseline_numpy as bl

ROOT = Path(__file__).resolve().parents[1]


def _version(name):
    try:
        return md.version(name)
    except md.PackageNotFoundError:
        return None


def _rss_peak_bytes():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB


def _device_peak():
    try:
        stats = jax.devices()[0].memory_stats()
    except Exception:  # noqa: BLE001 - backends without stats
        return None
    return None if not stats else stats.get("peak_bytes_in_use")


def _offsets(cfg, count, seed):
    """(count, n, 2) contact offsets uniform in the disc of the configured 10 %; row i
    depends on (seed, i) only, so every batch starts with the same samples."""
    r_max = cfg.contacts.offset_fraction * cfg.object.characteristic_size
    u = np.stack([np.random.default_rng([seed, i]).uniform(size=(2, cfg.vehicles.count)) for i in range(count)])
    rho, ang = r_max * np.sqrt(u[:, 0]), 2 * np.pi * u[:, 1]
    return np.stack([rho * np.cos(ang), rho * np.sin(ang)], -1)


def _config(path, precision, plant="ideal"):
    from cooptele.config import load_config, validate
    from cooptele.config.plant_schema import IDEAL

    cfg = load_config(path)
    # the closed-form allocation (15) of the baseline; the constrained allocator's cost in
    # the loop is experiments/bench_ipm_loop.py's
    over = {"precision": precision, "allocation.solver": "closed_form"}
    return validate(cfg.model_dump(), {**over, **(IDEAL if plant == "ideal" else {})})


# --------------------------------------------------------------------------- JAX side


def _flight_program(s):
    from cooptele.sim import loop

    def one(offsets, key):
        return loop.fly(s.model, s.params, loop.Sample(offsets=offsets, key=key), s.ref_p, s.ref_v, record=False)[0]

    return jax.jit(jax.vmap(one))


def _physics_program(s):
    """Physics alone, for the profile: the same steps of mjx.step on the sample's plant
    model under constant hover thrust (no controllers, no margins, no metrics)."""
    import jax.numpy as jnp
    from mujoco import mjx

    from cooptele.sim import loop

    n_steps = s.steps * s.params.control_every
    hover = (s.params.object_mass / s.params.n + s.params.vehicle.mass) * 9.81 / 4

    def one(offsets):
        ep, carry = loop.start(s.model, s.params, loop.Sample(offsets=offsets))
        d = carry.plant.data.replace(ctrl=jnp.full_like(carry.plant.data.ctrl, hover))
        d = jax.lax.fori_loop(0, n_steps, lambda _, d: mjx.step(ep.model, d), d)
        return d.qpos

    return jax.jit(jax.vmap(one))


def _time(compiled, inputs, repeats):
    jax.block_until_ready(compiled(*inputs))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*inputs))
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _mission_program(cfg, s, duration, batch, seed):
    """(jitted fn, its args) of the mission for a cohort of ``batch`` subjects."""
    from cooptele.sim import mission as ms
    from cooptele.sim import cohort as ch

    mp = ms.mission_params(cfg, time_limit=duration, dtype=s.ref_p.dtype)
    cohort = ch.draw_cohort(cfg, mp, batch, seed)

    def one(sample, subject, key):
        return ms.fly_mission(s.model, s.params, mp, sample, subject, key, record=False)[0]

    return jax.jit(jax.vmap(one)), (cohort.sample, cohort.subject, cohort.key), mp


def bench_jax(args, precision, plant):
    """Rows (one per batch) of the JAX path at ``precision`` with the ``plant`` (ideal or
    realistic); also the metrics of the first ``args.baseline_samples`` samples of the
    largest batch for the cross-check."""
    from cooptele.sim import build

    jax.config.update("jax_enable_x64", precision == "float64")
    cfg = _config(args.config, precision, plant)
    s = build.setup(cfg, args.duration)
    dtype = np.float64 if precision == "float64" else np.float32
    steps = s.steps * s.params.control_every
    sim_s = s.steps * s.t_control
    rows, check = [], None
    fn = _flight_program(s) if args.mode == "flight" else None
    for batch in args.batches:
        if args.mode == "flight":
            keys = jax.random.split(jax.random.PRNGKey(args.seed), batch)
            inputs = (jax.numpy.asarray(_offsets(cfg, batch, args.seed), dtype), keys)
        else:
            fn, inputs, _ = _mission_program(cfg, s, args.duration, batch, args.seed)
        rss0 = _rss_peak_bytes()
        t0 = time.perf_counter()
        compiled = fn.lower(*inputs).compile()
        compile_s = time.perf_counter() - t0
        mem = compiled.memory_analysis()
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(*inputs))  # first call (warm-up)
        first_s = time.perf_counter() - t0
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            out = jax.block_until_ready(compiled(*inputs))
            times.append(time.perf_counter() - t0)
        wall = float(np.median(times))
        if args.profile:  # one more call under the profiler, and the program (experiments/profile_ops.py)
            where = Path(args.profile) / f"{args.mode}_{precision}_{plant}_{batch}"
            where.mkdir(parents=True, exist_ok=True)
            (where / "program.hlo.txt").write_text(compiled.as_text())
            with jax.profiler.trace(str(where)):
                jax.block_until_ready(compiled(*inputs))
        metrics = out if args.mode == "flight" else out.flight
        xla_bytes = None
        if mem is not None:
            xla_bytes = int(mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes)
        dev_peak = _device_peak()
        row = dict(
            batch=batch,
            compile_s=compile_s,
            first_call_s=first_s,
            wall_s_median=wall,
            wall_s_all=times,
            sample_sim_s_per_s=batch * sim_s / wall,
            sample_steps_per_s=batch * steps / wall,
            us_per_sample_step=wall / (batch * steps) * 1e6,
            xla_bytes_per_sample=None if xla_bytes is None else xla_bytes / batch,
            xla_temp_bytes=None if mem is None else int(mem.temp_size_in_bytes),
            device_peak_bytes_per_sample=None if dev_peak is None else dev_peak / batch,
            rss_peak_growth_bytes_per_sample=max(_rss_peak_bytes() - rss0, 0) / batch,
            diverged=int(np.sum(np.asarray(metrics.diverged))),
            max_position_error_m_max=float(np.max(np.asarray(metrics.max_position_error_m))),
        )
        if args.physics_only and args.mode == "flight":
            phys = _physics_program(s).lower(inputs[0]).compile()
            pw = _time(phys, inputs[:1], args.repeats)
            row["physics_only_wall_s_median"] = pw
            row["physics_only_us_per_sample_step"] = pw / (batch * steps) * 1e6
            row["physics_share_of_closed_loop"] = pw / wall
        rows.append(row)
        print(f"[jax {precision} {plant}] batch {batch:6d}: compile {compile_s:6.1f} s, run {wall:8.3f} s, "
              f"{row['sample_sim_s_per_s']:9.1f} sample-s/s, {row['us_per_sample_step']:7.3f} us/sample-step"
              + (f" (physics alone {row['physics_only_us_per_sample_step']:.3f})" if "physics_only_wall_s_median" in row else ""),
              flush=True)  # fmt: skip
        if batch >= args.baseline_samples and check is None and args.mode == "flight":
            check = {k: np.asarray(getattr(metrics, k))[: args.baseline_samples]
                     for k in ("max_position_error_m", "tracking_performance_m", "max_rotor_thrust_N")}  # fmt: skip
    return dict(precision=precision, plant=plant, simulated_s=sim_s, physics_steps=steps, control_steps=s.steps, rows=rows), check


# --------------------------------------------------------------------------- baseline


def bench_baseline(args):
    from cooptele.sim import build

    jax.config.update("jax_enable_x64", True)
    cfg = _config(args.config, "float64")
    s = build.setup(cfg, args.duration)
    if args.mode == "mission":
        return _bench_baseline_mission(args, cfg, s), None
    plan = bl.plan_from_setup(s)
    offsets = _offsets(cfg, args.baseline_samples, args.seed)
    steps = s.steps * s.params.control_every
    sim_s = s.steps * s.t_control
    workers = args.workers or os.cpu_count()
    rows, best, best_metrics = [], None, None
    variants = [("serial", st, 1) for st in args.baseline_steppers]
    variants += [(kind, st, workers) for kind in args.baseline_kinds for st in args.baseline_steppers]
    for kind, stepper, w in variants:
        n = args.baseline_samples if kind != "serial" else max(1, min(args.baseline_samples, 2))
        if kind == "serial":
            met, wall = bl.run_serial(plan, offsets[:n], stepper)
        else:
            met, wall = bl.run_pool(plan, offsets[:n], workers=w, kind=kind, stepper=stepper)
        row = dict(kind=kind, stepper=stepper, workers=w, samples=n, wall_s=wall,
                   sample_sim_s_per_s=n * sim_s / wall, sample_steps_per_s=n * steps / wall,
                   us_per_sample_step=wall / (n * steps) * 1e6)  # fmt: skip
        rows.append(row)
        print(f"[baseline {kind:7s} {stepper:7s} x{w}] {n} samples in {wall:7.2f} s: "
              f"{row['sample_sim_s_per_s']:8.1f} sample-s/s, {row['us_per_sample_step']:7.3f} us/sample-step",
              flush=True)  # fmt: skip
        if kind != "serial" and (best is None or row["sample_steps_per_s"] > best["sample_steps_per_s"]):
            best, best_metrics = row, met
    return dict(workers=workers, simulated_s=sim_s, physics_steps=steps, rows=rows, best=best), best_metrics


def _bench_baseline_mission(args, cfg, s):
    """The mission in MuJoCo C + NumPy (experiments/baseline_mission.py) over a process pool.

    Its own cohort draw and NumPy noise streams: rates only (agreement with the JAX mission
    is tests/test_baseline.py's job, with the JAX noise stream)."""
    from cooptele.sim import mission as ms
    from cooptele.sim import cohort as ch
    from experiments import baseline_mission as bm

    mp = ms.mission_params(cfg, time_limit=args.duration)
    n = args.baseline_samples
    cohort = ch.draw_cohort(cfg, mp, n, args.seed)
    subjects = [bm.subject_dict(ch.take(cohort.subject, i)) for i in range(n)]
    offsets = np.asarray(cohort.sample.offsets, np.float64)
    plan = bm.plan_from_mission(s, mp)
    workers = args.workers or os.cpu_count()
    met, wall = bm.run_pool(plan, offsets, subjects, list(range(n)), workers=workers)
    ticks = sum(m["flown_time_s"] for m in met) / s.params.dt  # the baseline stops at the mission's end
    sim_s = mp.periods * s.t_control
    row = dict(kind="process", stepper="mj_step per tick", workers=workers, samples=n, wall_s=wall,
               flown_ticks=int(round(ticks)), sample_sim_s_per_s=ticks * s.params.dt / wall,
               sample_steps_per_s=ticks / wall, us_per_sample_step=wall / max(ticks, 1) * 1e6,
               outcomes=[ms.Outcome(m["outcome"]).name for m in met])  # fmt: skip
    print(f"[baseline mission process x{workers}] {n} samples in {wall:7.2f} s: "
          f"{row['sample_sim_s_per_s']:8.1f} sample-s/s, {row['us_per_sample_step']:7.3f} us/sample-step", flush=True)
    return dict(workers=workers, simulated_s=sim_s, physics_steps=mp.periods * s.params.control_every,
                rows=[row], best=row)  # fmt: skip


# --------------------------------------------------------------------------- main


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "paper.yaml"))
    ap.add_argument("--mode", choices=("flight", "mission"), default="flight",
                    help="scripted closed-loop flight (loop.fly) or the teleoperated mission (mission.fly_mission)")
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 8, 64, 512, 4096])
    ap.add_argument("--precision", nargs="+", choices=("float32", "float64"), default=["float32", "float64"])
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds per sample")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=None, help="baseline workers (default os.cpu_count())")
    ap.add_argument("--baseline-samples", type=int, default=None,
                    help="samples flown by the baseline (default 4 x workers)")
    ap.add_argument("--baseline-kinds", nargs="+", choices=("process", "thread"), default=["process", "thread"])
    ap.add_argument("--baseline-steppers", nargs="+", choices=("mj_step", "rollout"), default=["mj_step", "rollout"])
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--physics-only", action="store_true",
                    help="also time mjx.step alone (same steps, hover thrust): the physics share of the loop")
    ap.add_argument("--plant", nargs="+", choices=("ideal", "realistic"), default=["ideal", "realistic"],
                    help="the paper's ideal team (what the baseline flies) and/or every plant effect on")
    ap.add_argument("--profile", default=None, metavar="DIR",
                    help="also trace one call per row under jax.profiler into DIR (read it with experiments/profile_ops.py)")
    ap.add_argument("--out", default=str(ROOT / "runs" / "bench" / "closed_loop_cpu.json"))
    args = ap.parse_args(argv)
    args.baseline_samples = args.baseline_samples or 4 * (args.workers or os.cpu_count())

    dev = jax.devices()[0]
    result = dict(
        what="closed-loop throughput: JAX/MJX jit(vmap) vs MuJoCo C + NumPy on all cores",
        mode=args.mode,
        config=str(args.config),
        duration_s=args.duration,
        repeats=args.repeats,
        device=dict(platform=dev.platform, device_kind=dev.device_kind, count=jax.device_count()),
        host=dict(cpu_count=os.cpu_count(), machine=platform.machine(), processor=platform.processor(),
                  python=platform.python_version(), loadavg_at_start=list(os.getloadavg())),
        versions={k: _version(k) for k in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy", "jax-cuda12-plugin",
                                           "jax-cuda13-plugin")},
        argv=sys.argv[1:] if argv is None else list(argv),
    )  # fmt: skip
    result["baseline"], base_metrics = (dict(skipped="--no-baseline"), None) if args.no_baseline else bench_baseline(args)
    result["jax"] = []
    for precision, plant in [(p, q) for p in args.precision for q in args.plant]:
        res, check = bench_jax(args, precision, plant)
        if check is not None and base_metrics is not None and plant == "ideal":
            ref = np.array([m["max_position_error_m"] for m in base_metrics])
            res["agreement_with_baseline"] = dict(
                samples=len(ref),
                max_rel_diff_max_position_error=float(np.max(np.abs(check["max_position_error_m"] / ref - 1))),
            )
        best = result["baseline"].get("best") if isinstance(result["baseline"], dict) else None
        if best:
            for row in res["rows"]:
                row["speedup_vs_baseline_per_sample_step"] = row["sample_steps_per_s"] / best["sample_steps_per_s"]
        result["jax"].append(res)
    for precision in args.precision:  # the cost of the plant's effects, batch by batch
        by = {r["plant"]: r for r in result["jax"] if r["precision"] == precision}
        if {"ideal", "realistic"} <= set(by):
            for ri, rr in zip(by["ideal"]["rows"], by["realistic"]["rows"]):
                rr["cost_vs_ideal_plant"] = ri["sample_steps_per_s"] / rr["sample_steps_per_s"]
    result["host"]["loadavg_at_end"] = list(os.getloadavg())
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2, default=float))
    print(f"wrote {out}")
    return result


if __name__ == "__main__":
    main()
