"""Time the XLA path's main phase in the GPU's layout (no chunks) on this machine, as printed lines.

float32, the benchmark's polyhedral problems (seed 0) at the batch given, F32 at tol 1e-4,
14 main-phase iterations, elastic phase off, the closed-form elimination inside the timed
call; variants: ``cur`` (today's defaults), ``s7`` (session 7's, as bench_allocation.py
--defaults session7), each also ``_noblk`` (no ConeDims.blocks); ``old`` for a checkout
that predates those settings (e.g. 261ed22, via PYTHONPATH). One compile call, then three
rounds of one timed call per variant. Session 14 (2-core CPU, batch 16384): 261ed22
1.99-2.18 s, today 1.32-1.50 s, today with session 7's defaults 1.85-2.04 s
(docs/performance.md, "Session 14").

Usage: JAX_PLATFORMS=cpu PYTHONPATH=. .venv/bin/python experiments/time_main_phase_layout.py 16384 cur,s7,cur_noblk,s7_noblk
"""
from __future__ import annotations

import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from cooptele.allocation import random_problems as rp
from cooptele.allocation import socp

# session 7's float32 defaults, as experiments/bench_allocation.py --defaults session7 (kept
# literal here: the ``old`` checkout has no session_defaults to import)
S7 = dict(cold_start="lstsq", compact_after=8, refine_predictor=True, certificate_tol=1e-4, stop_stalled=False,
          elastic_dual_tol=None, backtrack=())
VARIANTS = {"old": {}, "cur": {}, "s7": S7}


def main(batch: int, variants: list[str]):
    jax.config.update("jax_enable_x64", False)
    dims = rp.allocation_dims(3)
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    progs = jax.jit(jax.vmap(lambda k: rp.sample_allocation(k, dtype=jnp.float32)))(keys)
    poly = jax.vmap(lambda p: rp.polyhedral_outer(p, dims)[0])(progs)
    pdims = rp.polyhedral_outer(jax.tree.map(lambda a: a[0], progs), dims)[1]
    base = socp.F32.replace(tol=1e-4, iterations=14, elastic=False)
    fns = {}
    for v in variants:
        st = base.replace(**VARIANTS[v.split("_")[0]])
        d = pdims.replace(blocks=()) if v.endswith("_noblk") else pdims
        fns[v] = jax.jit(lambda p, st=st, d=d: socp.solve_batch(
            p, d, elim=jax.vmap(rp.wrench_elimination)(p.A, p.b), settings=st, chunk=None))
        x, info = fns[v](poly)
        jax.block_until_ready(x)
        it = np.asarray(info.iterations)
        print(v, "median it", float(np.median(it)), "mean", float(np.mean(it)), flush=True)
    for r in range(3):
        for v in variants:
            t = time.perf_counter()
            jax.block_until_ready(fns[v](poly)[0])
            print(r, v, round(time.perf_counter() - t, 3), flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]), sys.argv[2].split(","))
