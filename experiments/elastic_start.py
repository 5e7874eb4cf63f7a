"""Where the elastic phase starts: CVXOPT's cold start (the default) against a start at x_p, as JSON.

The elastic phase re-solves the lanes the main phase leaves unconverged (mostly infeasible
wrenches). On a GPU its XLA path is bound by kernel launches per iteration, so its cost is
the iteration count of its slowest lane. This script runs the elastic iterations alone
(socp._elastic, socp._run as socp._phase2 does) on the elastic lanes of the benchmark's
float32 polyhedral problems (random_problems.sample_allocation, polyhedral_outer) from
(a) the cold start and (b) socp._warm_start at u = 0, i.e. x = x_p, the least-norm force of
the wrench equality, pushed ``margin`` inside the cones (the main phase's start), for several
margins. Per start: iterations per lane (mean, 99th percentile, max), the mean over tiles of
8 lanes of the tile's max, lanes not done, and the elastic merit
E(x) = 0.5 x^T P x + q^T x + rho/2 |A x - b|^2 (float64) relative to the cold start's.

Usage: JAX_PLATFORMS=cpu .venv/bin/python experiments/elastic_start.py --batch 8192 \\
    --out docs/results/issue3/session16/elastic_start.json
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from cooptele.allocation import cones, socp
from cooptele.allocation import random_problems as rp
from cooptele.fileio import write_json


def _merit(p, x, rho):
    P, q, A, b = (np.asarray(v, np.float64) for v in (p.P, p.q, p.A, p.b))
    x = np.asarray(x, np.float64)
    r = np.einsum("bij,bj->bi", A, x) - b
    return 0.5 * np.einsum("bi,bij,bj->b", x, P, x) + np.einsum("bi,bi->b", q, x) + 0.5 * rho * np.sum(r * r, axis=1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch", type=int, default=8192)
    ap.add_argument("--margins", type=float, nargs="+", default=[0.1, 1.0, 10.0, 100.0])
    ap.add_argument("--out", default="docs/results/issue3/session16/elastic_start.json")
    args = ap.parse_args(argv)
    dims = rp.allocation_dims(3)
    keys = jax.random.split(jax.random.PRNGKey(0), args.batch)
    progs = jax.jit(jax.vmap(lambda k: rp.sample_allocation(k, dtype=jnp.float32)))(keys)
    poly = jax.vmap(lambda p: rp.polyhedral_outer(p, dims)[0])(progs)
    pdims = rp.polyhedral_outer(jax.tree.map(lambda a: a[0], progs), dims)[1]
    base = socp.F32
    rho, cap = base.elastic_penalty, base.elastic_iterations
    solve = lambda pb: socp.solve_batch(pb, pdims, elim=jax.vmap(rp.wrench_elimination)(pb.A, pb.b), settings=base)  # noqa: E731
    _, info = jax.jit(solve)(poly)
    idx = np.flatnonzero(np.asarray(info.status) != socp.Status.CONVERGED)
    pe = jax.tree.map(lambda a: a[idx], poly)
    last = lambda t: jax.tree.map(lambda a: jnp.moveaxis(a, 0, -1), t)  # noqa: E731

    def run(pb, margin):
        elim = jax.vmap(rp.wrench_elimination)(pb.A, pb.b)
        prog_i, el = socp._prepare(last(pb), pdims, last(elim))
        idims = cones._internal_dims(pdims)
        lay = cones._layout_internal(idims)
        core = socp._elastic(prog_i, el, rho, idims)
        it0 = socp._cold_start(core, lay) if margin is None else socp._warm_start(core, jnp.zeros_like(core.q), lay, margin)
        it, _ = socp._run(core, it0, lay, idims.degree, socp.elastic_run_settings(base), cap, refine=True, early_exit=True)
        return it.done, it.steps, el.x_p + socp._mv(socp._elastic_basis(el, rho), it.a)

    rows, ref = [], None
    for margin in [None] + list(args.margins):
        done, steps, x = (np.asarray(v) for v in jax.jit(lambda pb, m=margin: run(pb, m))(pe))
        stops = np.where(done, np.minimum(steps + 1, cap), cap)
        e = _merit(pe, x.T, rho)
        ref = e if ref is None else ref
        rel = (e - ref) / np.maximum(1.0, np.abs(ref))
        rows.append(dict(start="cold (CVXOPT)" if margin is None else "x_p", margin=margin,
                         iterations_mean=float(stops.mean()), iterations_p99=float(np.percentile(stops, 99)),
                         iterations_max=int(stops.max()),
                         tile8_max_mean=float(np.mean([stops[i:i + 8].max() for i in range(0, len(stops), 8)])),
                         not_done=int((~done).sum()), merit_rel_vs_cold_max=float(rel.max()),
                         merit_rel_vs_cold_min=float(rel.min())))
        print(rows[-1], flush=True)
    write_json(args.out, dict(batch=args.batch, precision="f32", problems="polyhedral (111 rows)",
                              elastic_lanes=int(len(idx)), elastic_penalty=rho, cap=cap, rows=rows,
                              versions={"jax": jax.__version__}), indent=2)


if __name__ == "__main__":
    main()
