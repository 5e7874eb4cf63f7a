"""Backtracking after a rejected step on second-order cones (``SolverSettings.backtrack``), as JSON.

In float32 a step of the main phase can round onto a second-order cone's boundary (the
new s or z is not strictly inside K although the step length was 0.99 of the exact
maximum); the step is then rejected and, before session 11, the lane kept its iterate:
it stalled there, unconverged, and went to the elastic phase (status MAX_ITER) although
its problem is feasible. With ``backtrack`` = (0.5, 0.1) such a step is retried at half
and a tenth of its length along the same direction (no new solve). Only programs with
second-order cones (the XLA path; the QP paths are untouched).

For the benchmark SOCPs (``random_problems.sample_allocation``, as
experiments/bench_allocation.py, complete solves as its CPU layout: chunks of 8, buffers
of 32), float32 and float64, with and without backtracking, against a float64 reference
of the same problems (the float64 defaults, tol 1e-8): per variant, the status counts;
lanes CONVERGED where the reference converges or not; for lanes both converge, the max
relative objective difference to the reference and the max cone violation; the mean
iterations; and, for float64, how many lanes' x or status changes at all.

Usage: JAX_PLATFORMS=cpu .venv/bin/python experiments/backtrack_soc.py --out docs/results/issue3/session11/backtrack_soc.json
"""

from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

from cooptele.allocation import random_problems as rp  # noqa: E402
from cooptele.allocation import socp  # noqa: E402
from cooptele.fileio import write_json  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batches", type=int, nargs="+", default=[8192, 65536])
    ap.add_argument("--precisions", nargs="+", default=["f32", "f64"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="docs/results/issue3/session11/backtrack_soc.json")
    args = ap.parse_args(argv)
    dims = rp.allocation_dims(3)
    rows = []
    for B in args.batches:
        keys = jax.random.split(jax.random.PRNGKey(args.seed), B)
        for prec in args.precisions:
            dtype = jnp.float32 if prec == "f32" else jnp.float64
            base = (socp.F32 if prec == "f32" else socp.F64.replace(tol=1e-5)).replace(iterations=14)  # as the benchmark
            progs = jax.jit(jax.vmap(lambda k: rp.sample_allocation(k, dtype=dtype)))(keys)
            solve = lambda pb, st: socp.solve_batch(pb, dims, elim=jax.vmap(rp.wrench_elimination)(pb.A, pb.b),  # noqa: E731
                                                    settings=st, chunk=8)
            p64 = jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), progs)
            xr, ir = jax.jit(lambda pb: solve(pb, socp.F64))(p64)
            xr, sr = np.asarray(xr), np.asarray(ir.status)
            P, q = np.asarray(p64.P), np.asarray(p64.q)
            obj = lambda x: 0.5 * np.einsum("bi,bij,bj->b", x, P, x) + np.einsum("bi,bi->b", q, x)  # noqa: E731
            row = dict(batch=B, precision=prec, reference_statuses={str(k): int(v) for k, v in zip(*np.unique(sr, return_counts=True))},
                       variants={})
            outs = {}
            for name, bt in (("without", ()), ("with", socp.SolverSettings().backtrack)):
                x, info = jax.jit(lambda pb, st=base.replace(backtrack=bt): solve(pb, st))(progs)
                x, st_ = np.asarray(x, np.float64), np.asarray(info.status)
                outs[name] = x, st_
                both = (st_ == 0) & (sr == 0)
                rel = np.abs(obj(x) - obj(xr)) / np.maximum(1.0, np.abs(obj(xr)))
                v = dict(statuses={str(k): int(c) for k, c in zip(*np.unique(st_, return_counts=True))},
                         converged_where_reference_converges=int(both.sum()),
                         not_converged_where_reference_converges=int(((st_ != 0) & (sr == 0)).sum()),
                         converged_where_reference_does_not=int(((st_ == 0) & (sr != 0)).sum()),
                         infeasible_where_reference_converges=int(((st_ == 2) & (sr == 0)).sum()),
                         objective_rel_diff_max=float(rel[both].max()),
                         cone_violation_max=float(np.asarray(info.cone_violation)[st_ == 0].max()),
                         iterations_mean=float(np.asarray(info.iterations).mean()))
                row["variants"][name] = v
                print(B, prec, name, json.dumps(v))
            (xa, sa), (xb, sb) = outs["without"], outs["with"]
            row["lanes_changed"] = int(np.sum(np.any(xa != xb, axis=1) | (sa != sb)))
            row["statuses_changed"] = int(np.sum(sa != sb))
            print(B, prec, "lanes changed", row["lanes_changed"], "statuses changed", row["statuses_changed"])
            rows.append(row)
    out = dict(benchmark="backtrack_soc", rows=rows, versions={"jax": jax.__version__}, seed=args.seed,
               backtrack=list(socp.SolverSettings().backtrack))
    write_json(args.out, out, indent=1)


if __name__ == "__main__":
    main()
