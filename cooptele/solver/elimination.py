"""Equality elimination: x = x_p + N a parametrises {A x = b} (lane-last, no LAPACK).

The interior-point method of :mod:`cooptele.allocation.socp` runs in ``a`` alone, with
no equalities. :func:`eliminate` gives an orthonormal N by Householder QR of A^T;
:func:`elimination_from_nullspace` takes a closed-form N (the allocation's, see
:mod:`cooptele.allocation.random_problems`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from cooptele.solver.lanes import _chol, _chol_solve, _eye, _mm, _mv, _t, _unlanes
from cooptele.struct import pytree_dataclass


@pytree_dataclass
class Elimination:
    """x = x_p + N a parametrises {A x = b}; R = A^T (A A^T)^{-1} (so A R = I).

    Attributes:
      x_p: (n,) particular solution, A x_p = b.
      N: (n, n - p) null-space basis, A N = 0 (need not be orthonormal).
      R: (n, p) right inverse of A.
    """

    x_p: jax.Array
    N: jax.Array
    R: jax.Array



def _eliminate(A, b) -> Elimination:
    """Lane-last Householder QR of A^T."""
    p, n = A.shape[:2]
    dt = A.dtype
    M = _t(A)
    Q = jnp.broadcast_to(_eye(n, dt), (n, n, A.shape[-1]))
    for k in range(p):
        x = M[k:, k]
        nx = jnp.sqrt(jnp.sum(x * x, axis=0))
        alpha = -jnp.where(x[0] >= 0, 1.0, -1.0) * nx
        v = x.at[0].add(-alpha)
        vn2 = jnp.sum(v * v, axis=0)
        tau = jnp.where(vn2 > 0, 2.0 / jnp.where(vn2 > 0, vn2, 1.0), 0.0)
        M = M.at[k:].add(-tau * v[:, None] * jnp.sum(M[k:] * v[:, None], axis=0)[None])
        Q = Q.at[:, k:].add(-tau * _mv(Q[:, k:], v)[:, None] * v[None])
    Rf = M[:p]
    rows = []
    for i in range(p):
        acc = jnp.broadcast_to(jnp.eye(p, dtype=dt)[i][:, None], (p, A.shape[-1]))
        for t in range(i):
            acc = acc - Rf[t, i] * rows[t]
        rows.append(acc / Rf[i, i])
    R = _mm(Q[:, :p], jnp.stack(rows))
    return Elimination(x_p=_mv(R, b), N=Q[:, p:], R=R)


def _elim_from_nullspace(A, b, N) -> Elimination:
    p = A.shape[0]
    fac = _chol(_mm(A, _t(A)))
    eye = jnp.eye(p, dtype=A.dtype)
    Y = jnp.stack([_chol_solve(fac, jnp.broadcast_to(eye[j][:, None], (p, A.shape[-1]))) for j in range(p)], axis=1)
    R = _mm(_t(A), Y)
    return Elimination(x_p=_mv(R, b), N=N, R=R)



def eliminate(A, b) -> Elimination:
    """Householder QR of A^T (unrolled, no LAPACK): orthonormal N, R = A^+, x_p = A^+ b."""
    return _unlanes(_eliminate(A[..., None], b[..., None]))


def elimination_from_nullspace(A, b, N) -> Elimination:
    """Elimination for a given (e.g. closed-form) null-space basis N of A."""
    return _unlanes(_elim_from_nullspace(A[..., None], b[..., None], N[..., None]))
