"""How well the INFEASIBLE status separates reachable from unreachable wrenches, as JSON.

A lane the main phase leaves unconverged is re-solved keeping the cones and meeting
A x = b in least squares (minimise J + rho/2 |A x - b|^2); it is INFEASIBLE when its
wrench residual |A x - b|_2 exceeds ``infeasible_tol`` (F64: 1e-3, F32: 1e-2, absolute)
with the cones met. On a reachable wrench the re-solve still leaves a residual of about
|nu| / rho (nu: the wrench equality's multiplier), and an unreachable wrench can miss
by less than that: then no threshold tells them apart.

For the benchmark problems (``random_problems.sample_allocation``, the SOCP and its
8-facet polyhedral outer approximation, as experiments/bench_allocation.py; complete
solves in the CPU layout: chunks of 8), each precision at its solver defaults (F32, F64)
and, with ``--iterations``, at other main-phase caps (the benchmark runs 14), against a
float64 reference of the same problems (F64, tol 1e-8, with 60 main-phase iterations): the status cross
table, and the wrench residuals (absolute and relative to |b|) of the lanes both call
INFEASIBLE, of the lanes called INFEASIBLE although the reference converges, and of
the reference's INFEASIBLE lanes (their true distance, as far as the reference's
penalty resolves it).

Usage: JAX_PLATFORMS=cpu .venv/bin/python experiments/infeasible_margin.py --out docs/results/issue3/session13/infeasible_margin.json
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

from cooptele.allocation import random_problems as rp  # noqa: E402
from cooptele.allocation import socp  # noqa: E402
from cooptele.fileio import write_json  # noqa: E402

_Q = [0, 1, 5, 50, 95, 100]


def _quantiles(v):
    return {f"p{q}": float(x) for q, x in zip(_Q, np.percentile(v, _Q))} if v.size else {}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch", type=int, default=65536)
    ap.add_argument("--precisions", nargs="+", default=["f32", "f64"])
    ap.add_argument("--iterations", type=int, nargs="+", default=[],
                    help="main-phase caps to run besides each precision's default (the benchmark: 14)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="docs/results/issue3/session13/infeasible_margin.json")
    args = ap.parse_args(argv)
    dims = rp.allocation_dims(3)
    keys = jax.random.split(jax.random.PRNGKey(args.seed), args.batch)
    rows = []
    for kind in ("socp", "polyhedral"):
        for prec in args.precisions:
            dtype = jnp.float32 if prec == "f32" else jnp.float64
            progs = jax.jit(jax.vmap(lambda k: rp.sample_allocation(k, dtype=dtype)))(keys)
            d = dims
            if kind == "polyhedral":
                d = rp.polyhedral_outer(jax.tree.map(lambda a: a[0], progs), dims)[1]
                progs = jax.vmap(lambda p: rp.polyhedral_outer(p, dims)[0])(progs)
            solve = lambda pb, st, d=d: socp.solve_batch(pb, d, elim=jax.vmap(rp.wrench_elimination)(pb.A, pb.b),  # noqa: E731
                                                         settings=st, chunk=8)
            p64 = jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), progs)
            _, ir = jax.jit(lambda pb: solve(pb, socp.F64.replace(iterations=60)))(p64)
            sr, wr = np.asarray(ir.status), np.asarray(ir.wrench_residual)
            bn = np.linalg.norm(np.asarray(p64.b), axis=1)
            base = socp.F32 if prec == "f32" else socp.F64
            for n_it in [base.iterations] + [i for i in args.iterations if i != base.iterations]:
                st = base.replace(iterations=n_it)
                _, info = jax.jit(lambda pb, st=st: solve(pb, st))(progs)
                s, w = np.asarray(info.status), np.asarray(info.wrench_residual)
                codes = [int(c) for c in socp.Status]  # keys "reference->this" in these int codes
                cross = {f"{a}->{b}": int(np.sum((sr == a) & (s == b))) for a in codes for b in codes
                         if np.any((sr == a) & (s == b))}
                ok, inf = socp.Status.CONVERGED, socp.Status.INFEASIBLE
                groups = {"both_infeasible": (sr == inf) & (s == inf), "infeasible_where_reference_converges": (sr == ok) & (s == inf),
                          "reference_infeasible": sr == inf}
                row = dict(problem=kind, precision=prec, batch=args.batch, iterations=n_it, infeasible_tol=st.infeasible_tol,
                           elastic_penalty=st.elastic_penalty, statuses_reference_to_this=cross,
                           not_converged_where_reference_converges=int(np.sum((sr == ok) & (s != ok))),
                           residuals={})
                for g, m in groups.items():
                    src = wr if g == "reference_infeasible" else w
                    row["residuals"][g] = dict(lanes=int(m.sum()), abs=_quantiles(src[m]), rel=_quantiles(src[m] / bn[m]))
                wrong = groups["infeasible_where_reference_converges"]
                # lanes the reference calls INFEASIBLE whose true distance is below the largest residual of a
                # wrongly INFEASIBLE lane: the overlap no threshold on |A x - b| can separate
                top = float(w[wrong].max()) if wrong.any() else 0.0
                row["reference_infeasible_closer_than_worst_wrong"] = int(np.sum((sr == inf) & (wr <= top)))
                rows.append(row)
                print(kind, prec, n_it, "not conv where ref conv", row["not_converged_where_reference_converges"],
                      "wrong INFEASIBLE", int(wrong.sum()), "max resid", top,
                      "ref infeasible closer", row["reference_infeasible_closer_than_worst_wrong"], flush=True)
    write_json(args.out, dict(experiment="infeasible_margin", rows=rows, seed=args.seed,
                              versions={"jax": jax.__version__}), indent=1)


if __name__ == "__main__":
    main()
