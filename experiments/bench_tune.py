"""One tuning step, timed: the training batch started, flown through one window with the
gradient (reverse mode through MJX, the plant, the controllers and the allocator), per
batch of ``--batches`` and window of ``--window`` s, on the tune file's scenario.

Reports per batch: compile time of the gradient program (lower + compile) and of the
forward window, the median of ``--repeats`` timed steps (start + gradient,
``block_until_ready``), the forward window alone, the gradient's cost in forward windows,
sample-seconds per wall second, and XLA's memory analysis of the gradient program
(arguments + outputs + temporaries) per sample-second of window.

No downloads; runs unchanged on a GPU machine (the batch is sharded over every local device).

Usage:
  python -m experiments.bench_tune --tune configs/tune/paper_offsets.yaml --batches 64 256 --window 10 \\
      --out docs/results/bench/tune_step_cpu.json
"""

from __future__ import annotations

import argparse
import platform
import time

import jax
import numpy as np

from cooptele.fileio import write_json


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tune", default="configs/tune/paper_offsets.yaml")
    ap.add_argument("--batches", type=int, nargs="+", default=[64])
    ap.add_argument("--window", type=float, default=10.0, help="s")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--solver", default=None, help="allocation.solver (default: the scenario's)")
    ap.add_argument("--no-warmup", action="store_true",
                    help="time the first calls of the compiled programs (they are compiled ahead of time, so the "
                    "first call runs no compile; for batches whose step takes minutes)")
    ap.add_argument("--out", default="runs/bench/tune_step.json")
    a = ap.parse_args(argv)

    from cooptele.tune import load_tune
    from cooptele.tune.rollout import Problem

    rows = []
    for b in a.batches:
        over = {"train.samples": b, "horizon.window": a.window, "horizon.placement": "first",
                "objective.aggregate": {"kind": "mean"}}
        if a.solver:
            over["overrides"] = {**load_tune(a.tune).spec.overrides, "allocation.solver": a.solver}
        tune = load_tune(a.tune, over)
        jax.config.update("jax_enable_x64", tune.base.precision == "float64")
        p = Problem(tune)
        theta = p.space.theta0()
        draws = p.shard(p.draws(tune.spec.train.seed, np.arange(b), tune.offsets["train"]), b)
        ep, carry = p.start(theta, draws)
        if a.no_warmup:
            p.compile_windows(theta, ep, carry)
        else:
            jax.block_until_ready(p.grad(theta, ep, carry, 0))
            jax.block_until_ready(p.forward(theta, ep, carry, 0))
        steps, fwd = [], []
        for _ in range(a.repeats):
            t = time.perf_counter()
            ep, carry = p.start(theta, draws)
            jax.block_until_ready(p.grad(theta, ep, carry, 0))
            steps.append(time.perf_counter() - t)
            t = time.perf_counter()
            jax.block_until_ready(p.forward(theta, ep, carry, 0))
            fwd.append(time.perf_counter() - t)
        mem = p._compiled["grad"].memory_analysis()
        need = None if mem is None else int(mem.temp_size_in_bytes + mem.argument_size_in_bytes
                                            + mem.output_size_in_bytes)
        step, f = float(np.median(steps)), float(np.median(fwd))
        row = {"batch": b, "window_s": a.window, "solver": tune.base.allocation.solver,
               "precision": tune.base.precision, "compile_s": {k: round(v, 1) for k, v in p.compile_s.items()},
               "step_s": step, "forward_window_s": f, "gradient_in_forwards": step / f,
               "sample_s_per_s": b * a.window / step,
               "xla_bytes_per_sample_s": None if need is None else need / (b * a.window)}
        rows.append(row)
        print(row, flush=True)
    write_json(a.out, {"tune": a.tune, "devices": [d.device_kind for d in jax.devices()],
                       "host": platform.node(), "cpu_count": __import__("os").cpu_count(),
                       "jax": jax.__version__, "rows": rows})


if __name__ == "__main__":
    main()
