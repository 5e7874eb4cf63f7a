"""The infeasibility certificate of socp (SolverSettings.certificate_tol) on the benchmark problems, as JSON.

1. Margin: after k main-phase iterations (no certificate, no elastic phase), the
   Farkas ratio |N^T G^T z|_inf / -(h - G x_p)^T z of every lane, split by the
   final status of the complete solve: INFEASIBLE, CONVERGED, or MAX_ITER (the elastic
   solution meets A x = b to within infeasible_tol but did not converge).
2. Effect: main-phase iterations of the lanes by final status, with the
   certificate (default 1e-6) and without (certificate_tol = 0).

Usage: JAX_PLATFORMS=cpu .venv/bin/python experiments/certificate_margin.py --out docs/results/issue3/certificate_margin.json
"""

from __future__ import annotations

import argparse
import json
import os

import jax
import jax.numpy as jnp
import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--batch", type=int, default=8192)
    ap.add_argument("--out", default="docs/results/issue3/certificate_margin.json")
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    from cooptele.allocation import random_problems as rp
    from cooptele.allocation import socp

    dims = rp.allocation_dims(3)
    keys = jax.random.split(jax.random.PRNGKey(0), args.batch)
    progs = jax.jit(jax.vmap(lambda k: rp.sample_allocation(k)))(keys)
    poly = jax.jit(jax.vmap(lambda p: rp.polyhedral_outer(p, dims)[0]))(progs)
    pdims = rp.polyhedral_outer(jax.tree.map(lambda a: a[0], progs), dims)[1]
    st = socp.F64.replace(tol=1e-5, iterations=14)
    out = {"batch": args.batch, "tolerance": st.tol, "certificate_tol": st.certificate_tol, "problems": {}}
    for name, d, data in (("polyhedral", pdims, poly), ("socp", dims, progs)):
        final = np.asarray(jax.jit(lambda p: socp.solve_batch(p, d, settings=st, chunk=8))(data)[1].status)
        inf = final == socp.Status.INFEASIBLE
        conv = final == socp.Status.CONVERGED
        other = ~inf & ~conv  # MAX_ITER after the elastic phase: |A x - b| <= infeasible_tol, not converged
        el = jax.jit(jax.vmap(lambda pr: socp.eliminate(pr.A, pr.b)))(data)
        margin = {}
        for k in (4, 6, 8, 10, 14):
            s = st.replace(iterations=k, elastic=False, certificate_tol=0.0)
            z = jax.jit(lambda p: socp.solve_batch(p, d, settings=s, chunk=8))(data)[1].z
            ngz = jnp.max(jnp.abs(jnp.einsum("bmn,bm,bnk->bk", data.G, z, el.N)), axis=1)
            hz = jnp.einsum("bm,bm->b", data.h - jnp.einsum("bmn,bn->bm", data.G, el.x_p), z)
            ratio = np.where(np.asarray(hz) < 0, np.asarray(ngz / jnp.maximum(-hz, 1e-300)), np.inf)
            margin[str(k)] = {"infeasible_ratio_median": float(np.median(ratio[inf])),
                              "infeasible_fraction_below_tol": float(np.mean(ratio[inf] <= st.certificate_tol)),
                              "converged_ratio_min": float(np.min(ratio[conv])),
                              "max_iter_ratio": [float(r) for r in ratio[other]]}
        its = {}
        for label, ct in (("with_certificate", st.certificate_tol), ("without", 0.0)):
            s = st.replace(elastic=False, certificate_tol=ct)
            i = np.asarray(jax.jit(lambda p: socp.solve_batch(p, d, settings=s, chunk=8))(data)[1].iterations)
            its[label] = {"infeasible_median": float(np.median(i[inf])), "infeasible_max": int(np.max(i[inf])),
                          "converged_median": float(np.median(i[conv])),
                          "max_iter_lanes": [int(v) for v in i[other]]}
        out["problems"][name] = {"infeasible_lanes": int(inf.sum()), "max_iter_lanes": int(other.sum()),
                                 "converged_lanes": int(conv.sum()), "ratio_after_k_iterations": margin,
                                 "main_phase_iterations": its}
        print(name, json.dumps(out["problems"][name]), flush=True)
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(out, f, indent=2)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
