"""Unrolled small dense linear algebra on per-lane scalars (lists of equal-shape arrays).

Python loops over static indices: traced, they become a fixed graph of elementwise
ops, which XLA fuses and Pallas/Triton keeps in registers. Used by
:mod:`cooptele.allocation.socp` (entries (L,) lane vectors of a (k, k, L) array) and
:mod:`cooptele.solver.pallas_qp` (entries (T,) of a kernel tile).
"""

from __future__ import annotations

import jax.numpy as jnp


def chol(H, k, eps, tiny):
    """Lower Cholesky factor of SPD H, indexed H[i][j] (nested lists, or a (k, k, ...) array).

    Each pivot is clamped to at least eps |H_jj| + tiny (a semidefinite H stays
    finite). Returns (L as k x k nested lists, inverse pivots as a list)."""
    Lf = [[None] * k for _ in range(k)]
    inv = [None] * k
    for j in range(k):
        d = H[j][j]
        for i in range(j):
            d = d - Lf[j][i] ** 2
        d = jnp.maximum(d, eps * jnp.abs(H[j][j]) + tiny)
        Lf[j][j] = jnp.sqrt(d)
        inv[j] = 1.0 / Lf[j][j]
        for i in range(j + 1, k):
            acc = H[i][j]
            for t in range(j):
                acc = acc - Lf[i][t] * Lf[j][t]
            Lf[i][j] = acc * inv[j]
    return Lf, inv


def chol_solve(fac, r):
    """x with L L^T x = r for a factor from :func:`chol`; r indexed r[i]; x a list."""
    Lf, inv = fac
    k = len(inv)
    y = [None] * k
    for i in range(k):
        acc = r[i]
        for t in range(i):
            acc = acc - Lf[i][t] * y[t]
        y[i] = acc * inv[i]
    x = [None] * k
    for i in reversed(range(k)):
        acc = y[i]
        for t in range(i + 1, k):
            acc = acc - Lf[t][i] * x[t]
        x[i] = acc * inv[i]
    return x
