"""Count the operations of the Pallas QP kernel's Triton IR (main phase), without a GPU.

Lowers ``pallas_qp.run`` for 3 unknowns, 111 rows, float32, 8 lanes x 2 warps (the
benchmark's main-phase kernel) against an abstract sm_90 target, as
experiments/lower_pallas_qp.py does, with the kernel's debug print on, and counts the
tt.*, arith.* and math.* tokens (operations, and the pointer type tt.ptr) of the Triton
module it prints. Run it on another
checkout (PYTHONPATH=that/tree) to compare two versions of the kernel; ``--no-stop-stalled``
for a version without that argument or with it off. Session 14: 1887 tokens at 261ed22
(the kernel measured on the H100 in session 6) against 1907 now (stop_stalled on), 88
reductions (tt.reduce) in both (docs/performance.md).

Usage: PYTHONPATH=. .venv/bin/python experiments/kernel_ir_ops.py [--no-stop-stalled]
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import io
import re

import jax
import jax.numpy as jnp
from jax import export
from jax._src import gpu_info  # private: the abstract target of the lowering
from jax.experimental import pallas as pl

gpu_info.get_gpu_info = lambda: gpu_info.GpuInfo(gpu_version=None, arch_name="9.0", compute_capability=90)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--no-stop-stalled", action="store_true", help="omit stop_stalled (older kernels lack it)")
    args = ap.parse_args(argv)
    from cooptele.allocation import pallas_qp

    orig = pl.pallas_call
    pallas_qp.pl.pallas_call = lambda *a, **k: orig(*a, **dict(k, debug=True))
    extra = {} if args.no_stop_stalled else dict(stop_stalled=True)
    dt, k, L, M = jnp.float32, 3, 64, 111
    sds = jax.ShapeDtypeStruct
    shapes = (sds((k, k, L), dt), sds((k, L), dt), sds((L,), dt), sds((k, M, L), dt), sds((M, L), dt), sds((k, L), dt),
              sds((M, L), dt), sds((M, L), dt), sds((L,), bool), sds((L,), jnp.int32), sds((L,), bool))
    f = jax.jit(lambda *a: pallas_qp.run(*a, degree=M, n_iter=14, tol=1e-4, dual_tol=None, step_fraction=0.99, refine=True,
                                         cert_tol=1e-3, interpret=False, lanes=8, warps=2, **extra))
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        try:
            export.export(f, platforms=["cuda"])(*shapes)
        except Exception as e:  # noqa: BLE001  export refuses the Triton custom call after lowering
            if "xla.gpu.triton" not in str(e):
                raise
    text = buf.getvalue()
    module = text[text.index("module @"):] if "module @" in text else ""
    if not module:
        raise SystemExit("no Triton module printed (pallas_call debug output changed?)")
    ops = collections.Counter(re.findall(r"\b((?:tt|arith|math)\.[a-z_]+)", module))
    print(f"{sum(ops.values())} tokens; " + ", ".join(f"{n} {o}" for o, n in ops.most_common(12)))


if __name__ == "__main__":
    main()
