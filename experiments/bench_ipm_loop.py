"""Cost of the constrained allocation inside the closed loop, as JSON.

Flies configs/paper.yaml (and a "moderate" variant, where constraints
are active and some wrenches unreachable) for ``--duration`` s with 10 % contact
offsets, ``jax.jit(jax.vmap(loop.fly))``, once with ``allocation.solver:
closed_form`` (the baseline: what a user would run without the constraints) and
once with ``ipm``, in the same run. Reports wall time per sample-step (compile
excluded, median of ``--repeats`` calls, the two solvers' calls interleaved) and the allocator's iteration statistics; float64
unless ``--precision float32`` (the GPU's).

    .venv/bin/python -m experiments.bench_ipm_loop --batches 1 64 512 --out runs/bench/ipm_in_loop.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

from cooptele.config import load_config, validate  # noqa: E402
from cooptele.model.geometry import sample_offsets  # noqa: E402
from cooptele.sim import build, loop  # noqa: E402

SCENARIOS = {
    "paper": {},
    "moderate": {"contacts.adhesion.k_m": 60.0, "vehicles.cone_half_angle_deg": 20.0,
                 "reference.duration": 16.0, "flight.duration": 18.0},
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 64, 512])
    ap.add_argument("--duration", type=float, default=2.0, help="s flown (the moderate variant: its own 18 s "
                                                                 "reference is cut to this)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--precision", choices=("float64", "float32"), default="float64")
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=list(SCENARIOS))
    ap.add_argument("--out", default=str(ROOT / "runs/bench/ipm_in_loop.json"))
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", args.precision == "float64")
    base = load_config(ROOT / "configs/paper.yaml")
    r = base.contacts.offset_fraction * base.object.characteristic_size
    results = {}
    for scen in args.scenarios:
        flights = {}
        for solver in ("closed_form", "ipm"):
            cfg = validate(base.model_dump(), {**SCENARIOS[scen], "allocation.solver": solver,
                                                "precision": args.precision})
            s = build.setup(cfg, args.duration)
            flights[solver] = s, jax.jit(jax.vmap(lambda o, s=s: loop.fly(
                s.model, s.params, loop.Sample(offsets=o), s.ref_p, s.ref_v, record=False)[0]))
        for b in args.batches:
            off = jax.vmap(lambda k: sample_offsets(k, cfg.vehicles.count, r))(jax.random.split(jax.random.key(0), b))
            first, metrics, times = {}, {}, {k: [] for k in flights}
            for solver, (s, fly) in flights.items():
                t0 = time.perf_counter()
                metrics[solver] = jax.block_until_ready(fly(off))
                first[solver] = time.perf_counter() - t0
            for _ in range(args.repeats):  # interleaved: both solvers see the same machine load
                for solver, (s, fly) in flights.items():
                    t0 = time.perf_counter()
                    jax.block_until_ready(fly(off))
                    times[solver].append(time.perf_counter() - t0)
            for solver, (s, fly) in flights.items():
                t, m = float(np.median(times[solver])), metrics[solver]
                steps = s.steps * s.params.control_every
                row = {"wall_s": t, "compile_and_first_s": first[solver], "us_per_sample_step": 1e6 * t / (b * steps),
                       "allocation_not_converged_steps_mean": float(np.mean(np.asarray(m.allocation_not_converged))),
                       "diverged": int(np.sum(np.asarray(m.diverged)))}
                results.setdefault(scen, {}).setdefault(str(b), {})[solver] = row
                print(f"{scen:9s} {solver:11s} batch {b:5d}: {row['us_per_sample_step']:8.2f} us/sample-step",
                      flush=True)
    for scen, per_b in results.items():
        for b, row in per_b.items():
            row["ipm_over_closed_form"] = row["ipm"]["us_per_sample_step"] / row["closed_form"]["us_per_sample_step"]
    report = {"benchmark": f"closed loop with closed_form vs ipm allocation, {args.precision}, 10 % offsets",
              "duration_s": args.duration, "device": jax.devices()[0].device_kind, "cpu_count": os.cpu_count(),
              "jax": jax.__version__, "python": sys.version.split()[0], "results": results}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
