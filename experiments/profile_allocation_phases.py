"""Where the CPU time of one batched allocation solve goes, as JSON (polyhedral problems, float64).

Per-problem cost of: 0 iterations (set-up, elimination by QR, final SolverInfo), the same
with the elimination given, 8 iterations (the chunked first phase), the main phase
(stragglers included) with and without the elimination given, with the closed-form
elimination of the wrench map computed in the call, and the complete solve (elastic
phase included), by QR and closed form. Each case is jitted once and the cases are timed in
alternation (median of --repeats rounds), so drift of a shared machine hits all alike;
differences of consecutive rows are the phases.

Usage: JAX_PLATFORMS=cpu .venv/bin/python experiments/profile_allocation_phases.py \\
    --out docs/results/issue3/allocation_phases_cpu.json
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import numpy as np

from cooptele.fileio import write_json


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--batch", type=int, default=8192)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default="docs/results/issue3/allocation_phases_cpu.json")
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    from cooptele.allocation import random_problems as rp
    from cooptele.allocation import socp

    B = args.batch
    dims = rp.allocation_dims(3)
    progs = jax.jit(jax.vmap(lambda k: rp.sample_allocation(k)))(jax.random.split(jax.random.PRNGKey(0), B))
    poly = jax.jit(jax.vmap(lambda p: rp.polyhedral_outer(p, dims)[0]))(progs)
    pdims = rp.polyhedral_outer(jax.tree.map(lambda a: a[0], progs), dims)[1]
    st = socp.F64.replace(tol=1e-5, iterations=14)
    elim = jax.jit(jax.vmap(lambda pr: socp.eliminate(pr.A, pr.b)))(poly)
    cases = {
        "0 iterations": (st.replace(iterations=0, elastic=False), None),
        "0 iterations, elimination given": (st.replace(iterations=0, elastic=False), elim),
        "8 iterations": (st.replace(iterations=8, elastic=False), None),
        "main phase": (st.replace(elastic=False), None),
        "main phase, elimination given": (st.replace(elastic=False), elim),
        "main phase, closed-form elimination": (st.replace(elastic=False), "closed"),
        "complete, closed-form elimination": (st, "closed"),
        "complete": (st, None),
    }
    fns = {}
    for k, (s, el) in cases.items():
        if isinstance(el, str):  # computed inside the call from A (random_problems.wrench_elimination)
            f = jax.jit(lambda p, _, s=s: socp.solve_batch(p, pdims, elim=jax.vmap(rp.wrench_elimination)(p.A, p.b),
                                                           settings=s, chunk=8))
            el = None
        else:
            f = jax.jit(lambda p, el, s=s: socp.solve_batch(p, pdims, elim=el, settings=s, chunk=8))
        jax.block_until_ready(f(poly, el))
        fns[k] = (f, el)
    times = {k: [] for k in fns}
    for _ in range(args.repeats):
        for k, (f, el) in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(f(poly, el))
            times[k].append(time.perf_counter() - t0)
    rows = {k: {"us_per_problem": 1e6 * float(np.median(v)) / B, "solves_per_s": B / float(np.median(v))}
            for k, v in times.items()}
    for k, r in rows.items():
        print(f"{k:34s} {r['us_per_problem']:6.1f} us/problem  {r['solves_per_s']:8.0f}/s", flush=True)
    out = {"batch": B, "chunk": 8, "tolerance": st.tol, "device_kind": jax.devices()[0].device_kind,
           "cpu_count": os.cpu_count(), "jax": jax.__version__, "rows": rows}
    write_json(args.out, out, indent=2)


if __name__ == "__main__":
    main()
