"""How long the elastic phase's loops run with and without stopping stalled lanes, as JSON.

socp's ``SolverSettings.stop_stalled`` stops a lane whose step was rejected (and that is
not converged) in a while loop: its iterate is unchanged, so it would recompute and reject
the same step until the loop's iteration cap. The outputs are bitwise the same
(tests/test_socp.py::test_stalled_lanes_stop_without_changing_results); what changes is
how long a loop that holds such a lane runs. This script measures that on the benchmark
problems (``random_problems.sample_allocation``, as experiments/bench_allocation.py), for
the lanes the main phase leaves to the elastic phase:

- whether the complete solve's outputs (x and every SolverInfo field) are bitwise equal;
- per lane: the elastic iteration at which it stops (steps + 1: the test at the start of
  the next iteration; the cap for a lane that never stops), with and without the stop;
- per group of G consecutive elastic lanes (G = 8: a tile of the GPU kernel; G = 32: the
  CPU benchmark's elastic buffers; G = all: one buffer holding every elastic lane, as on a
  GPU at batch 65536, buffer 1/8 of the batch): the iterations the group runs (the max of
  its lanes), mean over groups. On the XLA path each iteration of a buffer is a fixed
  number of kernel launches whatever its width, so this is its cost on a GPU.

Usage: JAX_PLATFORMS=cpu .venv/bin/python experiments/stalled_lanes.py --out docs/results/issue3/session10/stalled_lanes.json
"""

from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp
import numpy as np

from cooptele.fileio import write_json


def _elastic_run(progs, dims, settings, flag, rp, socp):
    """The elastic iterations of socp._phase2 on every lane of ``progs`` (batch-major)."""
    from cooptele.allocation import cones
    last = lambda t: jax.tree.map(lambda a: jnp.moveaxis(a, 0, -1), t)  # noqa: E731
    elim = jax.vmap(rp.wrench_elimination)(progs.A, progs.b)
    prog_i, el = socp._prepare(last(progs), dims, last(elim))
    idims = cones._internal_dims(dims)
    lay = cones._layout_internal(idims)
    st = socp.elastic_run_settings(settings).replace(stop_stalled=flag)
    core = socp._elastic(prog_i, el, settings.elastic_penalty, None if lay[2] else idims)
    it, _ = socp._run(core, socp._cold_start(core, lay), lay, idims.degree, st, settings.elastic_iterations,
                      refine=True, early_exit=True)
    return it


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batches", type=int, nargs="+", default=[8192, 65536])
    ap.add_argument("--precisions", nargs="+", choices=["f64", "f32"], default=["f32", "f64"])
    ap.add_argument("--groups", type=int, nargs="+", default=[8, 32])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="docs/results/issue3/session10/stalled_lanes.json")
    args = ap.parse_args(argv)
    rows = []
    for prec in args.precisions:
        jax.config.update("jax_enable_x64", prec == "f64")
        from cooptele.allocation import random_problems as rp
        from cooptele.allocation import socp

        dtype = jnp.float64 if prec == "f64" else jnp.float32
        base = (socp.F64.replace(tol=1e-5) if prec == "f64" else socp.F32).replace(iterations=14)  # as the benchmark
        dims = rp.allocation_dims(3)
        for B in args.batches:
            keys = jax.random.split(jax.random.PRNGKey(args.seed), B)
            progs = jax.jit(jax.vmap(lambda k: rp.sample_allocation(k, dtype=dtype)))(keys)
            poly = jax.vmap(lambda p: rp.polyhedral_outer(p, dims)[0])(progs)
            pdims = rp.polyhedral_outer(jax.tree.map(lambda a: a[0], progs), dims)[1]
            for name, p, d in (("poly", poly, pdims), ("socp", progs, dims)):
                elim = jax.vmap(rp.wrench_elimination)(p.A, p.b)
                _, info = jax.jit(lambda pb, e: socp.solve_batch(pb, d, elim=e, settings=base.replace(elastic=False),
                                                                 chunk=8))(p, elim)
                # the complete solve (as the CPU benchmark: chunks of 8, buffers of 32) with and without the stop
                full = [jax.jit(lambda pb, e, f=f: socp.solve_batch(pb, d, elim=e, settings=base.replace(stop_stalled=f),
                                                                    chunk=8))(p, elim) for f in (False, True)]
                equal = all(np.array_equal(np.asarray(a), np.asarray(b))
                            for a, b in zip(jax.tree.leaves(full[0]), jax.tree.leaves(full[1])))
                idx = np.flatnonzero(np.asarray(info.status) != socp.Status.CONVERGED)
                pe = jax.tree.map(lambda a: a[idx], p)
                cap = base.elastic_iterations
                stop = {}
                for flag in (False, True):
                    it = jax.jit(lambda pb, f=flag: _elastic_run(pb, d, base, f, rp, socp))(pe)
                    done, steps, cert = (np.asarray(v) for v in (it.done, it.steps, it.cert))
                    stop[flag] = np.where(done, np.minimum(steps + 1, cap), cap)
                    if flag:
                        n_stopped_unconverged = int(cert.sum())
                n = len(idx)
                row = dict(precision=prec, batch=B, problem=name, elastic_lanes=n, outputs_bitwise_equal=equal,
                           stopped_unconverged=n_stopped_unconverged,
                           lane_iterations_mean={"off": float(stop[False].mean()), "on": float(stop[True].mean())},
                           groups={})
                for g in args.groups + [n]:
                    m = -(-n // g) * g
                    for flag in (False, True):
                        s = np.concatenate([stop[flag], np.zeros(m - n, stop[flag].dtype)]).reshape(-1, g).max(axis=1)
                        row["groups"].setdefault("all" if g == n else str(g), {})["on" if flag else "off"] = float(s.mean())
                rows.append(row)
                print(json.dumps(row))
    out = dict(benchmark="stalled_lanes", cap=int(base.elastic_iterations), rows=rows,
               versions={"jax": jax.__version__}, seed=args.seed)
    write_json(args.out, out, indent=1)


if __name__ == "__main__":
    main()
