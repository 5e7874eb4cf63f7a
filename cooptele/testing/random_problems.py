"""Random allocation problems for tests and benchmarks (never imported by the product).

``sample_allocation`` draws a realistic problem (16) of the allocation's size (hover of a
4.5 kg system, +-30 % force, +-3 N m) as a :class:`~cooptele.solver.ConeProgram` through
:func:`cooptele.allocation.program.allocation_program`; ``plant_active`` moves a problem's
optimum onto chosen cones; ``polyhedral_outer`` replaces every cone by a polyhedral
outer approximation (the QP that qpax and jaxopt solve); ``wrench_elimination`` is the
closed-form elimination of the wrench equality for three vehicles.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from cooptele.allocation.constraints import Limits
from cooptele.allocation.program import allocation_program
from cooptele.so3 import skew
from cooptele.solver import ConeDims, ConeProgram, Elimination

HOVER_MASS = 4.5  # kg, object + 3 vehicles
GRAVITY = 9.81


def default_limits(dtype=jnp.float64) -> Limits:
    c = lambda v: jnp.asarray(v, dtype)  # noqa: E731
    return Limits(
        f_max=c(28.0),
        f_min=c(2.0),
        cos_gamma=c(np.cos(np.deg2rad(40.0))),
        k=c(150.0),
        mu_s=c(0.6),
        mu_t=c(0.02),
        r_d=c(0.05),
        f_frag=c(50.0),
    )


def _inv3_sym(J):
    """Inverse of a symmetric positive definite (..., 3, 3) by its adjugate."""
    a, b, c = J[..., 0, 0], J[..., 1, 1], J[..., 2, 2]
    d, e, f = J[..., 0, 1], J[..., 1, 2], J[..., 0, 2]
    A, B, C = b * c - e * e, a * c - f * f, a * b - d * d
    D, E, F = f * e - d * c, d * f - a * e, d * e - b * f
    det = a * A + d * D + f * F
    adj = jnp.stack([jnp.stack([A, D, F], -1), jnp.stack([D, B, E], -1), jnp.stack([F, E, C], -1)], -2)
    return adj / det[..., None, None]


def wrench_right_inverse(r):
    """R = G^T (G G^T)^{-1} of the wrench map G (6, 3n) in closed form, no factorisation.

    With c the centroid of the r_i and d_i = r_i - c, G = T_c G_d where
    T_c = [[I, 0], [S(c), I]] and G_d G_d^T = diag(n I, J), J = sum_i (|d_i|^2 I - d_i d_i^T);
    so R = G_d^T diag(I / n, J^{-1}) T_c^{-1}: block row i is
    [I / n + S(d_i) J^{-1} S(c), -S(d_i) J^{-1}] (S(d)^T = -S(d)). J is invertible unless the
    contacts are collinear. The least-norm force for a wrench (F, tau): f_i = F / n + w x d_i,
    w = J^{-1} (tau - c x F)."""
    n = r.shape[0]
    c = jnp.mean(r, axis=0)
    d = r - c
    eye = jnp.eye(3, dtype=r.dtype)
    J = jnp.sum(jnp.sum(d * d, -1)[:, None, None] * eye - d[:, :, None] * d[:, None, :], axis=0)
    Ji = _inv3_sym(J)
    Sd, Sc = skew(d), skew(c)
    rows = [jnp.concatenate([eye / n + Sd[i] @ Ji @ Sc, -Sd[i] @ Ji], axis=1) for i in range(n)]
    return jnp.concatenate(rows, axis=0)


def squeeze_modes(r):
    """Closed-form null space (9, 3) of the wrench map for n = 3: pairwise squeeze modes.

    f_i = e, f_j = -e with e along r_i - r_j exerts no net force or torque."""
    assert r.shape[0] == 3, "closed form for three vehicles; use socp.eliminate otherwise"
    cols = []
    for i, j in ((0, 1), (1, 2), (0, 2)):
        e = r[i] - r[j]
        e = e / jnp.sqrt(jnp.sum(e * e))
        col = jnp.zeros(9, r.dtype).at[3 * i : 3 * i + 3].set(e).at[3 * j : 3 * j + 3].set(-e)
        cols.append(col)
    return jnp.stack(cols, axis=1)


def allocation_elimination(r, f_E) -> Elimination:
    """Closed-form elimination of (14) for n = 3 (squeeze modes, closed-form right inverse)."""
    R = wrench_right_inverse(r)
    return Elimination(x_p=R @ f_E, N=squeeze_modes(r), R=R)


def positions_from_wrench_map(A):
    """Vehicle positions r (n, 3) read off the skew blocks S(r_i) of a wrench map A (6, 3n)."""
    S = jnp.stack([A[3:, 3 * i : 3 * i + 3] for i in range(A.shape[1] // 3)])
    return jnp.stack([S[:, 2, 1], S[:, 0, 2], S[:, 1, 0]], -1)


def wrench_elimination(A, b) -> Elimination:
    """:func:`allocation_elimination` of a program whose equality is the wrench map of (14)
    (A = [I I I; S(r_1) S(r_2) S(r_3)], as built here): what a user who knows the grasp
    passes to ``socp.solve(elim=...)`` instead of the generic Householder QR of A."""
    return allocation_elimination(positions_from_wrench_map(A), b)


def _unit(v):
    return v / jnp.sqrt(jnp.sum(v * v, axis=-1, keepdims=True))


def sample_allocation(key, n: int = 3, *, infeasible: bool = False, dtype=jnp.float64) -> ConeProgram:
    """A random, realistic allocation problem (hover of a 4.5 kg system, +-30 % force, +-3 N m).

    infeasible=True asks for a vertical force of 1.1-1.5 x n f_max (beyond capacity)."""
    ks = jax.random.split(key, 12)
    U = lambda k, shape, lo, hi: jax.random.uniform(k, shape, dtype, lo, hi)  # noqa: E731
    lim = default_limits(dtype)
    theta = 2 * jnp.pi * jnp.arange(n, dtype=dtype) / n + U(ks[0], (n,), -0.2, 0.2)
    radius = 0.6 + U(ks[1], (n,), -0.05, 0.05)
    p_c = jnp.stack([radius * jnp.cos(theta), radius * jnp.sin(theta), jnp.full(n, 0.05, dtype)], -1)
    nrm = _unit(jnp.array([0.0, 0.0, 1.0], dtype) + U(ks[2], (n, 3), -0.15, 0.15))
    tangent = jnp.stack([-jnp.sin(theta), jnp.cos(theta), jnp.zeros(n, dtype)], -1)
    t = _unit(tangent - jnp.sum(tangent * nrm, -1, keepdims=True) * nrm)
    o = jnp.cross(nrm, t)
    r_b = 0.48 * nrm + U(ks[3], (n, 3), -0.03, 0.03)
    r = p_c + r_b
    w = jnp.array([0.0, 0.0, 0.7 * GRAVITY], dtype) + U(ks[4], (n, 3), -0.5, 0.5)
    hover = HOVER_MASS * GRAVITY
    force = hover * (jnp.array([0.0, 0.0, 1.0], dtype) + U(ks[5], (3,), -0.3, 0.3))
    if infeasible:
        force = force.at[2].set(n * lim.f_max * U(ks[6], (), 1.1, 1.5))
    f_E = jnp.concatenate([force, U(ks[7], (3,), -3.0, 3.0)])
    f_prev = jnp.array([0.0, 0.0, hover / n], dtype) + U(ks[8], (n, 3), -2.0, 2.0)
    eps = U(ks[9], (), 0.05, 1.0)
    return allocation_program(r, t, o, nrm, r_b, w, nrm, _unit(f_prev), f_E, f_prev, eps, lim)


def _cone_slices(dims: ConeDims):
    offs = np.cumsum((dims.n_lin,) + dims.soc)
    return [(int(offs[i]), d) for i, d in enumerate(dims.soc)]


def plant_active(key, prog: ConeProgram, dims: ConeDims, n_active: int = 2):
    """Same P, A, G; new q, h so that x* = A^+ b is optimal with ``n_active`` random active cones.

    n_active <= n - p keeps the active set linearly independent (LICQ), so x* is
    a smooth function of the data; more active cones pin x* to a vertex.

    Active linear rows get s = 0, z > 0; active SOCs get s on the boundary and
    z = c (|s_1|, -s_1) (strict complementarity, non-degenerate). Inactive rows are
    pushed inside by a margin. Returns (prog', x*)."""
    dt = prog.q.dtype
    k1, k2, k3, k4, k5 = jax.random.split(key, 5)
    x = prog.A.T @ jnp.linalg.solve(prog.A @ prog.A.T, prog.b)
    s = prog.h - prog.G @ x
    m = dims.rows
    n_cones = dims.n_lin + len(dims.soc)
    act = jnp.zeros(n_cones, bool).at[jax.random.permutation(k1, n_cones)[:n_active]].set(True)
    zmag = jax.random.uniform(k2, (m,), dt, 0.5, 2.0)
    margin = jax.random.uniform(k3, (m,), dt, 0.5, 5.0)
    s_new, z_new = [], []
    lin = s[: dims.n_lin]
    s_new.append(jnp.where(act[: dims.n_lin], 0.0, jnp.maximum(lin, 0.0) + margin[: dims.n_lin]))
    z_new.append(jnp.where(act[: dims.n_lin], zmag[: dims.n_lin], 0.0))
    for j, (o, d) in enumerate(_cone_slices(dims)):
        sc = s[o : o + d]
        n1 = jnp.sqrt(jnp.sum(sc[1:] ** 2))
        # active: on the boundary at least 1 away from the vertex (vertex = degenerate)
        tail = jnp.where(n1 > 1e-6, sc[1:] / jnp.where(n1 > 1e-6, n1, 1.0), jnp.eye(d - 1, dtype=dt)[0])
        n_on = jnp.maximum(n1, 1.0)
        on = jnp.concatenate([n_on[None], n_on * tail])
        sc_on = on
        inside = sc.at[0].set(jnp.maximum(sc[0], n1) + margin[o])
        a = act[dims.n_lin + j]
        s_new.append(jnp.where(a, on, inside))
        zc = zmag[o] * jnp.concatenate([jnp.ones(1, dt), -tail])
        del sc_on
        z_new.append(jnp.where(a, zc, jnp.zeros(d, dt)))
    s_new, z_new = jnp.concatenate(s_new), jnp.concatenate(z_new)
    y = 5.0 * jax.random.normal(k4, prog.b.shape, dt)
    h = prog.G @ x + s_new
    q = -(prog.P @ x + prog.A.T @ y + prog.G.T @ z_new)
    del k5
    return prog.replace(q=q, h=h), x


def polyhedral_outer(prog: ConeProgram, dims: ConeDims, facets: int = 8):
    """Replace every SOC by a polyhedral outer approximation: s_0 >= c_j^T s_1 for unit c_j.

    Q^3: ``facets`` directions evenly spaced on the circle (an octagonal pyramid for 8);
    Q^4: the 8 directions (+-1, +-1, +-1)/sqrt(3). Returns (prog', ConeDims(n_lin', ()))."""
    dt = prog.q.dtype
    ang = 2 * np.pi * np.arange(facets) / facets
    dirs = {3: np.stack([np.cos(ang), np.sin(ang)], 1), 4: np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) / np.sqrt(3)}
    Gs, hs = [prog.G[: dims.n_lin]], [prog.h[: dims.n_lin]]
    blocks = list(dims.blocks[: dims.n_lin])
    for j, (o, d) in enumerate(_cone_slices(dims)):
        C = jnp.asarray(dirs[d], dt)
        Gs.append(prog.G[o] - C @ prog.G[o + 1 : o + d])
        hs.append(prog.h[o] - C @ prog.h[o + 1 : o + d])
        if dims.blocks:
            blocks += [dims.blocks[dims.n_lin + j]] * C.shape[0]
    G, h = jnp.concatenate(Gs), jnp.concatenate(hs)
    return prog.replace(G=G, h=h), ConeDims(n_lin=G.shape[0], soc=(), blocks=tuple(blocks))
