"""The main phase and the elastic re-solve, straggler buffers, chunks, the starts, and the
forward solve of a batch of lanes."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from cooptele.solver import pallas_qp
from cooptele.solver.cones import (
    ConeDims,
    _block_runs,
    _jordan_inv,
    _layout,
    _layout_internal,
    _min_eig,
    _shift_identity,
    _soft_rows,
)
from cooptele.solver.elimination import Elimination, _eliminate
from cooptele.solver.ipm import _amax, _converged, _Core, _Iterate, _residuals, _run
from cooptele.solver.lanes import (
    _WIDE_LANES,
    _BlockedG,
    _cgram,
    _cmtv,
    _cmv,
    _gram,
    _mm,
    _mtv,
    _mv,
    _spd_solve,
    _t,
)
from cooptele.solver.types import ConeProgram, SolverSettings, Status
from cooptele.struct import pytree_dataclass

_COMPACT_MIN_LANES = 8
# The elastic phase (3 + 6 unknowns) runs in buffers of at least this many lanes, so
# that its small linear algebra is unrolled (see _unrolled).
_ELASTIC_MIN_BUFFER = _WIDE_LANES


def _capacity(L, settings):
    """Lanes per straggler buffer, or 0 when compaction is off for L lanes."""
    if settings.compact_fraction <= 0 or L < _COMPACT_MIN_LANES:
        return 0
    return max(1, int(np.ceil(settings.compact_fraction * L)))


def _on_lanes(fn, const, state, need, capacity, const_lanes_first=None):
    """``state`` with fn applied to the lanes where ``need`` (L,) holds, ``capacity`` lanes at a time.

    fn(const_sub, state_sub, active) -> state_sub maps lane-last trees of
    ``capacity`` lanes (``const`` is read only, ``state`` is updated); active
    (capacity,) marks the slots holding a needed lane (the others hold copies of
    some lane and are discarded). Rounds run in a while_loop, as many as the
    needed lanes fill: none when no lane needs it. const_lanes_first: a tree with the
    lanes on its leading axis, gathered likewise and passed as (const_sub, its_sub)."""
    L = need.shape[0]
    n = jnp.sum(need.astype(jnp.int32))
    rounds_max = -(-L // capacity)
    slot = jnp.arange(capacity, dtype=jnp.int32)

    def rounds(st):
        order = jnp.argsort(~need, stable=True).astype(jnp.int32)  # needed lanes first, in lane order
        order = jnp.concatenate([order, jnp.full(rounds_max * capacity - L, L, jnp.int32)])

        def one_round(r, st):
            idx = lax.dynamic_slice(order, (r * capacity,), (capacity,))
            active = r * capacity + slot < n
            src = jnp.minimum(idx, L - 1)
            take = lambda t: jax.tree.map(lambda a: jnp.take(a, src, axis=-1), t)  # noqa: E731
            c = take(const)
            if const_lanes_first is not None:
                c = (c, jax.tree.map(lambda a: jnp.take(a, src, axis=0), const_lanes_first))
            new = fn(c, take(st), active)
            dst = jnp.where(active, idx, L)  # inactive slots are dropped
            return jax.tree.map(lambda a, b: a.at[..., dst].set(b, mode="drop"), st, new)

        return lax.fori_loop(0, (n + capacity - 1) // capacity, one_round, st)

    # Behind a cond, so that the sort costs nothing where no lane needs fn (the common case of
    # the elastic phase; under a further vmap the cond would become a select).
    return lax.cond(n > 0, rounds, lambda st: st, state)


def _start(a, s, z):
    L = a.shape[-1]
    return _Iterate(a=a, s=s, z=z, done=jnp.zeros(L, bool), steps=jnp.zeros(L, jnp.int32), cert=jnp.zeros(L, bool))


def _cold_start(core, lay):
    """CVXOPT's start: least squares with W = I, then shift s and z into K."""
    a = _spd_solve(core.P + _cgram(core.G), -core.q + _cmtv(core.G, core.h))
    s = core.h - _cmv(core.G, a)
    z = -s
    ts = -jnp.min(_min_eig(s, lay), axis=0)
    tz = -jnp.min(_min_eig(z, lay), axis=0)
    s = jnp.where(ts >= 0, _shift_identity(s, 1.0 + ts, lay), s)
    z = jnp.where(tz >= 0, _shift_identity(z, 1.0 + tz, lay), z)
    return _start(a, s, z)


def _warm_start(core, a0, lay, margin):
    """s = h - G a0 pushed at least ``margin`` inside K; z = margin * s^{-1} (centred, mu = margin)."""
    s = core.h - _cmv(core.G, a0)
    t = margin - jnp.min(_min_eig(s, lay), axis=0)
    s = jnp.where(t > 0, _shift_identity(s, t, lay), s)
    return _start(a0, s, margin * _jordan_inv(s, lay))


def _interior_optimum(core, it, lay, degree, settings):
    """Lanes whose cones do not bind start solved.

    The reduced problem's unconstrained minimiser a* = -P^-1 q is the optimum of the
    program without its cones (for the allocation: the closed form (15)). Where it lies
    at least ``warm_margin`` inside every cone it is the solution; such a lane starts
    done at a*, with s = h - G a* and z = mu s^-1 (mu below what the gap test allows), and
    passes the convergence test before it is marked done. Every other lane keeps ``it``."""
    a = -_spd_solve(core.P, core.q)
    s = core.h - _cmv(core.G, a)
    inside = jnp.min(_min_eig(s, lay), axis=0) >= settings.warm_margin
    s = jnp.where(inside, s, it.s)  # s^-1 stays finite on the other lanes
    pobj = jnp.sum(a * (0.5 * _mv(core.P, a) + core.q), axis=0)
    mu = 0.1 * settings.tol * (1.0 + jnp.abs(pobj)) / degree
    cand = it.replace(a=a, s=s, z=mu * _jordan_inv(s, lay))
    rx, rz, gap, terms = _residuals(core, cand)
    ok = inside & _converged(core, cand, rx, rz, gap, terms, settings.tol, dual_tol=settings.dual_tol)
    return jax.tree.map(lambda n, o: jnp.where(ok, n, o), cand.replace(done=ok | it.done), it)


def _coords(N, v):
    """(N^T N)^{-1} N^T v: coordinates of v in the basis N."""
    return _spd_solve(_gram(N), _mtv(N, v))


def _objective(prog, x):
    return jnp.sum(x * (0.5 * _mv(prog.P, x) + prog.q), axis=0)


def _reduced(prog: ConeProgram, elim: Elimination) -> _Core:
    N, xp = elim.N, elim.x_p
    return _Core(
        c0=_objective(prog, xp),
        P=_mm(_t(N), _mm(prog.P, N)),
        q=_mtv(N, _mv(prog.P, xp) + prog.q),
        G=_t(_mm(prog.G, N)),
        h=prog.h - _mv(prog.G, xp),
    )


def _elastic_basis(elim: Elimination, rho):
    """T = [N, R / sqrt(rho)]: x = x_p + T (a, y'), A x - b = y' / sqrt(rho)."""
    return jnp.concatenate([elim.N, elim.R / float(np.sqrt(rho))], axis=1)


def _elastic(prog: ConeProgram, elim: Elimination, rho, dims: ConeDims | None = None, soft=(), rho_s=1.0) -> _Core:
    """The reduced elastic problem: rho/2 |A x - b|^2 = 0.5 |y'|^2, and with soft rows
    (internal slack rows, :func:`cones._soft_rows`) rho_s/2 |v|^2 = 0.5 |v'|^2 for their
    relaxation v: unknowns (a, y', v'), row r_j's slack s_r = h_r - G_r x + v_j.

    dims (internal) with blocks and no soft rows: G is kept as a :class:`_BlockedG`
    (x-space nonzeros and the basis T) instead of the dense (n, M) G T; same problem,
    less row work."""
    T = _elastic_basis(elim, rho)
    nz, p, k = elim.N.shape[1], elim.R.shape[1], len(soft)
    pen = np.diag(np.concatenate([np.zeros(nz), np.ones(p + k)]))[:, :, None]
    if dims is not None and dims.blocks and not soft:
        runs, nb = _block_runs(dims)
        n = prog.G.shape[1]
        if n % nb:
            raise ValueError(f"ConeDims.blocks: {nb} blocks do not divide the {n} variables")
        kb = n // nb
        Gx = jnp.concatenate([prog.G[a:e, b * kb : (b + 1) * kb] for a, e, b in runs], axis=0)  # (M, kb, L)
        G = _BlockedG(Gx=_t(Gx), T=T, runs=runs, nb=nb)
    else:
        G = _t(_mm(prog.G, T))
    P, q = _mm(_t(T), _mm(prog.P, T)), _mtv(T, _mv(prog.P, elim.x_p) + prog.q)
    if k:
        L, dt = prog.q.shape[-1], prog.q.dtype
        E = np.zeros((k, prog.G.shape[0]))
        E[np.arange(k), list(soft)] = -1.0 / np.sqrt(rho_s)
        G = jnp.concatenate([G, jnp.broadcast_to(jnp.asarray(E[:, :, None], dt), (k, E.shape[1], L))], axis=0)
        P = jnp.pad(P, ((0, k), (0, k), (0, 0)))
        q = jnp.pad(q, ((0, k), (0, 0)))
    return _Core(
        c0=_objective(prog, elim.x_p),
        P=P + jnp.asarray(pen, prog.q.dtype),
        q=q,
        G=G,
        h=prog.h - _mv(prog.G, elim.x_p),
    )


def _violation(slack, lay):
    """Per lane: the largest cone violation max(0, -lambda_min) of slack rows (M, L)."""
    return jnp.maximum(-jnp.min(_min_eig(slack, lay), axis=0), 0.0)


@pytree_dataclass
class _Solution:
    """Forward result, lane-last, internal slack order; elastic is 0.0 / 1.0."""

    x: jax.Array
    s: jax.Array
    z: jax.Array
    elastic: jax.Array
    status: jax.Array
    steps: jax.Array
    primal_res: jax.Array
    dual_res: jax.Array
    gap: jax.Array
    violation: jax.Array  # the largest cone violation of h - G x (x meets A x = b exactly in the main phase)


def _kept(sol, settings):
    """Lanes the elastic phase leaves alone: converged, or unconverged with a main-phase
    point that meets every cone to infeasible_tol (feasible, not optimal: MAX_ITER)."""
    return (sol.status == Status.CONVERGED) | ((sol.elastic < 0.5) & (sol.violation <= settings.infeasible_tol))


def _map_chunks(fn, tree, chunk, lanes_first=False):
    """fn over ``chunk``-lane slices of a lane-last tree (lax.map); L a multiple of chunk.

    lanes_first: ``tree`` has the lanes on its LEADING axis (batch-major data); each
    slice reaches fn batch-major (fn moves it to lane-last, in cache) and no
    transposes of the inputs run outside. The outputs are lane-last either way."""
    L = jax.tree.leaves(tree)[0].shape[0 if lanes_first else -1]
    nc = L // chunk
    if lanes_first:
        to = lambda a: a.reshape((nc, chunk) + a.shape[1:])  # noqa: E731
    else:
        to = lambda a: jnp.moveaxis(a.reshape(a.shape[:-1] + (nc, chunk)), -2, 0)  # noqa: E731
    back = lambda a: jnp.moveaxis(a, 0, -2).reshape(a.shape[1:-1] + (L,))  # noqa: E731
    return jax.tree.map(back, lax.map(fn, jax.tree.map(to, tree)))


def compaction_start(settings, backend=None):
    """The iterations every lane runs before stragglers go to buffers (SolverSettings.compact_after;
    None: 5 on the CPU, 3 on an accelerator; backend: default jax.default_backend(), read at trace time)."""
    if settings.compact_after is not None:
        return settings.compact_after
    return 5 if (backend or jax.default_backend()) == "cpu" else 3


def _phase1(prog, elim, x0, lay, degree, settings, chunk=None, cap=0, prep=None):
    """Main phase; returns (solution, elimination). chunk: the first ``compact_after``
    iterations run ``chunk`` lanes at a time (cache); cap: lanes per straggler buffer
    (0: no buffers). prep: (prog, elim, x0) of a batch-major chunk -> lane-last,
    prepared program and elimination (see _forward); then the data are batch-major."""
    kernel = pallas_qp.supported(settings, lay)
    if kernel and not settings.kernel.buffers:
        cap = 0  # each lane of the kernel iterates until done: no straggler buffers
    k0 = min(compaction_start(settings), settings.iterations) if cap else settings.iterations
    # Kernel.buffers: the first k0 iterations of every lane on the XLA path, the kernel on the buffers
    head_settings = settings.replace(kernel=None) if kernel and k0 < settings.iterations else settings

    def head(t):
        p, e, x = t if prep is None else prep(*t)
        core = _reduced(p, e)
        if x is None:  # a = 0: x = x_p, the least-norm point of A x = b
            it = _warm_start(core, jnp.zeros_like(core.q), lay, settings.warm_margin)
        else:
            it = _warm_start(core, _coords(e.N, x - e.x_p), lay, settings.warm_margin)
        it = _interior_optimum(core, it, lay, degree, settings)
        # The loop ends once every lane is done; without buffers nothing follows, so a
        # stalled lane stops too (with buffers it goes on in one).
        it, (rx, rz, gap) = _run(core, it, lay, degree, head_settings, k0, refine=settings.refine, early_exit=not cap,
                                 exit_when_done=True)
        return core, e, (it, _amax(rz), _amax(rx), gap)

    if chunk:
        core, elim, state = _map_chunks(head, (prog, elim, x0), chunk, lanes_first=prep is not None)
    else:
        core, elim, state = head((prog, elim, x0))
    if k0 < settings.iterations:

        def finish(c, st, active):
            i, (rx, rz, gap) = _run(c, st[0].replace(done=st[0].done | ~active), lay, degree, settings,
                                    settings.iterations - k0, refine=settings.refine, early_exit=True)
            return i, _amax(rz), _amax(rx), gap

        state = _on_lanes(finish, core, state, ~state[0].done, cap)
    it, primal_res, dual_res, gap = state
    sol = _Solution(
        x=elim.x_p + _mv(elim.N, it.a),
        s=it.s,
        z=it.z,
        elastic=jnp.zeros_like(gap),
        status=jnp.where(it.done & ~it.cert, Status.CONVERGED, Status.MAX_ITER).astype(jnp.int32),
        steps=it.steps,
        primal_res=primal_res,
        dual_res=dual_res,
        gap=gap,
        violation=_violation(core.h - _cmv(core.G, it.a), lay),
    )
    return sol, elim


def elastic_run_settings(settings):
    """The settings the elastic phase's iterations run under, derived from the solve's: the
    certificate test at ``elastic_certificate_tol``, the dual test at ``elastic_dual_tol``
    (when set), and the XLA path unless ``settings.kernel.elastic`` (then the kernel on the
    elastic tile)."""
    dual = settings.dual_tol if settings.elastic_dual_tol is None else settings.elastic_dual_tol
    run_st = settings.replace(certificate_tol=settings.elastic_certificate_tol, dual_tol=dual)
    kernel = settings.kernel
    return run_st.replace(kernel=kernel.elastic_tile() if kernel is not None and kernel.elastic else None)


def _phase2(prog, elim, sol1, dims, settings, active=None):
    """Elastic re-solve of the lanes :func:`_kept` does not keep (the others kept).

    Minimises J + rho/2 |A x - b|^2 + rho_s/2 |v|^2 over the cones, the soft ones
    (``dims.soft``) relaxed by v. dims: internal ConeDims; with blocks, linear cones only
    and no soft cones, the blocked elastic core (with second-order cones the rows of a
    vehicle form many short runs, and on the CPU the dense core measured faster).
    active: lanes to solve (the others start done); with it the loop exits early."""
    lay, degree = _layout_internal(dims), dims.degree
    run_st = elastic_run_settings(settings)
    soft = _soft_rows(dims)
    core = _elastic(prog, elim, settings.elastic_penalty, None if lay[2] else dims, soft, settings.soft_penalty)
    it = _cold_start(core, lay)
    if active is not None:
        it = it.replace(done=~active | _kept(sol1, settings))
    it, (rx, rz, gap) = _run(core, it, lay, degree, run_st, settings.elastic_iterations, refine=True,
                             early_exit=active is not None, keep_best=True)
    m = elim.N.shape[1] + elim.R.shape[1]
    x = elim.x_p + _mv(_elastic_basis(elim, settings.elastic_penalty), it.a[:m])
    res = jnp.sqrt(jnp.sum((_mv(prog.A, x) - prog.b) ** 2, axis=0))
    viol = _violation(prog.h - _mv(prog.G, x), lay)
    # INFEASIBLE needs the re-solve's own cones met (primal residual within 1e3 tol,
    # relative; optimality may lag on degenerate lanes, dual_res says by how much) and
    # its x to miss A x = b or a (soft) cone by more than infeasible_tol.
    primal_ok = _amax(rz) <= 1e3 * settings.tol * (1.0 + _amax(core.h))
    missed = (res > settings.infeasible_tol) | (viol > settings.infeasible_tol)
    status = jnp.where(primal_ok & missed, Status.INFEASIBLE, Status.MAX_ITER)
    sol2 = _Solution(
        x=x,
        s=it.s,
        z=it.z,
        elastic=jnp.ones_like(gap),
        status=status.astype(jnp.int32),
        steps=sol1.steps + it.steps,
        primal_res=_amax(rz),
        dual_res=_amax(rx),
        gap=gap,
        violation=viol,
    )
    keep = _kept(sol1, settings)
    return jax.tree.map(lambda a, b: jnp.where(keep, a, b), sol1, sol2)


def _forward(prog, elim, x0, dims, settings, chunk=None, buffer=None):
    """Both phases on lane-last data (L a multiple of chunk, if given); the elastic
    phase only on lanes that need it: gathered into buffers of ``buffer`` lanes
    (default ``compact_fraction`` of L) when there are many lanes, else behind a
    lax.cond."""
    return _forward_elim(prog, elim, x0, dims, settings, chunk, buffer)[0]


def _forward_elim(prog, elim, x0, dims, settings, chunk=None, buffer=None, orig_dims=None):
    """_forward, also returning the (lane-last) elimination. orig_dims given: prog, elim
    (or None) and x0 are BATCH-MAJOR and unprepared (slack order of orig_dims); each
    chunk is moved to lane-last and prepared inside the chunk loop, and the elastic
    phase gathers its lanes from the batch-major program (see solve_batch)."""
    lay, deg = _layout_internal(dims), dims.degree
    bm = orig_dims is not None
    L = prog.q.shape[0 if bm else -1]
    cap = _capacity(L, settings) if buffer is None or settings.compact_fraction <= 0 else min(buffer, L)
    if chunk and not cap and not bm:  # compaction off: each chunk on its own, as without buffers
        sol = _map_chunks(lambda t: _forward(t[0], t[1], t[2], dims, settings), (prog, elim, x0), chunk)
        return sol, elim
    prep = None
    if bm:

        def prep(p, e, x):
            p, e, x = jax.tree.map(lambda a: jnp.moveaxis(a, 0, -1), (p, e, x))
            p, e = _prepare(p, orig_dims, e)
            return p, e, x

    sol, elim = _phase1(prog, elim, x0, lay, deg, settings, chunk, cap, prep)
    if not settings.elastic:
        return sol, elim
    ecap = min(L, max(cap, _ELASTIC_MIN_BUFFER))
    if bm:

        def elastic_bm(c, s1, active):
            e, p = c
            p = _prepare(jax.tree.map(lambda a: jnp.moveaxis(a, 0, -1), p), orig_dims, e)[0]
            return _phase2(p, e, s1, dims, settings, active)

        return _on_lanes(elastic_bm, elim, sol, ~_kept(sol, settings), ecap, const_lanes_first=prog), elim
    if cap:

        def elastic(pe, s1, active):
            return _phase2(pe[0], pe[1], s1, dims, settings, active)

        return _on_lanes(elastic, (prog, elim), sol, ~_kept(sol, settings), ecap), elim
    sol = lax.cond(
        jnp.all(_kept(sol, settings)),
        lambda s: s,
        lambda s: _phase2(prog, elim, s, dims, settings),
        sol,
    )
    return sol, elim


@functools.lru_cache(maxsize=None)
def _one_lane_forward(dims: ConeDims, settings: SolverSettings, warm: bool):
    """_forward of one problem (lane axis of size 1) whose ``jax.vmap`` solves the whole
    batch as lanes (batch axis moved to the lane axis): the lane-last layout, and the
    straggler and elastic buffers, survive vmap (a plain vmap would turn the elastic
    lax.cond into a select that always runs it, and put the batch on the major axis)."""

    @jax.custom_batching.custom_vmap
    def fwd(prog, elim, x0):
        return _forward(prog, elim, x0 if warm else None, dims, settings)

    @fwd.def_vmap
    def _rule(axis_size, in_batched, prog, elim, x0):
        def to_lanes(a, batched):
            a = a[..., 0]
            return jnp.moveaxis(a, 0, -1) if batched else jnp.broadcast_to(a[..., None], a.shape + (axis_size,))

        args = jax.tree.map(to_lanes, (prog, elim, x0), tuple(in_batched))
        sol = _forward(args[0], args[1], args[2] if warm else None, dims, settings)
        out = jax.tree.map(lambda a: jnp.moveaxis(a, -1, 0)[..., None], sol)
        return out, jax.tree.map(lambda _: True, out)

    return fwd


def _prepare(prog, dims, elim):
    """Lane-last program: symmetric P, slack rows grouped; elimination computed if absent."""
    perm = _layout(dims)[0]
    G, h = (prog.G, prog.h) if perm is None else (prog.G[perm], prog.h[perm])
    prog_i = ConeProgram(P=0.5 * (prog.P + _t(prog.P)), q=prog.q, A=prog.A, b=prog.b, G=G, h=h)
    if elim is None:
        elim = _eliminate(lax.stop_gradient(prog_i.A), lax.stop_gradient(prog_i.b))
    return prog_i, lax.stop_gradient(elim)
