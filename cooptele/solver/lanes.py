"""Lane-last small dense linear algebra for the batched solver (static sizes, no LAPACK).

Every per-problem array carries a TRAILING lane axis L: vectors (m, L), matrices
(m, k, L), per-lane scalars (L,). Cholesky factors and triangular solves unroll
over static indices (:mod:`cooptele.solver.unrolled`) when small, and run as
(k, k, L) array ops beyond (see ``_unrolled``). A column-major constraint matrix
(c, r, L) may also be a :class:`_BlockedG` (block-structured G, the elastic phase
with ``ConeDims.blocks``). Package-internal: used by :mod:`~cooptele.solver.cones`,
:mod:`~cooptele.solver.elimination` and :mod:`~cooptele.allocation.socp`.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from cooptele.solver import unrolled
from cooptele.struct import pytree_dataclass, static_field

# Loops over columns / matrix entries of size k are unrolled (XLA fuses the per-lane scalar
# arithmetic into few loops) when k <= _UNROLL, or k <= _UNROLL_WIDE and the arrays carry at
# least _WIDE_LANES lanes; beyond, compact (k, k, L) array ops. The wide rule covers the
# elastic phase of three vehicles (3 + 6 unknowns) in its gathered buffers: unrolled, a
# 9-unknown iteration is 1.7x faster on the CPU (23 -> 14 us per lane, 111 rows) and complete
# solves at batch 8192 4-18 % faster (A/B runs in one process); on one lane (solve() outside
# vmap, tiny batches) the unrolled program is slower (860 vs 555 us per solve), so it is not
# used there.
_UNROLL = 4
_UNROLL_WIDE = 9
_WIDE_LANES = 16


def _unrolled(k, lanes):
    return k <= _UNROLL or (k <= _UNROLL_WIDE and lanes >= _WIDE_LANES)


def _chol(H):
    """Lower Cholesky factor of SPD H (k, k, L) as nested lists of (L,), plus inverse pivots.

    Not unrolled (see _unrolled): a column-oriented (right-looking) factor with (k, k, L) array ops."""
    k = H.shape[0]
    eps, tiny = jnp.finfo(H.dtype).eps, jnp.finfo(H.dtype).tiny
    if not _unrolled(k, H.shape[-1]):
        A, cols, inv = H, [], []
        rows = np.arange(k)[:, None]
        for j in range(k):
            d = jnp.maximum(A[j, j], eps * jnp.abs(H[j, j]) + tiny)
            ij = 1.0 / jnp.sqrt(d)
            col = jnp.where(rows >= j, A[:, j] * ij, 0.0)
            A = A - col[:, None] * col[None, :]
            cols.append(col)
            inv.append(ij)
        return jnp.stack(cols, axis=1), jnp.stack(inv)
    return unrolled.chol(H, k, eps, tiny)


def _chol_solve(fac, r):
    """Solve with a factor from _chol; r (k, L)."""
    L, inv = fac
    if not isinstance(L, list):
        k = L.shape[0]
        rows = np.arange(k)[:, None]
        y = []
        for i in range(k):  # forward: L y = r, column sweep
            yi = r[i] * inv[i]
            r = r - jnp.where(rows > i, L[:, i] * yi, 0.0)
            y.append(yi)
        y = jnp.stack(y)
        x = [None] * k
        for i in reversed(range(k)):  # backward: L^T x = y, row i of L^T is column i of L
            acc = y[i] - jnp.sum(jnp.where(rows > i, L[:, i] * jnp.stack([xx if xx is not None else jnp.zeros_like(y[0]) for xx in x]), 0.0), axis=0)
            x[i] = acc * inv[i]
        return jnp.stack(x)
    return jnp.stack(unrolled.chol_solve(fac, r))


def _spd_solve(H, r):
    return _chol_solve(_chol(H), r)


# Reductions run over the MAJOR axis only (or are unrolled): XLA:CPU vectorises
# those over the lane axis; a reduction over a middle axis is several times slower.


def _mv(M, x):
    """(r, c, L) @ (c, L) -> (r, L)."""
    return functools.reduce(jnp.add, [M[:, t] * x[t] for t in range(M.shape[1])])


def _mtv(M, y):
    """(r, c, L)^T @ (r, L) -> (c, L)."""
    return jnp.sum(M * y[:, None], axis=0)


def _mm(X, Y):
    """(i, j, L) @ (j, k, L) -> (i, k, L)."""
    return functools.reduce(jnp.add, [X[:, t, None] * Y[None, t] for t in range(X.shape[1])])


@pytree_dataclass
class _BlockedG:
    """A constraint matrix G_u = G T whose x-space G is block-structured (ConeDims.blocks).

    Gx (kb, M, L): row r's kb nonzero coefficients, which read x[b kb : (b + 1) kb] for
    the block b of r's run; T (n, m, L): the basis, x = T u. Row work is kb per row
    (3 for a vehicle's force) instead of m (9 in the elastic phase); the m x m
    products go through T once per use. runs: ((start, stop, block), ...) covering
    the M rows in order (static)."""

    Gx: jax.Array
    T: jax.Array
    runs: tuple = static_field()
    nb: int = static_field()

    def x_rows(self, x):
        """(M, L): sum_j Gx[j, r] x[b(r) kb + j]."""
        kb = self.Gx.shape[0]
        return jnp.concatenate([functools.reduce(jnp.add, [self.Gx[j, a:e] * x[b * kb + j] for j in range(kb)])
                                for a, e, b in self.runs], axis=0)

    def x_sums(self, y):
        """(n, L): G_x^T y, block by block."""
        kb = self.Gx.shape[0]
        out = [[None] * kb for _ in range(self.nb)]
        for a, e, b in self.runs:
            for j in range(kb):
                v = jnp.sum(self.Gx[j, a:e] * y[a:e], axis=0)
                out[b][j] = v if out[b][j] is None else out[b][j] + v
        return jnp.stack([v for blk in out for v in blk])


def _cmv(Gc, a):
    """Column-major (c, r, L) matrix times (c, L) -> (r, L)."""
    if isinstance(Gc, _BlockedG):
        return Gc.x_rows(_mv(Gc.T, a))
    return jnp.sum(Gc * a[:, None], axis=0)


def _cmtv(Gc, y):
    """Column-major (c, r, L) matrix, transposed, times (r, L) -> (c, L)."""
    if isinstance(Gc, _BlockedG):
        return _mtv(Gc.T, Gc.x_sums(y))
    if not _unrolled(Gc.shape[0], Gc.shape[-1]):
        return jnp.sum(Gc * y[None], axis=1)
    return jnp.stack([jnp.sum(col * y, axis=0) for col in Gc])


def _blocked_gram(B: _BlockedG):
    """T^T blockdiag(Gx_b^T Gx_b) T -> (m, m, L): kb (kb + 1) / 2 products per row."""
    Gx, kb = B.Gx, B.Gx.shape[0]
    acc = [{} for _ in range(B.nb)]
    for a, e, b in B.runs:
        for i in range(kb):
            for j in range(i + 1):
                v = jnp.sum(Gx[i, a:e] * Gx[j, a:e], axis=0)
                acc[b][i, j] = v + acc[b][i, j] if (i, j) in acc[b] else v
    H = None
    for b in range(B.nb):
        Hb = jnp.stack([jnp.stack([acc[b][max(i, j), min(i, j)] for j in range(kb)]) for i in range(kb)])
        Tb = B.T[b * kb : (b + 1) * kb]
        term = _mm(_t(Tb), _mm(Hb, Tb))
        H = term if H is None else H + term
    return H


def _cgram(Gc):
    """G^T G of a column-major (c, r, L) matrix -> (c, c, L)."""
    if isinstance(Gc, _BlockedG):
        return _blocked_gram(Gc)
    c = Gc.shape[0]
    if not _unrolled(c, Gc.shape[-1]):
        return jnp.einsum("irl,jrl->ijl", Gc, Gc)
    H = [[None] * c for _ in range(c)]
    for i in range(c):
        for j in range(i + 1):
            H[i][j] = H[j][i] = jnp.sum(Gc[i] * Gc[j], axis=0)
    return jnp.stack([jnp.stack(row) for row in H])


def _t(X):
    return jnp.swapaxes(X, 0, 1)


def _gram(M):
    """M^T M of (r, c, L) -> (c, c, L)."""
    return jnp.sum(M[:, :, None] * M[:, None, :], axis=0)


def _eye(n, dtype):
    return jnp.eye(n, dtype=dtype)[:, :, None]


def _lanes(tree):
    return jax.tree.map(lambda a: a[..., None], tree)


def _unlanes(tree):
    return jax.tree.map(lambda a: a[..., 0], tree)



def spd_solve(H, r):
    """Solve H x = r, H (k, k) symmetric positive definite, by unrolled Cholesky."""
    return _spd_solve(H[..., None], r[..., None])[..., 0]
