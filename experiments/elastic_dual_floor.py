"""The float32 elastic phase's dual-residual floor: what ``SolverSettings.elastic_dual_tol`` changes, as JSON.

In float32 the elastic phase's multipliers are large (the penalty rho/2 |A x - b|^2 on an
infeasible wrench makes z ~ rho |A x - b|), so once the gap is small the NT scaling z/s of
the active rows spans ~1e10 and the float32 Newton solve no longer reduces the relative
dual residual: it hovers about tol (1e-4) while primal residual and gap fall far below,
and then grows again as the gap shrinks, until the step is rejected (a stall) or the
iteration cap. The lane's x no longer changes (its objective is fixed to 6-7 digits), but
its buffer (or kernel tile) runs on. ``elastic_dual_tol`` tests the elastic phase's dual
residual at max(tol, elastic_dual_tol) instead (as ``dual_tol`` does for the main phase).

For the benchmark problems (``random_problems.sample_allocation``, as
experiments/bench_allocation.py) this script runs the complete solve (the CPU benchmark's
layout: chunks of 8, buffers of 32) with the default settings and with each candidate
elastic_dual_tol, and reports for the lanes of the elastic phase:

- statuses: how many differ from the default's; how many lanes' x change, and by how much (N);
- quality, against a float64 reference of the SAME problems (cast to float64, solved with
  the float64 settings at tol 1e-8 and the float32 elastic penalty, so the same elastic
  problem): the elastic merit E(x) = 0.5 x^T P x + q^T x + rho/2 |A x - b|^2 evaluated in
  float64, relative excess (E(x) - E(x_ref)) / max(1, |E(x_ref)|) (max and 99th
  percentile) over the lanes the reference also solves in its elastic phase (on a lane
  whose float64 main phase converges, E(x_ref) is the constrained optimum, above the
  elastic one), and the cone violation of x (max);
- iterations of the elastic loop per lane (mean) and per group of G consecutive elastic
  lanes (G = 8: a tile of the GPU kernel; 32: the CPU benchmark's buffers; all: one buffer
  of every elastic lane, the GPU's at batch 65536): the mean over groups of the group's
  max. On the XLA path each iteration of a buffer is a fixed number of kernel launches
  whatever its width, so "all" is its cost on a GPU.

Usage: JAX_PLATFORMS=cpu .venv/bin/python experiments/elastic_dual_floor.py \
    --out docs/results/issue3/session11/elastic_dual_floor.json
"""

from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)  # float64 reference in the same process; f32 runs use f32 arrays

from cooptele.allocation import cones  # noqa: E402
from cooptele.allocation import random_problems as rp  # noqa: E402
from cooptele.allocation import socp  # noqa: E402
from cooptele.fileio import write_json  # noqa: E402


def _elastic_stops(progs, dims, settings):
    """Per lane of ``progs`` (batch-major): the elastic iteration at which it stops (the cap if never)."""
    last = lambda t: jax.tree.map(lambda a: jnp.moveaxis(a, 0, -1), t)  # noqa: E731

    def go(pb):
        elim = jax.vmap(rp.wrench_elimination)(pb.A, pb.b)
        prog_i, el = socp._prepare(last(pb), dims, last(elim))
        idims = cones._internal_dims(dims)
        lay = cones._layout_internal(idims)
        st = socp.elastic_run_settings(settings)
        core = socp._elastic(prog_i, el, settings.elastic_penalty, None if lay[2] else idims)
        it, _ = socp._run(core, socp._cold_start(core, lay), lay, idims.degree, st, settings.elastic_iterations,
                          refine=True, early_exit=True)
        return it.done, it.steps

    done, steps = (np.asarray(v) for v in jax.jit(go)(progs))
    cap = settings.elastic_iterations
    return np.where(done, np.minimum(steps + 1, cap), cap)


def _merit(p, x, rho):
    """E(x) in float64 per lane: 0.5 x^T P x + q^T x + rho/2 |A x - b|^2."""
    P, q, A, b = (np.asarray(v, np.float64) for v in (p.P, p.q, p.A, p.b))
    x = np.asarray(x, np.float64)
    r = np.einsum("bij,bj->bi", A, x) - b
    return 0.5 * np.einsum("bi,bij,bj->b", x, P, x) + np.einsum("bi,bi->b", q, x) + 0.5 * rho * np.sum(r * r, axis=1)


def _cone_violation(p, x, dims):
    pd = jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), p)
    v = jnp.einsum("bij,bj->bi", pd.G, jnp.asarray(x, jnp.float64))
    return np.asarray(jax.vmap(lambda r: socp.cone_violation(r, dims))(pd.h - v))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batches", type=int, nargs="+", default=[8192, 65536])
    ap.add_argument("--candidates", type=float, nargs="+", default=[1e-3, 3e-3, 1e-2])
    ap.add_argument("--groups", type=int, nargs="+", default=[8, 32])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="docs/results/issue3/session11/elastic_dual_floor.json")
    args = ap.parse_args(argv)
    base = socp.F32.replace(iterations=14, elastic_dual_tol=None)  # as the benchmark; the session-10 default
    rho = base.elastic_penalty
    ref_settings = socp.F64.replace(elastic_penalty=rho)
    dims = rp.allocation_dims(3)
    rows = []
    for B in args.batches:
        keys = jax.random.split(jax.random.PRNGKey(args.seed), B)
        progs = jax.jit(jax.vmap(lambda k: rp.sample_allocation(k, dtype=jnp.float32)))(keys)
        poly = jax.vmap(lambda p: rp.polyhedral_outer(p, dims)[0])(progs)
        pdims = rp.polyhedral_outer(jax.tree.map(lambda a: a[0], progs), dims)[1]
        for name, p, d in (("poly", poly, pdims), ("socp", progs, dims)):
            solve = lambda pb, st, d=d: socp.solve_batch(pb, d, elim=jax.vmap(rp.wrench_elimination)(pb.A, pb.b),  # noqa: E731
                                                         settings=st, chunk=8)
            x0, info0 = jax.jit(lambda pb: solve(pb, base))(p)
            st0 = np.asarray(info0.status)
            idx = np.flatnonzero(st0 != socp.Status.CONVERGED)
            pe = jax.tree.map(lambda a: a[idx], p)
            pe64 = jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), pe)
            xr, infor = jax.jit(lambda pb: solve(pb, ref_settings))(pe64)
            e_ref = _merit(pe, xr, rho)
            both = np.asarray(infor.status) != socp.Status.CONVERGED  # the reference is elastic too: same problem
            row = dict(batch=B, problem=name, elastic_lanes=int(len(idx)),
                       reference_statuses={str(s): int(c) for s, c in zip(*np.unique(np.asarray(infor.status), return_counts=True))},
                       variants={})
            for cand in [None] + list(args.candidates):
                st = base.replace(elastic_dual_tol=cand)
                if cand is None:
                    x, info = x0, info0
                else:
                    x, info = jax.jit(lambda pb, st=st: solve(pb, st))(p)
                status = np.asarray(info.status)
                xe = np.asarray(x)[idx]
                excess = ((_merit(pe, xe, rho) - e_ref) / np.maximum(1.0, np.abs(e_ref)))[both]
                stops = _elastic_stops(pe, d, st)
                n = len(idx)
                groups = {}
                for g in args.groups + [n]:
                    m = -(-n // g) * g
                    s = np.concatenate([stops, np.zeros(m - n, stops.dtype)]).reshape(-1, g).max(axis=1)
                    groups["all" if g == n else str(g)] = float(s.mean())
                v = dict(statuses_changed=int(np.sum(status != st0)),
                         x_change_max=float(np.max(np.abs(xe - np.asarray(x0)[idx]))),
                         lanes_x_changed=int(np.sum(np.any(xe != np.asarray(x0)[idx], axis=1))),
                         statuses={str(s): int(c) for s, c in zip(*np.unique(status[idx], return_counts=True))},
                         merit_excess_max=float(excess.max()), merit_excess_p99=float(np.quantile(excess, 0.99)),
                         merit_excess_min=float(excess.min()),
                         cone_violation_max=float(_cone_violation(pe, xe, d).max()),
                         lane_iterations_mean=float(stops.mean()), group_iterations=groups)
                row["variants"]["default" if cand is None else f"{cand:g}"] = v
                print(B, name, cand, json.dumps(v))
            rows.append(row)
    out = dict(benchmark="elastic_dual_floor", precision="f32", tol=base.tol, cap=int(base.elastic_iterations),
               elastic_penalty=rho, rows=rows, versions={"jax": jax.__version__}, seed=args.seed)
    write_json(args.out, out, indent=1)


if __name__ == "__main__":
    main()
