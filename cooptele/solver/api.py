"""The entry points: :func:`solve` (one problem, batch with ``jax.vmap``) and
:func:`solve_batch` (a leading batch axis, optional CPU chunks)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

from cooptele.solver.cones import (
    ConeDims,
    _internal_dims,
    _layout,
    _layout_internal,
    _min_eig,
)
from cooptele.solver.elimination import Elimination
from cooptele.solver.implicit import _implicit_x, _Primal
from cooptele.solver.lanes import _lanes, _mv, _unlanes
from cooptele.solver.phases import _forward, _forward_elim, _one_lane_forward, _prepare
from cooptele.solver.types import F64, ConeProgram, SolverInfo, SolverSettings

# ---------------------------------------------------------------------------
# Public entry points.


def _finish(prog, prog_i, dims, elim, sol, settings, batch_major=False):
    """Attach the implicit gradient to x and build SolverInfo (original slack order), lane-last.

    batch_major: ``prog`` has the lanes on its leading axis (``prog_i`` is lane-last
    either way; it is only read when differentiating)."""
    x = _implicit_x(settings, _internal_dims(dims), prog_i, elim, _Primal(x=sol.x, s=sol.s, z=sol.z, elastic=sol.elastic))
    perm = _layout(dims)[0]
    z = sol.z if perm is None else jnp.zeros_like(sol.z).at[perm].set(sol.z)
    xs = lax.stop_gradient(x)
    pg = lax.stop_gradient(prog)
    if batch_major:  # row products over the minor axis; only the (M,) slack is moved
        xb = jnp.moveaxis(xs, -1, 0)
        slack = jnp.moveaxis(pg.h - jnp.sum(pg.G * xb[:, None, :], axis=-1), 0, -1)
        wres = jnp.sum(pg.A * xb[:, None, :], axis=-1) - pg.b
        wrench = jnp.sqrt(jnp.sum(wres**2, axis=-1))
    else:
        slack = pg.h - _mv(pg.G, xs)
        wrench = jnp.sqrt(jnp.sum((_mv(pg.A, xs) - pg.b) ** 2, axis=0))
    if perm is not None:
        slack = slack[perm]
    info = SolverInfo(
        status=sol.status,
        iterations=sol.steps,
        primal_res=sol.primal_res,
        dual_res=sol.dual_res,
        gap=sol.gap,
        wrench_residual=wrench,
        cone_violation=jnp.maximum(-jnp.min(_min_eig(slack, _layout_internal(dims)), axis=0), 0.0),
        z=z,
        elastic=sol.elastic > 0.5,
    )
    return x, info


def solve(
    prog: ConeProgram,
    dims: ConeDims,
    x0: jax.Array | None = None,
    elim: Elimination | None = None,
    *,
    settings: SolverSettings = F64,
):
    """Solve one cone program; returns (x (n,), SolverInfo).

    Args:
      prog: problem data (traced; differentiable in every field, reverse mode).
      dims: cone sizes (static).
      x0: warm start (e.g. the previous control step's solution); None: start at x_p, the
        least-norm point of A x = b.
      elim: x_p, N, R of A x = b (e.g. closed form); None: Householder QR of A.
      settings: static settings (``F64`` default; ``F32`` for float32).

    Under ``jax.vmap`` the forward solve has its own batching rule
    (``jax.custom_batching.custom_vmap``): the batch becomes the lane axis, as in
    :func:`solve_batch` without chunks, so stragglers and the elastic phase run
    on gathered buffers only. Write the flight for one sample and vmap it, once:
    under a second vmap the rule's branches (the backtracking's ``lax.cond``)
    become selects that run both sides, so flatten several batch axes into one.
    """
    out = _solve_lanes(_lanes(prog), dims, None if x0 is None else x0[..., None], None if elim is None else _lanes(elim), settings)
    return _unlanes(out)


def _solve_lanes(prog, dims, x0, elim, settings, chunk=None, buffer=None):
    prog_i, elim = _prepare(prog, dims, elim)
    ps = lax.stop_gradient(prog_i)
    x0s = None if x0 is None else lax.stop_gradient(x0)
    idims = _internal_dims(dims)
    L = prog.q.shape[-1]
    if L == 1:  # solve(): one problem; under vmap the batch becomes lanes (custom_vmap)
        warm = x0s is not None
        sol = _one_lane_forward(idims, settings, warm)(ps, elim, x0s if warm else jnp.zeros_like(prog.q))
    elif chunk is None or chunk >= L:
        sol = _forward(ps, elim, x0s, idims, settings, buffer=buffer)
    else:  # pad to whole chunks with copies of the last lane
        pad = -(-L // chunk) * chunk - L
        widen = lambda a: jnp.concatenate([a, jnp.repeat(a[..., -1:], pad, axis=-1)], axis=-1) if pad else a  # noqa: E731
        ps, elim_c, x0c = jax.tree.map(widen, (ps, elim, x0s))
        sol = jax.tree.map(lambda a: a[..., :L], _forward(ps, elim_c, x0c, idims, settings, chunk, buffer if buffer else 4 * chunk))
    return _finish(prog, prog_i, dims, elim, lax.stop_gradient(sol), settings)


def solve_batch(
    prog: ConeProgram,
    dims: ConeDims,
    x0: jax.Array | None = None,
    elim: Elimination | None = None,
    *,
    settings: SolverSettings = F64,
    chunk: int | None = None,
    buffer: int | None = None,
):
    """:func:`solve` over a leading batch axis of every array in prog (and x0, elim).

    Same results as ``jax.vmap(solve)``; internally the batch is the minor axis.
    chunk: the first ``compact_after`` iterations run ``chunk`` lanes at a time
    (``lax.map``: better cache use on a CPU; 8 lanes is best on an AVX-512 CPU in
    float64, see docs/performance.md). Each chunk is moved to the lane axis inside
    that loop, so the batch-major program is never transposed whole. None: one
    chunk (best on a GPU).
    buffer: lanes per straggler / elastic buffer; default 4 * chunk, or
    ``compact_fraction`` of the batch without chunks.
    """
    last = lambda t: None if t is None else jax.tree.map(lambda a: jnp.moveaxis(a, 0, -1), t)  # noqa: E731
    B = prog.q.shape[0]
    if chunk is None or chunk >= B or settings.compact_fraction <= 0:
        x, info = _solve_lanes(last(prog), dims, last(x0), last(elim), settings, chunk, buffer)
        return jax.tree.map(lambda a: jnp.moveaxis(a, -1, 0), (x, info))
    # Batch-major path: pad to whole chunks with copies of the last problem.
    pad = -(-B // chunk) * chunk - B
    widen = lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)], axis=0) if pad else a  # noqa: E731
    ps, el, x0s = jax.tree.map(widen, lax.stop_gradient((prog, elim, x0)))
    sol, elim_l = _forward_elim(ps, el, x0s, _internal_dims(dims), settings, chunk, buffer if buffer else 4 * chunk,
                                orig_dims=dims)
    sol, elim_l = jax.tree.map(lambda a: a[..., :B], (sol, elim_l))
    # The lane-last prepared program feeds only the implicit gradient (dead code otherwise).
    prog_i, elim_l = _prepare(last(prog), dims, elim_l)
    x, info = _finish(prog, prog_i, dims, elim_l, lax.stop_gradient(sol), settings, batch_major=True)
    return jax.tree.map(lambda a: jnp.moveaxis(a, -1, 0), (x, info))
