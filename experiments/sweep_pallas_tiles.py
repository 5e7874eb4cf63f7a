"""Tile shape of the Pallas QP kernel (SolverSettings(kernel=Kernel(...))) on a GPU, as JSON.

For each (Kernel.lanes, Kernel.warps): solves/s of ours on the polyhedral allocation
problems of bench_allocation (main phase and complete) at one batch, with the XLA path
(kernel=None) in the same run as the baseline.

Usage (device tool): python -m experiments.sweep_pallas_tiles --precision f32 --out $OUT/sweep_f32.json
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from cooptele.fileio import write_json


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--precision", choices=["f64", "f32"], default="f32")
    ap.add_argument("--batch", type=int, default=65536)
    ap.add_argument("--tiles", nargs="+", default=["8x2", "8x4", "16x2", "16x4", "16x8", "32x4", "32x8", "64x8"],
                    help="LANESxWARPS")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--kernel-elastic", action="store_true",
                    help="the elastic phase in the kernel too (socp kernel_elastic); default: main phase only")
    ap.add_argument("--out", default="runs/bench/sweep_pallas_tiles.json")
    args = ap.parse_args(argv)
    f64 = args.precision == "f64"
    jax.config.update("jax_enable_x64", f64)
    from cooptele import solver as socp
    from cooptele.allocation.program import allocation_dims
    from cooptele.testing import random_problems as rp

    dt = jnp.float64 if f64 else jnp.float32
    dims = allocation_dims(3)
    keys = jax.random.split(jax.random.PRNGKey(0), args.batch)
    progs = jax.jit(jax.vmap(lambda k: rp.sample_allocation(k, dtype=dt)))(keys)
    poly = jax.jit(jax.vmap(lambda p: rp.polyhedral_outer(p, dims)[0]))(progs)
    pdims = rp.polyhedral_outer(jax.tree.map(lambda a: a[0], progs), dims)[1]
    base = (socp.F64 if f64 else socp.F32).replace(tol=1e-6 if f64 else 1e-4, iterations=14)

    def timed(st):
        # the closed-form elimination of the wrench map, in the call (as bench_allocation's default)
        f = jax.jit(lambda p: socp.solve_batch(p, pdims, elim=jax.vmap(rp.wrench_elimination)(p.A, p.b), settings=st))
        t0 = time.perf_counter()
        x, info = jax.block_until_ready(f(poly))
        comp = time.perf_counter() - t0
        ts = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(f(poly))
            ts.append(time.perf_counter() - t0)
        t = float(np.median(ts))
        conv = float(np.mean(np.asarray(info.status) == socp.Status.CONVERGED))
        return {"solves_per_s": args.batch / t, "time_s": t, "first_call_s": comp, "converged": conv,
                "iterations_median": float(np.median(np.asarray(info.iterations)))}, x

    rows, ref = [], {}
    for label, st in [("xla", base)] + [(f"pallas {t}", base.replace(kernel=socp.Kernel(
        lanes=int(t.split("x")[0]), warps=int(t.split("x")[1]), elastic=args.kernel_elastic)))
                                        for t in args.tiles]:
        for phase, s in (("main", st.replace(elastic=False)), ("complete", st)):
            try:
                r, x = timed(s)
                if label == "xla":
                    ref[phase] = (x, r["converged"])
                r["max_abs_dx_vs_xla"] = float(jnp.max(jnp.abs(x - ref[phase][0])))
            except Exception as e:  # noqa: BLE001 - a tile that does not compile is a result
                r = {"error": f"{type(e).__name__}: {str(e)[:2000]}"}
            r.update(solver=label, phase=phase)
            rows.append(r)
            print(json.dumps(r)[:400], flush=True)
    dev = jax.devices()[0]
    out = {"device_kind": dev.device_kind, "platform": dev.platform, "jax": jax.__version__,
           "precision": args.precision, "batch": args.batch, "kernel_elastic": args.kernel_elastic,
           "tolerance": base.tol, "rows": rows}
    write_json(args.out, out, indent=2)


if __name__ == "__main__":
    main()
