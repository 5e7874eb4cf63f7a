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
