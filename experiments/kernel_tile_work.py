"""Work of the Pallas QP kernel's main phase under the solver defaults of several sessions, as JSON.

The kernel (``SolverSettings(kernel="pallas")``, cooptele.allocation.pallas_qp) runs each
tile of ``kernel_lanes`` lanes until its slowest lane is done, so its cost per problem is
the mean over tiles of the tile's largest iteration count, not the mean count per lane
(which is what the XLA path's straggler buffers approach). On one H100 (session 6, session
7's defaults) its main phase ran 12.1-14.5 M solves/s at batch 65536; on one H200 with
session 14's defaults 6.6-7.6 M/s (docs/performance.md). Its Triton IR barely changed
between those two versions (experiments/kernel_ir_ops.py: 1887 vs 1907 tokens, the same 88
reductions), so this
script asks whether the iterations it runs did: for the benchmark's 65536 polyhedral
problems (``random_problems.sample_allocation`` with seed 0 and its 8-facet outer
approximation, as experiments/bench_allocation.py), float32 at the benchmark's settings
(F32, tol 1e-4, 14 main-phase iterations, elastic phase off), on the XLA path (per lane
the same arithmetic as the kernel; counts agree within one iteration,
tests/test_socp.py::test_pallas_kernel_equals_xla_path), under today's defaults, session
9's and session 7's (bench_allocation.py --defaults): per-lane iteration counts, and per
tile of 8 and 16 consecutive lanes the largest, with the statuses.

Session 15 (``--after K ...``): the work of ``SolverSettings.kernel_buffers``, where every lane
runs K iterations on the XLA path and the kernel finishes the stragglers in buffers of
``--capacity`` lanes (lane order, as socp._on_lanes packs them): per buffer round the XLA
path runs its slowest straggler's remaining iterations over the whole buffer (each such
iteration about one launch-bound buffer iteration on a GPU), the kernel per tile of 8 its
tile's slowest.

Usage: JAX_PLATFORMS=cpu .venv/bin/python -m experiments.kernel_tile_work \
    --out docs/results/issue3/session14/kernel_tile_work.json
       JAX_PLATFORMS=cpu .venv/bin/python -m experiments.kernel_tile_work --defaults current --after 3 5 \
    --out docs/results/issue3/session15/kernel_buffer_work.json
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from cooptele.allocation import random_problems as rp
from cooptele.allocation import socp
from cooptele.fileio import write_json
from experiments.bench_allocation import session_defaults

# As experiments/bench_allocation.py --defaults (float32 values).
DEFAULTS = {k: v for k, v in session_defaults(False).items() if k in ("current", "session9", "session7")}


def buffer_work(it, k, cap, tiles):
    """Stragglers after k iterations (it > k), packed in lane order into buffers of cap lanes:
    the XLA path's buffer iterations (per round its slowest lane's remaining ones) and the
    kernel's per tile (mean over the buffer's tiles of the tile's slowest remaining)."""
    rest = it[it > k] - k
    rounds = [rest[i:i + cap] for i in range(0, rest.size, cap)]
    out = {"stragglers": int(rest.size), "capacity": cap, "rounds": len(rounds),
           "xla_buffer_iterations": [int(r.max()) for r in rounds],
           "remaining_mean": float(rest.mean()) if rest.size else 0.0}
    for t in tiles:
        tm = [np.pad(r, (0, -r.size % t)).reshape(-1, t).max(axis=1) for r in rounds]
        out[f"kernel_tile{t}_max_mean"] = [float(m.mean()) for m in tm]  # over the tiles holding stragglers
        out[f"kernel_tile{t}_tiles"] = [int(m.size) for m in tm]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch", type=int, default=65536)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tiles", type=int, nargs="+", default=[8, 16])
    ap.add_argument("--defaults", nargs="+", choices=list(DEFAULTS), default=list(DEFAULTS))
    ap.add_argument("--after", type=int, nargs="*", default=[],
                    help="also the straggler buffers after these many iterations (kernel_buffers)")
    ap.add_argument("--capacity", type=int, default=None, help="buffer lanes; default 1/8 of the batch")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", False)
    dims = rp.allocation_dims(3)
    keys = jax.random.split(jax.random.PRNGKey(args.seed), args.batch)
    progs = jax.jit(jax.vmap(lambda k: rp.sample_allocation(k, dtype=jnp.float32)))(keys)
    poly = jax.vmap(lambda p: rp.polyhedral_outer(p, dims)[0])(progs)
    pdims = rp.polyhedral_outer(jax.tree.map(lambda a: a[0], progs), dims)[1]
    elim = jax.jit(jax.vmap(rp.wrench_elimination))(poly.A, poly.b)
    base = socp.F32.replace(tol=1e-4, iterations=14, elastic=False)
    out = {"batch": args.batch, "seed": args.seed, "precision": "f32", "settings": "F32, tol 1e-4, 14 iterations, "
           "elastic off, XLA path, chunks of 8 (CPU)", "defaults": {k: {kk: list(v) if isinstance(v, tuple) else v
                                                                        for kk, v in d.items()} for k, d in DEFAULTS.items()},
           "jax": jax.__version__, "results": {}}
    cap = args.capacity or -(-args.batch // 8)
    for name, over in ((k, DEFAULTS[k]) for k in args.defaults):
        st = base.replace(**over)
        _, info = jax.jit(lambda p, e, st=st: socp.solve_batch(p, pdims, elim=e, settings=st, chunk=8))(poly, elim)
        it = np.asarray(info.iterations)
        status = np.asarray(info.status)
        r = {"iterations_mean": float(it.mean()), "iterations_median": float(np.median(it)),
             "iterations_max": int(it.max()), "iterations_hist": np.bincount(it, minlength=15).tolist(),
             "converged_fraction": float(np.mean(status == socp.Status.CONVERGED)), "tiles": {}}
        for t in args.tiles:
            tmax = it[: it.size // t * t].reshape(-1, t).max(axis=1)
            r["tiles"][str(t)] = {"tile_max_mean": float(tmax.mean()), "tile_max_median": float(np.median(tmax)),
                                  "tiles_at_cap_fraction": float(np.mean(tmax >= 14)),
                                  "work_ratio_tile_over_lane": float(tmax.mean() / it.mean())}
        r["buffers"] = {str(k): buffer_work(it, k, cap, args.tiles) for k in args.after}
        out["results"][name] = r
        print(f"{name:9s} lanes: mean {r['iterations_mean']:.2f} median {r['iterations_median']:.0f} "
              f"max {r['iterations_max']}; " + "; ".join(
                  f"tile {t}: max mean {v['tile_max_mean']:.2f} (x{v['work_ratio_tile_over_lane']:.2f}), "
                  f"at cap {v['tiles_at_cap_fraction']:.3f}" for t, v in r["tiles"].items())
              + f"; converged {r['converged_fraction']:.4f}", flush=True)
        for k, b in r["buffers"].items():
            print(f"  after {k}: {b['stragglers']} stragglers in {b['rounds']} buffer(s) of {cap}; XLA buffer "
                  f"iterations {b['xla_buffer_iterations']}; kernel tile-8 max mean {b.get('kernel_tile8_max_mean')} "
                  f"over {b.get('kernel_tile8_tiles')} tiles", flush=True)
    write_json(args.out, out)


if __name__ == "__main__":
    main()
