"""Clarabel (Rust conic IPM, nobody here wrote it) on one ConeProgram: the reference
for tests and the CPU baseline of the benchmark. Test-only dependency, imported lazily."""

from __future__ import annotations

import time

import numpy as np


def solve(prog, dims, tol=1e-9):
    """(x, status str, solve time s, solve + set-up time s) of one problem (numpy arrays)."""
    import clarabel
    import scipy.sparse as sp

    t0 = time.perf_counter()
    P = np.asarray(prog.P, float)
    cones = [clarabel.ZeroConeT(prog.A.shape[0])]
    if dims.n_lin:
        cones.append(clarabel.NonnegativeConeT(dims.n_lin))
    cones += [clarabel.SecondOrderConeT(d) for d in dims.soc]
    st = clarabel.DefaultSettings()
    st.verbose = False
    st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = tol
    solver = clarabel.DefaultSolver(
        sp.triu(sp.csc_matrix(0.5 * (P + P.T))).tocsc(),
        np.asarray(prog.q, float),
        sp.csc_matrix(np.vstack([np.asarray(prog.A, float), np.asarray(prog.G, float)])),
        np.concatenate([np.asarray(prog.b, float), np.asarray(prog.h, float)]),
        cones,
        st,
    )
    t1 = time.perf_counter()
    r = solver.solve()
    t2 = time.perf_counter()
    return np.array(r.x), str(r.status), t2 - t1, t2 - t0


def soft_elastic(prog, dims, rho, rho_s, tol=1e-10):
    """Clarabel on what the solver's elastic phase minimises, its soft cones' relaxation v as
    variables: min J + rho/2 |A x - b|^2 + rho_s/2 |v|^2 s.t. h - G x + E v in K, E the
    heads (or linear rows) of the cones ``dims.soft`` names. Returns (x, v, status str)."""
    import types

    P, q, A, b, G, h = (np.asarray(getattr(prog, f), float) for f in ("P", "q", "A", "b", "G", "h"))
    n, k = P.shape[0], len(dims.soft)
    heads = np.r_[np.arange(dims.n_lin), dims.n_lin + np.r_[0, np.cumsum(dims.soc)[:-1]]].astype(int)
    E = np.zeros((G.shape[0], k))
    E[heads[list(dims.soft)], np.arange(k)] = 1.0
    Pe = np.block([[P + rho * A.T @ A, np.zeros((n, k))], [np.zeros((k, n)), rho_s * np.eye(k)]])
    qe = np.concatenate([q - rho * A.T @ b, np.zeros(k)])
    pe = types.SimpleNamespace(P=Pe, q=qe, A=np.zeros((0, n + k)), b=np.zeros(0), G=np.hstack([G, -E]), h=h)
    xv, status, _, _ = solve(pe, dims, tol)
    return xv[:n], xv[n:], status


def cone_eigs(slack, dims):
    """Smallest eigenvalue of every cone of ``dims`` (its order) for a slack h - G x."""
    slack = np.asarray(slack, float)
    out, o = list(slack[: dims.n_lin]), dims.n_lin
    for d in dims.soc:
        out.append(slack[o] - np.linalg.norm(slack[o + 1 : o + d]))
        o += d
    return np.asarray(out)


def soft_merit(prog, x, dims, rho, rho_s):
    """J + rho/2 |A x - b|^2 + rho_s/2 |v|^2 at x, v the least relaxation of the soft cones
    that x needs: the objective of :func:`soft_elastic`, as a function of x alone."""
    P, q, A, b, G, h = (np.asarray(getattr(prog, f), float) for f in ("P", "q", "A", "b", "G", "h"))
    x = np.asarray(x, float)
    v = np.maximum(-cone_eigs(h - G @ x, dims)[list(dims.soft)], 0.0)
    return 0.5 * x @ P @ x + q @ x + 0.5 * rho * np.sum((A @ x - b) ** 2) + 0.5 * rho_s * np.sum(v**2)
