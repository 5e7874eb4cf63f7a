"""Cones of the solver: K = R+^{n_lin} x Q^{d_1} x ... x Q^{d_k}, lane-last.

:class:`ConeDims` (static sizes); the internal slack order (linear rows, then the
second-order cones grouped by dimension and stored component-major, ``_layout``);
the Jordan algebra of the cones (product, division, inverse, smallest eigenvalue);
Nesterov-Todd scaling (``_nt_scaling``, ``_apply``) and the largest step inside
the cone (``_max_step``, ECOS's closed form). Arrays are (M, L) with a trailing
lane axis (see :mod:`cooptele.solver.lanes`).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from cooptele.solver.lanes import _BlockedG, _eye, _unrolled
from cooptele.struct import pytree_dataclass, static_field


@pytree_dataclass
class ConeDims:
    """K = R+^{n_lin} x Q^{soc[0]} x ... ; slack rows in that order.

    blocks (optional): the variable block each cone reads, one entry per cone (the
    n_lin linear rows first, then the SOCs), values 0 .. nb - 1; the n variables form
    nb equal contiguous blocks. Declares that G is block-structured: every row of a
    cone reads only its block's variables (the allocation: each constraint reads one
    vehicle's force). The elastic phase then works with the nonzero columns only
    (see ``_BlockedG``); entries of G outside a row's block are IGNORED there, so
    declare blocks only when they are zero. Empty: no structure declared.

    soft (optional): indices of the cones (same order as blocks) that the elastic phase
    may relax: s_0 + v >= |s_1:| for a second-order cone, s + v >= 0 for a linear row,
    at the cost rho_s/2 |v|^2 (``SolverSettings.soft_penalty``). The main phase keeps
    them like every other cone; the verdict measures them like every other cone.
    """

    n_lin: int = static_field()
    soc: tuple[int, ...] = static_field(default=())
    blocks: tuple[int, ...] = static_field(default=())
    soft: tuple[int, ...] = static_field(default=())

    def __post_init__(self):
        if self.soft and (len(set(self.soft)) != len(self.soft) or min(self.soft) < 0 or max(self.soft) >= self.degree):
            raise ValueError(f"ConeDims.soft must name distinct cones 0 .. {self.degree - 1}, got {self.soft}")
        if self.blocks:
            if len(self.blocks) != self.degree:
                raise ValueError(f"ConeDims.blocks needs one entry per cone ({self.degree}), got {len(self.blocks)}")
            if sorted(set(self.blocks)) != list(range(max(self.blocks) + 1)):
                raise ValueError(f"ConeDims.blocks must use every block 0 .. nb - 1, got {sorted(set(self.blocks))}")

    @property
    def rows(self) -> int:
        return self.n_lin + sum(self.soc)

    @property
    def degree(self) -> int:
        return self.n_lin + len(self.soc)



def _cone_order(dims: ConeDims):
    """Internal order of the cones: linear rows, then SOCs grouped by dim (first-seen
    order); within each, stably sorted by variable block when blocks are declared."""
    blk = dims.blocks or (0,) * dims.degree
    lin = sorted(range(dims.n_lin), key=lambda i: blk[i])
    socs = []
    for d in sorted(set(dims.soc), key=dims.soc.index):
        idx = [i for i, di in enumerate(dims.soc) if di == d]
        socs.append((d, sorted(idx, key=lambda i: blk[dims.n_lin + i])))
    return lin, socs


@functools.lru_cache(maxsize=None)
def _layout(dims: ConeDims):
    """(perm or None, n_lin, ((d, k), ...)): internal slack order lin | SOCs grouped by dim."""
    offs = np.cumsum((dims.n_lin,) + dims.soc)
    lin, socs = _cone_order(dims)
    perm = list(lin)
    groups = []
    for d, idx in socs:
        for c in range(d):  # component-major: row c * k + j is component c of cone j
            perm += [int(offs[i]) + c for i in idx]
        groups.append((d, len(idx)))
    perm = np.asarray(perm, dtype=np.int32)
    if np.array_equal(perm, np.arange(dims.rows)):
        perm = None
    return perm, dims.n_lin, tuple(groups)


@functools.lru_cache(maxsize=None)
def _internal_dims(dims: ConeDims) -> ConeDims:
    _, n_lin, groups = _layout(dims)
    lin, socs = _cone_order(dims)
    order = list(lin) + [dims.n_lin + i for _, idx in socs for i in idx]  # internal cone -> original cone
    blocks = tuple(dims.blocks[c] for c in order) if dims.blocks else ()
    soft = tuple(sorted(order.index(c) for c in dims.soft))
    return ConeDims(n_lin=n_lin, soc=tuple(d for d, k in groups for _ in range(k)), blocks=blocks, soft=soft)


@functools.lru_cache(maxsize=None)
def _soft_rows(dims: ConeDims) -> tuple[int, ...]:
    """Internal dims: the slack row each soft cone relaxes (a linear row, or a cone's head s_0)."""
    _, n_lin, groups = _layout(dims)
    heads, o = list(range(n_lin)), n_lin
    for d, k in groups:  # component-major: the heads of a group are its first k rows
        heads += range(o, o + k)
        o += d * k
    return tuple(heads[c] for c in dims.soft)


@functools.lru_cache(maxsize=None)
def _block_runs(dims: ConeDims):
    """Internal dims with blocks: ((start, stop, block), ...) maximal row runs of one block."""
    lin_blk = list(dims.blocks[: dims.n_lin])
    rows, o = lin_blk, dims.n_lin
    _, _, groups = _layout(dims)
    for d, k in groups:
        cb = dims.blocks[o : o + k]
        rows = rows + [b for _ in range(d) for b in cb]  # component-major
        o += k
    runs, start = [], 0
    for r in range(1, len(rows) + 1):
        if r == len(rows) or rows[r] != rows[start]:
            runs.append((start, r, int(rows[start])))
            start = r
    return tuple(runs), max(dims.blocks) + 1


def _layout_internal(dims: ConeDims):
    """Layout of a program already permuted to the grouped order."""
    return _layout(_internal_dims(dims))


def _split(v, lay):
    """(M, L) -> [lin (n_lin, L), (d, k, L) per group (component-major: g[0] are the heads)]."""
    _, n_lin, groups = lay
    rest = v.shape[1:]
    parts, o = [v[:n_lin]], n_lin
    for d, k in groups:
        parts.append(v[o : o + d * k].reshape((d, k) + rest))
        o += d * k
    return parts


def _join(parts):
    return jnp.concatenate([parts[0]] + [g.reshape((-1,) + g.shape[2:]) for g in parts[1:]], axis=0)


def _cone_map(lay, lin_fn, soc_fn, *vs):
    split = [_split(v, lay) for v in vs]
    out = [lin_fn(*[s[0] for s in split])]
    for g in range(1, len(split[0])):
        out.append(soc_fn(*[s[g] for s in split]))
    return _join(out)


def _jsign(d, dtype):
    """J = diag(1, -1, ..., -1) as a broadcastable (d, 1, 1) constant."""
    sg = -np.ones(d)
    sg[0] = 1.0
    return jnp.asarray(sg.reshape(d, 1, 1), dtype)


def _identity(lay, dtype):
    """e as an (M, 1) constant."""
    _, n_lin, groups = lay
    parts = [np.ones(n_lin)] + [np.concatenate([np.ones(k), np.zeros((d - 1) * k)]) for d, k in groups]
    return jnp.asarray(np.concatenate(parts)[:, None], dtype)


def _norm_tail(g):
    return jnp.sqrt(jnp.sum(g[1:] ** 2, axis=0))


def _min_eig(v, lay):
    """Smallest eigenvalue per cone, (n_cones, L): s_i (linear), s_0 - |s_1:| (SOC)."""
    parts = _split(v, lay)
    return jnp.concatenate([parts[0]] + [g[0] - _norm_tail(g) for g in parts[1:]], axis=0)


def _shift_identity(v, t, lay):
    """v + t e, t per lane (L,)."""
    return v + _identity(lay, v.dtype) * t


def _jordan(u, v, lay):
    """u o v: u*v (linear); (u^T v, u_0 v_1 + v_0 u_1) (SOC)."""

    def soc(a, b):
        head = jnp.sum(a * b, axis=0, keepdims=True)
        return jnp.concatenate([head, a[:1] * b[1:] + b[:1] * a[1:]], axis=0)

    return _cone_map(lay, lambda a, b: a * b, soc, u, v)


def _ldiv(lam, r, lay):
    """Solve lam o c = r for c (L(lam)^{-1} r)."""

    def soc(l, rr):
        l0, l1, r0, r1 = l[:1], l[1:], rr[:1], rr[1:]
        det = l0 * l0 - jnp.sum(l1 * l1, axis=0, keepdims=True)
        c0 = (l0 * r0 - jnp.sum(l1 * r1, axis=0, keepdims=True)) / det
        return jnp.concatenate([c0, (r1 - c0 * l1) / l0], axis=0)

    return _cone_map(lay, lambda l, rr: rr / l, soc, lam, r)


def _jordan_inv(s, lay):
    """s^{-1}: 1/s (linear); J s / det(s) (SOC)."""

    def soc(u):
        det = u[0] ** 2 - jnp.sum(u[1:] ** 2, axis=0)
        return u * _jsign(u.shape[0], u.dtype) / det

    return _cone_map(lay, lambda u: 1.0 / u, soc, s)


def _soc_det_sqrt(u):
    """sqrt(u_0^2 - |u_1|^2) of (d, k, L) groups, as sqrt((u_0 - |u_1|)(u_0 + |u_1|))."""
    n1 = _norm_tail(u)
    return jnp.sqrt(jnp.maximum((u[0] - n1) * (u[0] + n1), 0.0))


@pytree_dataclass
class Scaling:
    """Nesterov-Todd scaling: linear W = diag(w); SOC W = beta (2 v v^T - J)."""

    w: jax.Array  # (n_lin, L)
    beta: tuple  # (k, L) per group
    v: tuple  # (d, k, L) per group


def _nt_scaling(s, z, lay) -> Scaling:
    sp, zp = _split(s, lay), _split(z, lay)
    w = jnp.sqrt(sp[0] / zp[0])
    betas, vs = [], []
    for sg, zg in zip(sp[1:], zp[1:]):
        sn, zn = _soc_det_sqrt(sg), _soc_det_sqrt(zg)
        sb, zb = sg / sn, zg / zn
        gamma = jnp.sqrt((1.0 + jnp.sum(sb * zb, axis=0)) / 2.0)
        wb = (sb + zb * _jsign(zb.shape[0], zb.dtype)) / (2.0 * gamma)
        v = wb.at[0].add(1.0) / jnp.sqrt(2.0 * (wb[0] + 1.0))
        betas.append(jnp.sqrt(sn / zn))
        vs.append(v)
    return Scaling(w=w, beta=tuple(betas), v=tuple(vs))


def _apply(scal: Scaling, u, lay, inverse: bool):
    """W u or W^{-1} u for u (M, L); a column-major matrix (c, M, L) column by column."""
    if isinstance(u, _BlockedG):  # each cone lies in one block: scale the nonzero columns
        return u.replace(Gx=_apply(scal, u.Gx, lay, inverse))
    if u.ndim == 3:
        c, M, L = u.shape
        if _unrolled(c, L):
            return jnp.stack([_apply(scal, col, lay, inverse) for col in u])
        # Many columns (elastic phase): fold them into the lane axis (less to compile).
        tile = lambda a: jnp.tile(a, (1,) * (a.ndim - 1) + (c,))  # noqa: E731
        wide = Scaling(w=tile(scal.w), beta=tuple(map(tile, scal.beta)), v=tuple(map(tile, scal.v)))
        out = _apply(wide, jnp.moveaxis(u, 0, 1).reshape(M, c * L), lay, inverse)
        return jnp.moveaxis(out.reshape(M, c, L), 1, 0)
    parts = _split(u, lay)
    out = [parts[0] / scal.w if inverse else parts[0] * scal.w]
    for g, ug in enumerate(parts[1:]):
        beta, v = scal.beta[g], scal.v[g]
        js = _jsign(v.shape[0], u.dtype)
        if inverse:
            v = v * js  # J v
        vtu = jnp.sum(v * ug, axis=0)
        r = 2.0 * v * vtu - ug * js
        out.append(r / beta if inverse else r * beta)
    return _join(out)


def _max_step(lam, d, lay):
    """Largest t with lam + t d in K, per lane (inf when unbounded); lam strictly inside K."""
    pl, pd = _split(lam, lay), _split(d, lay)
    inf = jnp.asarray(jnp.inf, lam.dtype)
    neg = pd[0] < 0
    steps = [jnp.min(jnp.where(neg, -pl[0] / jnp.where(neg, pd[0], -1.0), inf), axis=0, initial=float("inf"))]
    for lg, dg in zip(pl[1:], pd[1:]):
        # ECOS: rho = P(lam^{-1/2}) d in closed form, t = 1 / (|rho_1| - rho_0).
        lk = _soc_det_sqrt(lg)
        lb = lg / lk
        lbd = lb[0] * dg[0] - jnp.sum(lb[1:] * dg[1:], axis=0)
        rho0 = lbd / lk
        fac = (lbd + dg[0]) / (lb[0] + 1.0)
        rho1 = (dg[1:] - fac * lb[1:]) / lk
        t = jnp.sqrt(jnp.sum(rho1**2, axis=0)) - rho0
        steps.append(jnp.min(jnp.where(t > 0, 1.0 / jnp.where(t > 0, t, 1.0), inf), axis=0, initial=float("inf")))
    return functools.reduce(jnp.minimum, steps)



def nt_scaling(s, z, dims: ConeDims):
    """(W, W^{-1}) as dense matrices for one problem (slack order of an already grouped ``dims``)."""
    lay = _layout_internal(dims)
    scal = _nt_scaling(s[:, None], z[:, None], lay)
    eye = _eye(s.shape[0], s.dtype)
    W = jax.vmap(lambda c: _apply(scal, c[:, None], lay, False)[:, 0], in_axes=1, out_axes=1)(eye[:, :, 0])
    Wi = jax.vmap(lambda c: _apply(scal, c[:, None], lay, True)[:, 0], in_axes=1, out_axes=1)(eye[:, :, 0])
    return W, Wi


def cone_violation(v, dims: ConeDims):
    """max(0, -min eigenvalue) of v (slack order of ``dims``; any leading batch axes not allowed)."""
    lay = _layout(dims)
    if lay[0] is not None:
        v = v[lay[0]]
    return jnp.maximum(-jnp.min(_min_eig(v[:, None], lay)), 0.0)
