"""What declaring ``ConeDims.blocks`` adds to the traced main phase of the kernel path.

Session 36 (one H100): with blocks declared the kernel's main phase ran 6.2 M solves/s
against 16.6 without (docs/performance.md, "Session 36", stage X4). This traces
``socp.solve_batch`` (float32, polyhedral problems, ``kernel="pallas"``, elastic phase off)
with and without blocks and prints the top-level primitives that differ and the operand
shapes of the ``pallas_call``. CPU only (tracing, nothing runs):

    JAX_PLATFORMS=cpu .venv/bin/python experiments/blocks_jaxpr_diff.py
"""

from __future__ import annotations

import collections

import jax
import jax.numpy as jnp

from cooptele.allocation import random_problems as rp
from cooptele.allocation import socp


def main(batch: int = 64):
    dims = rp.allocation_dims(3)
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    progs = jax.vmap(lambda k: rp.sample_allocation(k, dtype=jnp.float32))(keys)
    poly = jax.vmap(lambda p: rp.polyhedral_outer(p, dims)[0])(progs)
    pdims = rp.polyhedral_outer(jax.tree.map(lambda a: a[0], progs), dims)[1]
    st = socp.F32.replace(kernel="pallas", kernel_lanes=8, kernel_warps=2, elastic=False)
    counts, operands = {}, {}
    for name, d in (("blocks", pdims), ("no blocks", pdims.replace(blocks=()))):
        cj = jax.make_jaxpr(lambda p, d=d: socp.solve_batch(p, d, settings=st))(poly)
        counts[name] = collections.Counter(e.primitive.name for e in cj.jaxpr.eqns)
        operands[name] = [[tuple(v.aval.shape) for v in e.invars] for e in cj.jaxpr.eqns
                          if e.primitive.name == "pallas_call"]
    a, b = counts["blocks"], counts["no blocks"]
    diff = {k: (a[k], b[k]) for k in sorted(set(a) | set(b)) if a[k] != b[k]}
    print("top-level primitives that differ (blocks, no blocks):", diff)
    same = operands["blocks"] == operands["no blocks"]
    print("pallas_call operands equal:", same, operands["blocks"])


if __name__ == "__main__":
    main()
