"""Speed and accuracy of the force-allocation solvers, written as JSON.

Solvers, all on IDENTICAL problems from ``cooptele.allocation.random_problems``:

- ``socp``: ours (cooptele.allocation.socp) on the true SOCP (n=9, p=6, 15 linear
  rows, SOCs (4,)*6 + (3,)*6);
- ``ours_poly``, ``qpax``, ``jaxopt_osqp``: the polyhedral problem in which every
  cone is replaced by an 8-facet outer approximation (111 linear rows);
- ``clarabel_socp``, ``clarabel_poly``: Clarabel (Rust, CPU, one problem at a
  time) per-solve time over ``--clarabel-n`` problems; also the reference for
  the errors (tolerance 1e-9).

Timing: compile excluded (one warm-up call), ``block_until_ready``, median of
``--repeats`` calls. Runs unchanged on a GPU (``jax.devices()[0]`` is recorded).

Usage: python -m experiments.bench_allocation --batches 1 1024 8192 --out runs/bench/allocation_cpu.json

``--shard`` runs every JAX solver (ours, qpax, jaxopt.OSQP alike) under shard_map
over all local devices, e.g. two XLA CPU devices, one per core, with
XLA_FLAGS=--xla_force_host_platform_device_count=2 (how the batch engine runs on
a CPU).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import importlib.metadata as md
import os
import platform
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as Ps

from cooptele.testing import clarabel_ref

from cooptele import solver as socp
from cooptele.allocation.program import allocation_dims
from cooptele.testing import random_problems as rp
from cooptele.fileio import write_json


def _version(name):
    try:
        return md.version(name)
    except md.PackageNotFoundError:
        return None


def _timeit(fn, args, repeats):
    out = fn(*args)
    jax.block_until_ready(out)  # compile + warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return times, out


def _objective(prog, x):
    return 0.5 * x @ prog.P @ x + prog.q @ x


def _accuracy(x, converged, progs_np, refs):
    """Fraction converged, and max |x - x_ref|_inf, max relative objective error over Clarabel-solved lanes."""
    errs, oerrs = [], []
    for i, (xr, st) in enumerate(refs):
        if st != "Solved" or not converged[i]:
            continue
        p = jax.tree.map(lambda a: a[i], progs_np)
        errs.append(float(np.max(np.abs(x[i] - xr))))
        fr = _objective(p, xr)
        oerrs.append(abs(_objective(p, x[i]) - fr) / max(1.0, abs(fr)))
    return {
        "converged_fraction": float(np.mean(converged)),
        "max_abs_err_x": max(errs) if errs else None,
        "median_abs_err_x": float(np.median(errs)) if errs else None,
        "max_rel_err_objective": max(oerrs) if oerrs else None,
        "n_compared": len(errs),
    }


def kernel_keys(over: dict) -> dict:
    """The kernel_* entries of a settings override (they apply to the kernel entries only)."""
    return {k: v for k, v in over.items() if k.startswith("kernel")}


def with_kernel(st, over: dict):
    """``st`` with the SolverSettings entries of ``over`` and its kernel_* entries (kernel_lanes,
    kernel_elastic, ...) applied to the Kernel's fields (lanes, elastic, ...)."""
    plain = {k: v for k, v in over.items() if not k.startswith("kernel")}
    st = st.replace(**plain)
    kern = {k.removeprefix("kernel_"): v for k, v in over.items() if k.startswith("kernel_")}
    if kern and st.kernel is not None:
        st = st.replace(kernel=st.kernel.replace(**kern))
    return st


def parse_variants(specs, taken) -> dict:
    """--variant NAME:KEY=VALUE[,KEY=VALUE...] -> {NAME: {KEY: value}}; keys must be SolverSettings fields."""
    fields = {f.name for f in dataclasses.fields(socp.SolverSettings)} - {"kernel"}
    fields |= {f"kernel_{f.name}" for f in dataclasses.fields(socp.Kernel)}
    out = {}
    for spec in specs:
        name, sep, body = spec.partition(":")
        if not sep or not name.isidentifier() or name in taken or name in out:
            raise SystemExit(f"--variant {spec!r}: expected NAME:KEY=VALUE[,...] with a new identifier NAME "
                             f"(not one of {sorted(set(taken) | set(out))})")
        over = {}
        for item in filter(None, body.split(",")):
            key, eq, val = item.partition("=")
            if not eq or key not in fields:
                raise SystemExit(f"--variant {spec!r}: {item!r} is not KEY=VALUE with KEY a SolverSettings field "
                                 f"({', '.join(sorted(fields))})")
            try:
                over[key] = ast.literal_eval(val)
            except (ValueError, SyntaxError):
                raise SystemExit(f"--variant {spec!r}: the value of {key} ({val!r}) is not a Python literal")
        out[name] = over
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 1024, 8192, 65536])
    ap.add_argument("--out", default="runs/bench/allocation_cpu.json")
    ap.add_argument("--precision", choices=["f64", "f32"], default="f64")
    ap.add_argument("--tol", type=float, default=None, help="all solvers; default 1e-6 (f64) / 1e-4 (f32)")
    ap.add_argument("--ours-tol", type=float, default=None,
                    help="ours only: a tolerance other than --tol (e.g. tighter, to match the baselines' accuracy "
                         "against Clarabel; their criteria differ: ours relative, qpax absolute)")
    ap.add_argument("--certificate-tol", type=float, default=None,
                    help="ours: the main phase's infeasibility certificate tolerance (socp certificate_tol); default the "
                         "solver's")
    ap.add_argument("--iterations", type=int, default=14, help="ours, main phase (fixed count)")
    ap.add_argument("--chunk", type=int, default=None, help="ours: lanes per chunk; default 8 on CPU, none on GPU")
    ap.add_argument("--buffer", type=int, default=None, help="ours: straggler/elastic buffer lanes; default 4 x chunk")
    ap.add_argument("--kernel", choices=["xla", "pallas"], default="xla",
                    help="ours on the polyhedral QP: socp SolverSettings.kernel (pallas: one fused kernel per tile); "
                         "(with --xla-twin the xla path runs too, as ours_poly_xla*, in the same run)")
    ap.add_argument("--elimination", choices=["closed", "qr"], nargs="+", default=["closed"],
                    help="ours: how the wrench equality (14) is eliminated, inside the timed call: closed = "
                         "random_problems.wrench_elimination (squeeze modes and the closed-form right inverse, read "
                         "off A), qr = socp's generic Householder QR of A. Several: ours runs once per entry, the "
                         "first under the plain names, the others with the suffix _<entry> (e.g. ours_poly_qr)")
    ap.add_argument("--xla-twin", action="store_true", help="with --kernel pallas: also ours on the xla path")
    ap.add_argument("--kernel-lanes", type=int, default=16)
    ap.add_argument("--kernel-warps", type=int, default=4)
    ap.add_argument("--kernel-elastic", choices=["off", "on"], nargs="+", default=["off"],
                    help="with --kernel pallas: the elastic phase in the kernel too (socp kernel_elastic); several: "
                         "one run each, the first under the plain names, a later 'on' with the suffix _kel ('off': _nokel)")
    ap.add_argument("--blocks", choices=["on", "off"], nargs="+", default=["on"],
                    help="ours: ConeDims.blocks declared (on: the elastic phase works on each row's vehicle, "
                         "lanes._BlockedG; linear cones only, the SOCP keeps dense rows) or not (off: dense 9-column "
                         "elastic rows); several: the first plain, a later 'off' with the suffix _dense ('on': _blocks)")
    ap.add_argument("--variant", action="append", default=[], metavar="NAME:KEY=VALUE[,KEY=VALUE...]",
                    help="ours: one more set of SolverSettings overrides, run after the defaults under the "
                         "suffix _NAME (values as Python literals), e.g. --variant ca3:compact_after=3; repeatable")
    ap.add_argument("--qpax-max-iter", type=int, default=30)
    ap.add_argument("--osqp-maxiter", type=int, default=4000)
    ap.add_argument("--osqp-max-batch", type=int, default=1024, help="OSQP is slow; skip larger batches")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--interleave", action="store_true",
                    help="per batch, time the solvers in alternation (round r calls every solver once, odd rounds in "
                         "reverse order): run-to-run drift of a shared machine then hits all solvers alike, and no "
                         "solver always runs first (the first call can read up to 13 %% low); medians per solver")
    ap.add_argument("--clarabel-n", type=int, default=200)
    ap.add_argument("--accuracy-n", type=int, default=200, help="lanes compared with Clarabel")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip", nargs="*", default=[], help="solvers to skip: qpax jaxopt_osqp clarabel socp")
    ap.add_argument("--shard", action="store_true",
                    help="every JAX solver (ours, qpax, OSQP alike) runs under shard_map over all local devices, "
                         "the batch split evenly (e.g. XLA_FLAGS=--xla_force_host_platform_device_count=2: one per core)")
    args = ap.parse_args(argv)

    f64 = args.precision == "f64"
    jax.config.update("jax_enable_x64", f64)
    dtype = jnp.float64 if f64 else jnp.float32
    tol = args.tol if args.tol is not None else (1e-6 if f64 else 1e-4)
    base = socp.F64 if f64 else socp.F32
    settings = base.replace(tol=tol if args.ours_tol is None else args.ours_tol, iterations=args.iterations)
    if args.certificate_tol is not None:
        settings = settings.replace(certificate_tol=args.certificate_tol)
    main_only = settings.replace(elastic=False)
    chunk = args.chunk if args.chunk is not None else (8 if jax.default_backend() == "cpu" else None)

    dims = allocation_dims(3)
    bmax = max(args.batches + [args.accuracy_n, args.clarabel_n])
    keys = jax.random.split(jax.random.PRNGKey(args.seed), bmax)
    progs_all = jax.jit(jax.vmap(lambda k: rp.sample_allocation(k, dtype=dtype)))(keys)
    poly_all, pdims = jax.vmap(lambda p: rp.polyhedral_outer(p, dims)[0])(progs_all), rp.polyhedral_outer(
        jax.tree.map(lambda a: a[0], progs_all), dims
    )[1]

    n_dev = len(jax.devices()) if args.shard else 1
    mesh = Mesh(np.array(jax.devices()), ("b",)) if args.shard else None

    def _compile(fn):
        """jit; with --shard, shard_map over the devices (a batch smaller than the device count runs unsharded)."""
        plain = jax.jit(fn)
        if mesh is None:
            return plain
        sharded = jax.jit(jax.shard_map(fn, mesh=mesh, in_specs=Ps("b"), out_specs=Ps("b"), check_vma=False))
        return lambda p: sharded(p) if p.q.shape[0] % n_dev == 0 and p.q.shape[0] >= n_dev else plain(p)

    def _place(data):
        if mesh is None or data.q.shape[0] % n_dev:
            return data
        return jax.device_put(data, NamedSharding(mesh, Ps("b")))

    def ours(p, d, st, elimination):
        elim = jax.vmap(rp.wrench_elimination)(p.A, p.b) if elimination == "closed" else None
        return socp.solve_batch(p, d, elim=elim, settings=st, chunk=chunk, buffer=args.buffer)

    solvers = {}
    # "_main_phase": elastic phase off, i.e. the cost when no lane is infeasible (the usual
    # simulation step); the plain entries include the elastic re-solve of infeasible lanes.
    args.blocks = list(dict.fromkeys(args.blocks))  # a repeated entry would overwrite its own names
    kel_modes = list(dict.fromkeys(args.kernel_elastic)) if args.kernel != "xla" else ["off"]
    args.defaults = ["current"]  # the solver's defaults (plain names), then each --variant (suffix _NAME)
    starts = {"current": {}}
    for name, over in parse_variants(args.variant, starts).items():
        starts[name] = over
        args.defaults.append(name)
    for el, cs in ((e, c) for e in args.elimination for c in args.defaults):
        for blk in args.blocks:
            d_s, d_p = (dims, pdims) if blk == "on" else (dims.replace(blocks=()), pdims.replace(blocks=()))
            for kel in kel_modes:
                # names: the first entry of each option plain, the others by value (never by position)
                sfx = ("" if el == args.elimination[0] else "_" + el) \
                    + ("" if cs == args.defaults[0] else "_" + cs) \
                    + ("" if blk == args.blocks[0] else {"off": "_dense", "on": "_blocks"}[blk]) \
                    + ("" if kel == kel_modes[0] else {"on": "_kel", "off": "_nokel"}[kel])
                first_kel = kel == kel_modes[0]
                for nm, st in (("", settings), ("_main_phase", main_only)):
                    st = with_kernel(st, {k: v for k, v in starts[cs].items() if not k.startswith("kernel")})
                    if nm and not first_kel:  # the main phase does not depend on kernel_elastic
                        continue
                    if "socp" not in args.skip and first_kel:
                        solvers["socp" + sfx + nm] = (_compile(lambda p, st=st, el=el, d=d_s: ours(p, d, st, el)), "socp")
                    # a variant's kernel_* keys override the kernel options (its tile, kernel_elastic)
                    kernel = None if args.kernel == "xla" else socp.Kernel(
                        lanes=args.kernel_lanes, warps=args.kernel_warps, elastic=kel == "on")
                    pst = with_kernel(st.replace(kernel=kernel), kernel_keys(starts[cs]))
                    solvers["ours_poly" + sfx + nm] = (_compile(lambda p, st=pst, el=el, d=d_p: ours(p, d, st, el)), "poly")
                    # the xla twin of a variant that sets kernel_* keys only is the plain entry's: not rerun
                    twin_differs = cs == args.defaults[0] or set(starts[cs]) - set(kernel_keys(starts[cs]))
                    if args.kernel != "xla" and args.xla_twin and first_kel and twin_differs:
                        solvers["ours_poly_xla" + sfx + nm] = (
                            _compile(lambda p, st=st, el=el, d=d_p: ours(p, d, st, el)), "poly")
    notes = {}
    if "qpax" not in args.skip:
        try:
            import qpax

            def qp(p):
                x, s, z, y, conv, it = qpax.solve_qp(
                    p.P, p.q, p.A, p.b, p.G, p.h, backend="e", solver_tol=tol, max_iter=args.qpax_max_iter
                )
                return x, conv, it

            solvers["qpax"] = (_compile(jax.vmap(qp)), "poly")
        except ImportError as e:
            notes["qpax"] = f"skipped: qpax not importable ({e}); pip install qpax==0.1.4"
    if "jaxopt_osqp" not in args.skip:
        try:
            from jaxopt import OSQP

            osqp = OSQP(tol=tol, maxiter=args.osqp_maxiter)

            def op(p):
                sol = osqp.run(params_obj=(p.P, p.q), params_eq=(p.A, p.b), params_ineq=(p.G, p.h))
                return sol.params.primal, sol.state.status == 1, sol.state.iter_num

            solvers["jaxopt_osqp"] = (_compile(jax.vmap(op)), "poly")
        except ImportError as e:
            notes["jaxopt_osqp"] = f"skipped: jaxopt not importable ({e}); pip install jaxopt==0.8.5"

    # Clarabel: references and CPU timing.
    take = lambda t, n: jax.tree.map(lambda a: np.asarray(a[:n], np.float64), t)  # noqa: E731
    na = args.accuracy_n
    socp_np, poly_np = take(progs_all, max(na, args.clarabel_n)), take(poly_all, max(na, args.clarabel_n))
    one = lambda t, i: jax.tree.map(lambda a: a[i], t)  # noqa: E731
    refs = {"socp": [], "poly": []}
    results = {}
    if "clarabel" not in args.skip:
        for kind, data, d in (("socp", socp_np, dims), ("poly", poly_np, pdims)):
            solve_t, total_t, status = [], [], []
            for i in range(max(na, args.clarabel_n)):
                x, st, ts, tt = clarabel_ref.solve(one(data, i), d)
                refs[kind].append((x, st))
                if i < args.clarabel_n:
                    solve_t.append(ts)
                    total_t.append(tt)
                    status.append(st)
            results[f"clarabel_{kind}"] = {
                "per_solve_s_median": float(np.median(solve_t)),
                "per_solve_with_setup_s_median": float(np.median(total_t)),
                "solves_per_s_single_core": 1.0 / float(np.median(total_t)),
                "n": args.clarabel_n,
                "solved_fraction": float(np.mean([s == "Solved" for s in status])),
                "tolerance": 1e-9,
            }

    dev = jax.devices()[0]

    def _write(complete):
        """The JSON report of the results so far (after each solver, so a run cut short keeps them)."""
        report = {
            "complete": complete,  # False: written after a solver, before the run ended
            "benchmark": "force allocation, n=9 p=6; SOCP 15 lin + (4,)*6 + (3,)*6; polyhedral 8-facet outer: 111 lin",
            "device_kind": dev.device_kind,
            "platform": dev.platform,
            "cpu_count": os.cpu_count(),
            "devices": n_dev,
            "sharded": bool(args.shard),
            "host": platform.processor() or platform.machine(),
            "precision": args.precision,
            "tolerance": tol,
            "tolerance_ours": settings.tol,
            "certificate_tol_ours": settings.certificate_tol,
            "ours": {
                "iterations": settings.iterations,
                "elastic_iterations": settings.elastic_iterations,
                "chunk": chunk,
                "buffer": args.buffer or (4 * chunk if chunk else None),  # solve_batch's default
                "compact_after": socp.compaction_start(settings),
                "variants": {cs: dict(starts[cs], names="plain" if cs == args.defaults[0] else "suffix _" + cs)
                             for cs in args.defaults},
                "elimination": {el: ("random_problems.wrench_elimination" if el == "closed" else "socp Householder QR")
                                + ", in the timed call; solver names " + ("plain" if el == args.elimination[0] else "suffix _" + el)
                                for el in args.elimination},
                "kernel": args.kernel,
                "kernel_lanes": args.kernel_lanes,
                "kernel_warps": args.kernel_warps,
                "kernel_elastic": args.kernel_elastic,
                "blocks": args.blocks,
                "criterion": "relative: dual, primal residual and gap <= tol (see socp._converged)",
            },
            "qpax": {"backend": "explicit", "max_iter": args.qpax_max_iter, "criterion": "absolute |KKT|_inf <= tol"},
            "jaxopt_osqp": {"maxiter": args.osqp_maxiter, "max_batch": args.osqp_max_batch},
            "timing": f"median of {args.repeats} calls after one warm-up (compile) call; block_until_ready"
                      + ("; the solvers called in alternation, one call each per round, odd rounds in reverse order"
                         if args.interleave else ""),
            "versions": {k: _version(k) for k in ("jax", "jaxlib", "qpax", "jaxopt", "clarabel", "numpy")},
            "python": sys.version.split()[0],
            "notes": notes,
            "results": results,
        }
        write_json(args.out, report, indent=2, label="" if complete else " (partial)")

    pre = {}
    if args.interleave:
        for b in args.batches:
            live = {nm: (fn, _place(jax.tree.map(lambda a: a[:b], progs_all if kind == "socp" else poly_all)))
                    for nm, (fn, kind) in solvers.items() if not (nm == "jaxopt_osqp" and b > args.osqp_max_batch)}
            outs, first = {}, {}
            for nm, (fn, d) in live.items():  # compile + warm-up
                t0 = time.perf_counter()
                outs[nm] = jax.block_until_ready(fn(d))
                first[nm] = time.perf_counter() - t0
                print(f"  warm-up {nm:12s} batch {b:6d}: {first[nm]:.1f} s (compile + run)", flush=True)
            times = {nm: [] for nm in live}
            for r in range(args.repeats):  # odd rounds in reverse order: no solver always runs first
                for nm, (fn, d) in (list(live.items()) if r % 2 == 0 else list(live.items())[::-1]):
                    t0 = time.perf_counter()
                    jax.block_until_ready(fn(d))
                    times[nm].append(time.perf_counter() - t0)
                    print(f"  round {r} {nm:12s} batch {b:6d}: {b / times[nm][-1]:10.0f} solves/s", flush=True)
            for nm in live:
                pre[(nm, b)] = (times[nm], outs[nm], first[nm])
            del live, outs

    for name, (fn, kind) in solvers.items():
        entry = {"problem": kind, "batches": {}}
        data_all = progs_all if kind == "socp" else poly_all
        for b in args.batches:
            if name == "jaxopt_osqp" and b > args.osqp_max_batch:
                continue
            data = _place(jax.tree.map(lambda a: a[:b], data_all))
            first_s = None
            if args.interleave:
                ts, out, first_s = pre[(name, b)]
            else:
                ts, out = _timeit(fn, (data,), args.repeats if b < 65536 else max(2, args.repeats // 2))
            t = float(np.median(ts))
            if name.startswith(("socp", "ours_poly")):
                x, info = out
                conv = np.asarray(info.status) == socp.Status.CONVERGED
                it = np.asarray(info.iterations)
            else:
                x, conv, it = out
                conv = np.asarray(conv).astype(bool)
                it = np.asarray(it)
            entry["batches"][str(b)] = {
                "time_s": t,
                "solves_per_s": b / t,
                "times_s": [float(v) for v in ts],  # every timed call: min(times) is the least disturbed one
                "solves_per_s_best": b / float(np.min(ts)),
                "converged_fraction": float(np.mean(conv)),
                "iterations_median": float(np.median(it)),
                "iterations_max": int(np.max(it)),
                "first_call_s": first_s,  # compile + the warm-up call (--interleave only)
            }
            print(f"{name:12s} batch {b:6d}: {b / t:10.0f} solves/s  converged {np.mean(conv):.3f}", flush=True)
        # accuracy on the first accuracy_n lanes (one separate call)
        if refs[kind]:
            data = jax.tree.map(lambda a: a[:na], data_all)
            out = fn(data)
            if name.startswith(("socp", "ours_poly")):
                x, info = out
                conv = np.asarray(info.status) == socp.Status.CONVERGED
            else:
                x, conv, _ = out
                conv = np.asarray(conv).astype(bool)
            entry["accuracy_vs_clarabel"] = _accuracy(
                np.asarray(x, np.float64), conv, socp_np if kind == "socp" else poly_np, refs[kind]
            )
            entry["accuracy_vs_clarabel"]["clarabel_solved"] = int(sum(s == "Solved" for _, s in refs[kind][:na]))
        results[name] = entry
        _write(False)

    _write(True)


if __name__ == "__main__":
    main()
