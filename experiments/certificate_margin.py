"""The infeasibility certificate of socp (SolverSettings.certificate_tol) on the benchmark problems, as JSON.

1. Margin: after k = 1..14 main-phase iterations (no certificate, no elastic phase),
   the Farkas ratio |N^T G^T z|_inf / -(h - G x_p)^T z of every lane, split by the
   final status of the complete solve: INFEASIBLE, CONVERGED, or MAX_ITER (the elastic
   solution meets A x = b to within infeasible_tol but did not converge). A lane of the
   main phase stops as certified once its ratio is <= certificate_tol; a certificate
   on a lane that would converge sends it to the elastic phase (a MAX_ITER result, not
   a wrong INFEASIBLE one), so the tolerance must stay below the smallest ratio any
   converging lane passes through (``converged_ratio_min_over_k``).
2. Effect, for each tolerance of --tols: final statuses, lanes whose status or x
   differ from the solve at the first tolerance, and main-phase iterations by final
   status. The elastic phase keeps its own tolerance (elastic_certificate_tol).

Usage: JAX_PLATFORMS=cpu .venv/bin/python experiments/certificate_margin.py --out docs/results/issue3/session9/certificate_margin_f64.json
       (--precision f32 --out docs/results/issue3/session9/certificate_margin_f32.json)
"""

from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp
import numpy as np

from cooptele.fileio import write_json


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--batch", type=int, default=8192)
    ap.add_argument("--precision", choices=["f64", "f32"], default="f64")
    ap.add_argument("--tols", type=float, nargs="+", default=[1e-6, 1e-4, 1e-3, 1e-2],
                    help="main-phase certificate tolerances compared (the first is the reference)")
    ap.add_argument("--out", default="docs/results/issue3/session9/certificate_margin_f64.json")
    args = ap.parse_args(argv)
    f64 = args.precision == "f64"
    jax.config.update("jax_enable_x64", f64)
    from cooptele.allocation import random_problems as rp
    from cooptele.allocation import socp

    dtype = jnp.float64 if f64 else jnp.float32
    chunk = 8 if f64 else None
    dims = rp.allocation_dims(3)
    keys = jax.random.split(jax.random.PRNGKey(0), args.batch)
    progs = jax.jit(jax.vmap(lambda k: rp.sample_allocation(k, dtype=dtype)))(keys)
    poly = jax.jit(jax.vmap(lambda p: rp.polyhedral_outer(p, dims)[0]))(progs)
    pdims = rp.polyhedral_outer(jax.tree.map(lambda a: a[0], progs), dims)[1]
    base = socp.F64 if f64 else socp.F32
    st = base.replace(tol=1e-5 if f64 else 1e-4, iterations=14)
    tiny = 1e-300 if f64 else 1e-30
    out = {"batch": args.batch, "precision": args.precision, "tolerance": st.tol, "certificate_tol_default": st.certificate_tol,
           "elastic_certificate_tol": st.elastic_certificate_tol, "cold_start": st.cold_start, "jax": jax.__version__,
           "problems": {}}
    for name, d, data in (("polyhedral", pdims, poly), ("socp", dims, progs)):
        elim = jax.vmap(rp.wrench_elimination)(data.A, data.b)

        def solve(s):
            return jax.jit(lambda p, e: socp.solve_batch(p, d, elim=e, settings=s, chunk=chunk))(data, elim)

        final = np.asarray(solve(st.replace(certificate_tol=args.tols[0]))[1].status)
        inf = final == socp.Status.INFEASIBLE
        conv = final == socp.Status.CONVERGED
        other = ~inf & ~conv
        margin, conv_min = {}, np.inf
        for k in range(1, 15):
            z = solve(st.replace(iterations=k, elastic=False, certificate_tol=0.0))[1].z
            ngz = jnp.max(jnp.abs(jnp.einsum("bmn,bm,bnk->bk", data.G, z, elim.N)), axis=1)
            hz = jnp.einsum("bm,bm->b", data.h - jnp.einsum("bmn,bn->bm", data.G, elim.x_p), z)
            ratio = np.where(np.asarray(hz) < 0, np.asarray(ngz / jnp.maximum(-hz, tiny)), np.inf)
            conv_min = min(conv_min, float(np.min(ratio[conv])))
            margin[str(k)] = {"infeasible_ratio_median": float(np.median(ratio[inf])),
                              "infeasible_fraction_below": {f"{t:g}": float(np.mean(ratio[inf] <= t)) for t in args.tols},
                              "converged_ratio_min": float(np.min(ratio[conv])),
                              "max_iter_ratio_min": float(np.min(ratio[other])) if other.any() else None}
        effect, ref = {}, None
        for t in args.tols:
            s = st.replace(certificate_tol=t)
            x, info = solve(s)
            mi = np.asarray(solve(s.replace(elastic=False))[1].iterations)
            x, stat = np.asarray(x), np.asarray(info.status)
            ref = (x, stat) if ref is None else ref
            same = stat == ref[1]
            effect[f"{t:g}"] = {
                "statuses": np.bincount(stat, minlength=3).tolist(),
                "status_changed": int((~same).sum()),
                "max_abs_dx_same_status": float(np.max(np.abs(x - ref[0])[same])),
                "main_iterations_infeasible_median": float(np.median(mi[inf])),
                "main_iterations_infeasible_max": int(np.max(mi[inf])),
                "main_iterations_converged_median": float(np.median(mi[conv])),
                "main_iterations_mean": float(np.mean(mi)),
            }
        out["problems"][name] = {"infeasible_lanes": int(inf.sum()), "max_iter_lanes": int(other.sum()),
                                 "converged_lanes": int(conv.sum()), "converged_ratio_min_over_k": conv_min,
                                 "ratio_after_k_iterations": margin, "effect": effect}
        print(name, "converged ratio min over k", conv_min, json.dumps(effect), flush=True)
    write_json(args.out, out, indent=2)


if __name__ == "__main__":
    main()
