"""Lower the Pallas QP kernel (cooptele.allocation.pallas_qp) to Triton IR without a GPU.

Checks that every operation of the kernels (main phase: 3 unknowns; elastic phase: 9, dense and
blocked, see lanes._BlockedG)
has a Triton lowering, in float32 and float64, against an abstract sm_90 (H100) target:
jax.export lowers the jitted call for platform "cuda" (the export step itself then
refuses the Triton custom call, which is expected and reported as success). PTX
compilation and speed need the GPU (experiments/gpu_session.sh D).

Tiles (LANESxWARPS, --tiles): the default 16x4 and one lane per tile (1x4, the elastic
kernel's candidate tile, SolverSettings.kernel_elastic_lanes).

Usage: .venv/bin/python experiments/lower_pallas_qp.py [--tiles 16x4 1x4]
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
from jax import export
from jax._src import gpu_info  # private: the abstract target of the lowering

gpu_info.get_gpu_info = lambda: gpu_info.GpuInfo(gpu_version=None, arch_name="9.0", compute_capability=90)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tiles", nargs="+", default=["16x4", "1x4"], help="LANESxWARPS")
    args_ = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    from cooptele.allocation import pallas_qp

    ok = True
    cases = [(dt, k, blocked, tile) for tile in args_.tiles for dt in (jnp.float32, jnp.float64)
             for k, blocked in ((3, False), (9, False), (9, True))]
    for dt, k, blocked, tile in cases:
        lanes, warps = (int(v) for v in tile.split("x"))
        L, M = 64, 111
        sds = jax.ShapeDtypeStruct
        kg = 3 if blocked else k  # blocked: the elastic phase with ConeDims.blocks (3 x 37 rows)
        args = (sds((k, k, L), dt), sds((k, L), dt), sds((L,), dt), sds((kg, M, L), dt), sds((M, L), dt),
                sds((k, L), dt), sds((M, L), dt), sds((M, L), dt), sds((L,), bool), sds((L,), jnp.int32),
                sds((L,), bool))
        extra = dict(runs=((0, 37), (37, 74), (74, 111))) if blocked else {}
        f = jax.jit(lambda *a, extra=extra, blocked=blocked: pallas_qp.run(
            *a[:11], degree=M, n_iter=14, tol=1e-4, dual_tol=None, step_fraction=0.99, refine=True, cert_tol=1e-6,
            interpret=False, basis=a[11] if blocked else None, lanes=lanes, warps=warps, **extra))
        if blocked:
            args = args + (sds((9, 9, L), dt),)
        try:
            export.export(f, platforms=["cuda"])(*args)
            res = "lowered and exported"
        except Exception as e:  # noqa: BLE001
            msg = str(e)
            if "custom call safety check" in msg and "xla.gpu.triton" in msg:
                res = "lowered to Triton IR (export refuses the Triton custom call, as expected)"
            else:
                res, ok = "FAILED: " + msg[-2000:], False
        print(f"{tile} {jnp.dtype(dt).name} k={k}{' blocked' if blocked else ''}: {res}", flush=True)
    raise SystemExit(0 if ok else 1)


if __name__ == "__main__":
    main()
