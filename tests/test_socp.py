"""cooptele.allocation.socp against Clarabel (f64, tolerance 1e-9) on allocation-shaped SOCPs.

Every solver call is jitted once per settings and batched; Clarabel runs one
problem at a time. Gradients use kappa = 1e-9 (relaxed complementarity) and
solver tol 1e-10, so they are the exact-solution sensitivities to ~1e-6.
"""

import functools
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

clarabel = pytest.importorskip("clarabel")

from cooptele.testing import clarabel_ref  # noqa: E402

from cooptele.allocation.program import allocation_dims, wrench_map  # noqa: E402
from cooptele.testing import random_problems as rp  # noqa: E402
from cooptele import solver as socp  # noqa: E402
from cooptele.solver import cones, lanes, phases  # noqa: E402

DIMS = allocation_dims(3)
N_RANDOM = 1000
N_PLANTED = 200
N_INFEASIBLE = 64
S64 = socp.F64.replace(tol=1e-10, dual_tol=1e-6, iterations=30, kappa=1e-9)
S32 = socp.F32
_OBJ_RTOL = 1e-6
_VIOL_F64 = 1e-6
_VIOL_F32 = 1e-4
_GRAD_RTOL = 1e-4


def clarabel_solve(prog, dims, tol=1e-9):
    return clarabel_ref.solve(prog, dims, tol)[:2]


def objective(prog, x):
    return 0.5 * x @ prog.P @ x + prog.q @ x


def elastic_objective(prog, x, rho):
    """J + rho/2 |A x - b|^2: what the elastic phase minimises over the cones."""
    return objective(prog, x) + 0.5 * rho * np.sum((prog.A @ x - prog.b) ** 2)


def lane(tree, i):
    return jax.tree.map(lambda a: np.asarray(a[i]), tree)


def hard_violation(p, x, dims):
    """The largest violation of a cone ``dims`` does not declare soft."""
    e = np.delete(clarabel_ref.cone_eigs(p.h - p.G @ x, dims), list(dims.soft))
    return max(0.0, -e.min())


def soft_merit(p, x, dims, rho, rho_s):
    return clarabel_ref.soft_merit(p, x, dims, rho, rho_s)


def soft_elastic_reference(p, dims, rho, rho_s, tol=1e-10):
    """(x, Clarabel status) of the elastic problem with the soft cones' relaxation as variables."""
    x, _, st = clarabel_ref.soft_elastic(p, dims, rho, rho_s, tol)
    return x, st


@functools.cache
def solve64():
    return jax.jit(lambda p: socp.solve_batch(p, DIMS, settings=S64))


@functools.cache
def problems():
    """1000 realistic + 200 planted-active (1-3 active cones) + 64 beyond-capacity problems, with references."""
    k1, k2, k3, k4 = jax.random.split(jax.random.PRNGKey(42), 4)
    rand = jax.vmap(rp.sample_allocation)(jax.random.split(k1, N_RANDOM))
    base = jax.vmap(rp.sample_allocation)(jax.random.split(k2, N_PLANTED))
    planted, xstar = [], []
    for n_act in (1, 2, 3):
        p, x = jax.vmap(lambda k, pr: rp.plant_active(k, pr, DIMS, n_act))(jax.random.split(jax.random.fold_in(k3, n_act), N_PLANTED), base)
        planted.append(p)
        xstar.append(x)
    sel = np.arange(N_PLANTED) % 3
    pick = lambda trees: jax.tree.map(lambda *a: jnp.stack(a)[sel, np.arange(N_PLANTED)], *trees)  # noqa: E731
    planted, xstar = pick(planted), jnp.stack(xstar)[sel, np.arange(N_PLANTED)]
    infeas = jax.vmap(lambda k: rp.sample_allocation(k, infeasible=True))(jax.random.split(k4, N_INFEASIBLE))
    allp = jax.tree.map(lambda *a: jnp.concatenate(a), rand, planted, infeas)
    refs = [clarabel_solve(lane(allp, i), DIMS) for i in range(allp.q.shape[0])]
    return allp, refs, np.asarray(xstar)


def test_nt_scaling_identity():
    """W z = W^-1 s = lambda, W W^-1 = I, lambda inside K, W^2 z = s."""
    idims = cones._internal_dims(DIMS)
    lay = cones._layout_internal(DIMS)
    rng = np.random.default_rng(0)
    for _ in range(20):
        s = jnp.asarray(rng.normal(size=idims.rows))
        z = jnp.asarray(rng.normal(size=idims.rows))
        e = cones._identity(lay, s.dtype)[:, 0]
        s = s + (1e-3 + jnp.maximum(0, -jnp.min(cones._min_eig(s[:, None], lay)))) * e
        z = z + (1e-3 + jnp.maximum(0, -jnp.min(cones._min_eig(z[:, None], lay)))) * e
        W, Wi = socp.nt_scaling(s, z, idims)
        np.testing.assert_allclose(W @ z, Wi @ s, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(W @ Wi, np.eye(idims.rows), atol=1e-9)
        np.testing.assert_allclose(W @ W @ z, s, rtol=1e-8, atol=1e-9)
        assert float(jnp.min(cones._min_eig((W @ z)[:, None], lay))) > 0


def test_max_step_matches_bisection():
    lay = cones._layout_internal(DIMS)
    rng = np.random.default_rng(1)
    e = cones._identity(lay, jnp.float64)[:, 0]
    for _ in range(10):
        lam = jnp.asarray(rng.normal(size=DIMS.rows))
        lam = lam + (0.1 - jnp.min(cones._min_eig(lam[:, None], lay))) * e
        d = jnp.asarray(rng.normal(size=DIMS.rows))
        t = float(cones._max_step(lam[:, None], d[:, None], lay)[0])
        inside = lambda tt: float(jnp.min(cones._min_eig((lam + tt * d)[:, None], lay))) >= 0  # noqa: E731
        assert inside(t * (1 - 1e-9)) and not inside(t * (1 + 1e-6))


def test_unrolled_and_compact_linear_algebra_agree():
    """The 9-unknown linear algebra is unrolled on wide lanes and compact on few
    (lanes._unrolled); both paths give the same Cholesky solve, Gram matrix,
    G^T y and NT-scaled columns (against numpy for the solve)."""
    k, n_lanes = lanes._UNROLL_WIDE, lanes._WIDE_LANES
    assert lanes._unrolled(k, n_lanes) and not lanes._unrolled(k, 1)
    lay = cones._layout_internal(DIMS)
    rows = cones._internal_dims(DIMS).rows
    rng = np.random.default_rng(3)
    Gc = jnp.asarray(rng.normal(size=(k, rows, n_lanes)))
    y = jnp.asarray(rng.normal(size=(rows, n_lanes)))
    H = lanes._cgram(Gc) + jnp.eye(k)[:, :, None]
    r = jnp.asarray(rng.normal(size=(k, n_lanes)))
    e = cones._identity(lay, jnp.float64)
    s = jnp.asarray(rng.normal(size=(rows, n_lanes)))
    z = jnp.asarray(rng.normal(size=(rows, n_lanes)))
    s = s + (1e-2 - jnp.min(cones._min_eig(s, lay), axis=0)) * e
    z = z + (1e-2 - jnp.min(cones._min_eig(z, lay), axis=0)) * e
    wide = (lanes._spd_solve(H, r), lanes._cgram(Gc), lanes._cmtv(Gc, y),
            cones._apply(cones._nt_scaling(s, z, lay), Gc, lay, True))
    for j in range(n_lanes):
        sl = lambda a: a[..., j : j + 1]  # noqa: E731
        one = (lanes._spd_solve(sl(H), sl(r)), lanes._cgram(sl(Gc)), lanes._cmtv(sl(Gc), sl(y)),
               cones._apply(cones._nt_scaling(sl(s), sl(z), lay), sl(Gc), lay, True))
        for w, o in zip(wide, one):
            np.testing.assert_allclose(np.asarray(w[..., j]), np.asarray(o[..., 0]), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(np.asarray(wide[0][:, j]), np.linalg.solve(np.asarray(H[:, :, j]), np.asarray(r[:, j])), rtol=1e-9)


@pytest.mark.slow
def test_blocked_elastic_rows_equal_dense():
    """ConeDims.blocks: the internal order groups each block's cones, and the elastic core's
    _BlockedG (x-space nonzeros of each vehicle's rows, and the basis T) gives the same
    G u, G^T y, Gram matrix and NT-scaled Gram as the dense (9, M) G T, on the SOCP
    allocation and on its polyhedral form (random programs, random feasible s, z)."""
    progs, _, _ = problems()
    sub = jax.tree.map(lambda a: a[:20], progs)
    poly = jax.vmap(lambda pr: rp.polyhedral_outer(pr, DIMS)[0])(sub)
    pdims = rp.polyhedral_outer(lane(sub, 0), DIMS)[1]
    assert len(pdims.blocks) == pdims.degree == 111
    rng = np.random.default_rng(7)
    for pr, dims in ((sub, DIMS), (poly, pdims)):
        idims = cones._internal_dims(dims)
        runs, nb = cones._block_runs(idims)
        assert nb == 3 and sum(e - a for a, e, _ in runs) == idims.rows
        if not idims.soc:  # linear rows sorted by vehicle: one run each
            assert [b for _, _, b in runs] == [0, 1, 2]
        pl = jax.tree.map(lambda a: jnp.moveaxis(a, 0, -1), pr)
        el = jax.tree.map(lambda a: jnp.moveaxis(a, 0, -1), jax.vmap(rp.wrench_elimination)(pr.A, pr.b))
        prog_i, el = phases._prepare(pl, dims, el)
        # every row of G reads one vehicle: the declared blocks are where G is nonzero
        G = np.asarray(prog_i.G)
        row_blk = np.concatenate([np.full(e - a, b) for a, e, b in runs])
        for b in range(3):
            off = np.delete(G[row_blk == b], np.s_[3 * b : 3 * b + 3], axis=1)
            assert np.all(off == 0.0)
        blk = phases._elastic(prog_i, el, 1e6, idims)
        dense = phases._elastic(prog_i, el, 1e6)
        assert isinstance(blk.G, lanes._BlockedG) and not isinstance(dense.G, lanes._BlockedG)
        lay = cones._layout_internal(idims)
        L = pl.q.shape[-1]
        u = jnp.asarray(rng.normal(size=(9, L)))
        y = jnp.asarray(rng.normal(size=(idims.rows, L)))
        e = cones._identity(lay, jnp.float64)
        s = jnp.asarray(rng.normal(size=(idims.rows, L)))
        z = jnp.asarray(rng.normal(size=(idims.rows, L)))
        s = s + (1e-1 - jnp.min(cones._min_eig(s, lay), axis=0)) * e
        z = z + (1e-1 - jnp.min(cones._min_eig(z, lay), axis=0)) * e
        scal = cones._nt_scaling(s, z, lay)
        for f in (lambda G: lanes._cmv(G, u), lambda G: lanes._cmtv(G, y), lanes._cgram,
                  lambda G: lanes._cgram(cones._apply(scal, G, lay, True))):
            a, b = np.asarray(f(blk.G)), np.asarray(f(dense.G))
            np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10 * np.max(np.abs(b)))
        for f in ("P", "q", "h", "c0"):
            np.testing.assert_array_equal(np.asarray(getattr(blk, f)), np.asarray(getattr(dense, f)))


@pytest.mark.slow
def test_blocks_do_not_change_the_solution():
    """Polyhedral problems solved with and without ConeDims.blocks (rows re-ordered by
    vehicle, the blocked elastic core) against without (dense core): the same statuses,
    the same x on converged lanes, and on INFEASIBLE lanes the same elastic optimum
    (objective within 1e-9 relative). (The SOCP's re-solve keeps the dense core and
    allocation_dims' rows are already vehicle-major, so there nothing differs.)"""
    progs, _, _ = problems()
    n = progs.q.shape[0]
    idx = np.r_[0:100, n - N_INFEASIBLE:n]
    p = jax.tree.map(lambda a: a[idx], progs)
    st = socp.F64.replace(tol=1e-9, iterations=30)
    poly = jax.vmap(lambda pr: rp.polyhedral_outer(pr, DIMS)[0])(p)
    pdims = rp.polyhedral_outer(lane(p, 0), DIMS)[1]
    assert cones._layout(pdims)[0] is not None  # the blocks do re-order these rows
    rho = st.elastic_penalty
    (xb, ib), (xd, idn) = [jax.jit(lambda q, d=d: socp.solve_batch(q, d, settings=st, chunk=8))(poly)
                           for d in (pdims, pdims.replace(blocks=()))]
    status = np.asarray(ib.status)
    np.testing.assert_array_equal(status, np.asarray(idn.status))
    conv = status == socp.Status.CONVERGED
    # the polyhedral outer cones admit more thrust: most beyond-capacity lanes become feasible there
    assert conv.sum() >= 90 and (status == socp.Status.INFEASIBLE).sum() >= 10
    np.testing.assert_allclose(np.asarray(xb)[conv], np.asarray(xd)[conv], rtol=1e-8, atol=1e-8)
    fe = lambda i, x: elastic_objective(lane(poly, i), np.asarray(x[i]), rho)  # noqa: E731
    rel = np.array([abs(fe(i, xb) - fe(i, xd)) / abs(fe(i, xd)) for i in np.flatnonzero(~conv)])
    assert np.max(rel) <= 1e-9, np.sort(rel)[-5:]


def test_cone_dims_blocks_are_checked():
    with pytest.raises(ValueError, match="one entry per cone"):
        socp.ConeDims(n_lin=3, soc=(3,), blocks=(0, 1, 0))
    with pytest.raises(ValueError, match="every block"):
        socp.ConeDims(n_lin=2, blocks=(0, 2))
    with pytest.raises(ValueError, match="distinct cones 0 .. 3"):
        socp.ConeDims(n_lin=2, soc=(3, 4), soft=(4,))


def test_soft_cones_relax_where_declared():
    """ConeDims.soft names cones in the program's order; internally the cones are grouped by
    dimension (and vehicle), and the elastic phase relaxes exactly the declared ones: the
    allocation's joint cone (9) of every vehicle, and on a small program whose cones are
    reordered, whichever is declared."""
    from cooptele.allocation.constraints import TABLE

    d = allocation_dims(3)
    assert TABLE[0].name == "cone" and TABLE[0].soft and not any(c.soft for c in TABLE[1:])
    assert d.soft == (15, 17, 19)  # 5 linear rows per vehicle, then (cone, thrust_max) per vehicle
    assert cones._soft_rows(cones._internal_dims(d)) == (15, 17, 19)  # the heads of those 4-cones
    # minimise |x|^2 / 2 with x_0 = 2 under |x| <= 1 (3-cone 0), |(x_0, x_1, 0)| <= 3 (4-cone 1)
    # and |x| <= 5 (3-cone 2); internally the two 3-cones come first, component-major
    G = -np.array([[0, 0], [1, 0], [0, 1], [0, 0], [1, 0], [0, 1], [0, 0], [0, 0], [1, 0], [0, 1]], float)
    h = np.array([1.0, 0, 0, 3.0, 0, 0, 0, 5.0, 0, 0])
    prog = jax.tree.map(jnp.asarray, socp.ConeProgram(P=np.eye(2), q=np.zeros(2), A=np.array([[1.0, 0.0]]),
                                                      b=np.array([2.0]), G=G, h=h))
    dims = socp.ConeDims(n_lin=0, soc=(3, 4, 3))
    assert cones._layout(dims)[0] is not None and cones._internal_dims(dims.replace(soft=(2,))).soft == (1,)
    for soft in ((0,), (1,), (2,), ()):
        x, info = socp.solve(prog, dims.replace(soft=soft), settings=S64)
        assert int(info.status) == socp.Status.INFEASIBLE, soft
        if soft == (0,):  # the one cone that cannot hold gives way by 1 (|x| = 2); the wrench is met
            # (to rho_s v / rho = 1e-3: the penalties' ratio)
            np.testing.assert_allclose(np.asarray(x), [2.0, 0.0], atol=2e-3)
            np.testing.assert_allclose(float(info.cone_violation), 1.0, atol=2e-3)
            assert float(info.wrench_residual) < 2e-3
        else:  # cone 0 kept: x_0 = 2 is met in least squares only
            assert float(info.wrench_residual) > 0.9 and float(info.cone_violation) < 1e-6, soft


def _positions(prog):
    return rp.positions_from_wrench_map(prog.A)


def test_elimination():
    prog = rp.sample_allocation(jax.random.PRNGKey(0))
    for el in (socp.eliminate(prog.A, prog.b), rp.allocation_elimination(_positions(prog), prog.b)):
        np.testing.assert_allclose(prog.A @ el.N, 0, atol=1e-12)
        np.testing.assert_allclose(prog.A @ el.R, np.eye(6), atol=1e-12)
        np.testing.assert_allclose(prog.A @ el.x_p, prog.b, atol=1e-11)
    el = socp.eliminate(prog.A, prog.b)
    np.testing.assert_allclose(el.N.T @ el.N, np.eye(3), atol=1e-12)
    # The closed-form right inverse is the pseudo-inverse A^+ (unique), as QR gives it;
    # read off A, the positions are the ones the program was built from.
    cf = rp.wrench_elimination(prog.A, prog.b)
    np.testing.assert_allclose(cf.R, el.R, atol=1e-13)
    np.testing.assert_allclose(cf.x_p, el.x_p, atol=1e-12)
    np.testing.assert_allclose(np.linalg.matrix_rank(np.asarray(cf.N)), 3)
    np.testing.assert_allclose(wrench_map(_positions(prog)), prog.A, atol=0)
    # socp's generic "null space given" elimination (Cholesky of A A^T) agrees with the closed form
    gn = socp.elimination_from_nullspace(prog.A, prog.b, cf.N)
    np.testing.assert_allclose(gn.R, cf.R, atol=1e-13)
    np.testing.assert_allclose(gn.x_p, cf.x_p, atol=1e-12)


@functools.cache
def solve64_warm_elim():
    return jax.jit(lambda p, x0, el: socp.solve_batch(p, DIMS, x0=x0, elim=el, settings=S64))


def test_batch_matches_clarabel_f64():
    progs, refs, xstar = problems()
    x, info = solve64()(progs)
    x, status = np.asarray(x), np.asarray(info.status)
    viol, wres = np.asarray(info.cone_violation), np.asarray(info.wrench_residual)
    n_solved = 0
    for i, (xr, st) in enumerate(refs):
        p = lane(progs, i)
        if st == "Solved":
            n_solved += 1
            assert status[i] == socp.Status.CONVERGED, (i, status[i])
            fr = objective(p, xr)
            assert abs(objective(p, x[i]) - fr) <= _OBJ_RTOL * max(1.0, abs(fr)), (i, objective(p, x[i]), fr)
            assert viol[i] <= _VIOL_F64 and wres[i] <= _VIOL_F64, (i, viol[i], wres[i])
        else:
            assert st in ("PrimalInfeasible", "AlmostPrimalInfeasible"), st
            # infeasible rule: the cones not declared soft kept; A x = b or a soft cone
            # missed by more than infeasible_tol (how: test_infeasible_is_the_soft_least_squares)
            assert status[i] == socp.Status.INFEASIBLE, (i, status[i], st)
            assert hard_violation(p, x[i], DIMS) <= _VIOL_F64, (i, hard_violation(p, x[i], DIMS))
            assert max(wres[i], viol[i]) > S64.infeasible_tol
    # planted problems: the known optimum
    off = N_RANDOM
    np.testing.assert_allclose(x[off : off + N_PLANTED], xstar, atol=1e-4)
    assert n_solved >= 1000
    # every beyond-capacity problem is infeasible for both solvers
    assert all(st != "Solved" for _, st in refs[-N_INFEASIBLE:])
    assert np.all(status[-N_INFEASIBLE:] == socp.Status.INFEASIBLE)


def test_infeasible_is_the_soft_least_squares():
    """INFEASIBLE lanes minimise J + rho/2 |A x - b|^2 + rho_s/2 |v|^2 over the cones, v the
    relaxation of the soft ones (the allocation's joint cones), checked with Clarabel on
    random unreachable wrenches (beyond the grasp) and on wrenches beyond the thrust; the
    cones give way on some of them (tests/test_allocation_loop.py checks a wrench beyond
    the cones alone, met)."""
    progs, refs, _ = problems()
    x, info = solve64()(progs)
    rho, rho_s = S64.elastic_penalty, S64.soft_penalty
    infeasible = [i for i, (_, st) in enumerate(refs) if st != "Solved"]
    wres = np.asarray(info.wrench_residual)
    idx = [i for i in infeasible if i < N_RANDOM][:6] + infeasible[-4:]
    assert np.all(wres[idx] > 1e-2)  # out of reach of the soft cones too: the wrench in least squares
    assert np.any(np.asarray(info.cone_violation)[idx] > 1e-3)  # the cones gave way where that helped
    for i in idx:
        p = lane(progs, i)
        assert int(info.status[i]) == socp.Status.INFEASIBLE
        xr, st = soft_elastic_reference(p, DIMS, rho, rho_s)
        assert st == "Solved"
        f = lambda v: soft_merit(p, v, DIMS, rho, rho_s)  # noqa: E731
        assert f(np.asarray(x[i])) <= f(xr) + 1e-8 * abs(f(xr)), (i, f(np.asarray(x[i])), f(xr))
        assert hard_violation(p, np.asarray(x[i]), DIMS) <= _VIOL_F64


def test_elastic_phase_ends_at_its_nearest_iterate():
    """At a tolerance the elastic phase cannot meet in float64 (1e-11: its penalty leaves
    the dual residual near 1e-6), the iterations go on past the best iterate into a badly
    conditioned Newton system, where the residuals can grow by orders of magnitude. Each
    infeasible lane must still end at the elastic optimum: on the beyond-capacity problems
    (second-order cones, the joint cones soft) and on their polyhedral outer version (dense
    core; most of these become feasible), every lane Clarabel finds infeasible INFEASIBLE,
    the hard cones kept, and the elastic objective within 1e-8 of Clarabel's."""
    progs, _, _ = problems()
    n = progs.q.shape[0]
    p = jax.tree.map(lambda a: a[n - N_INFEASIBLE:], progs)
    st = socp.F64.replace(tol=1e-11, iterations=30)
    rho, rho_s = st.elastic_penalty, st.soft_penalty
    poly = jax.vmap(lambda pr: rp.polyhedral_outer(pr, DIMS)[0])(p)
    pdims = rp.polyhedral_outer(lane(p, 0), DIMS)[1].replace(blocks=())
    for q, dims, least in ((p, DIMS, N_INFEASIBLE), (poly, pdims, 10)):
        x, info = jax.jit(lambda q, d=dims: socp.solve_batch(q, d, settings=st, chunk=8))(q)
        x, status = np.asarray(x), np.asarray(info.status)
        infeasible = [i for i in range(N_INFEASIBLE) if clarabel_solve(lane(q, i), dims)[1] != "Solved"]
        assert len(infeasible) >= least, len(infeasible)
        np.testing.assert_array_equal(status[infeasible], socp.Status.INFEASIBLE)
        for i in infeasible:
            pi = lane(q, i)
            xr, stc = soft_elastic_reference(pi, dims, rho, rho_s)
            assert stc in ("Solved", "AlmostSolved"), (i, stc)
            fx, fr = (soft_merit(pi, v, dims, rho, rho_s) for v in (x[i], xr))
            assert fx <= fr + 1e-8 * abs(fr), (dims.soc != (), i, fx, fr)
            assert hard_violation(pi, x[i], dims) <= _VIOL_F64, (dims.soc != (), i)


@pytest.mark.slow
def test_vmap_solve_equals_solve_batch():
    progs, _, _ = problems()
    sl = slice(N_RANDOM - 16, N_RANDOM + 16)
    p = jax.tree.map(lambda a: a[sl], progs)
    xb, ib = jax.tree.map(lambda a: a[sl], solve64()(progs))
    xv, iv = jax.jit(jax.vmap(lambda pr: socp.solve(pr, DIMS, settings=S64)))(p)
    np.testing.assert_array_equal(np.asarray(ib.status), np.asarray(iv.status))
    np.testing.assert_allclose(np.asarray(xb), np.asarray(xv), atol=1e-6)



@pytest.mark.slow
def test_chunked_batch_major_path_equals_lane_last_path():
    """solve_batch(chunk=...) keeps the program batch-major and moves each chunk to the
    lane axis inside the chunk loop (the CPU path): the same solutions, statuses and
    SolverInfo as the lane-last path, on feasible, planted-active and infeasible lanes,
    with padding (37 lanes, chunk 8); a warm start and a given elimination reach the
    chunk loop too."""
    progs, _, _ = problems()
    n = progs.q.shape[0]
    idx = np.r_[0:13, N_RANDOM:N_RANDOM + 12, n - 12:n]  # random, planted-active, infeasible
    p = jax.tree.map(lambda a: a[idx], progs)
    xa, ia = jax.jit(lambda p: socp.solve_batch(p, DIMS, settings=S64))(p)
    chunked = jax.jit(lambda p, x0, el: socp.solve_batch(p, DIMS, x0=x0, elim=el, settings=S64, chunk=8, buffer=8))
    xb, ib = chunked(p, None, None)
    status = np.asarray(ia.status)
    np.testing.assert_array_equal(status, np.asarray(ib.status))
    assert set(status) >= {socp.Status.CONVERGED, socp.Status.INFEASIBLE}
    conv = status == socp.Status.CONVERGED
    # converged lanes to rounding; elastic (infeasible) lanes, whose least-squares point
    # is met to a lower accuracy (penalty 1e6), to 1e-6 relative
    np.testing.assert_allclose(np.asarray(xb)[conv], np.asarray(xa)[conv], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.asarray(xb)[~conv], np.asarray(xa)[~conv], rtol=1e-6, atol=1e-6)
    for f in ("primal_res", "dual_res", "gap", "wrench_residual", "cone_violation", "z"):
        a, b = np.asarray(getattr(ia, f))[conv], np.asarray(getattr(ib, f))[conv]
        np.testing.assert_allclose(b, a, rtol=1e-6, atol=1e-9, err_msg=f)
    np.testing.assert_allclose(np.asarray(ib.wrench_residual), np.asarray(ia.wrench_residual), rtol=1e-6, atol=1e-9)
    # warm from a perturbed solution, with a given (Householder) elimination
    elim = jax.vmap(lambda pr: socp.eliminate(pr.A, pr.b))(p)
    xw, iw = chunked(p, xa * 1.01, elim)
    np.testing.assert_array_equal(np.asarray(iw.status)[conv], status[conv])
    np.testing.assert_allclose(np.asarray(xw)[conv], np.asarray(xa)[conv], atol=1e-5)


@pytest.mark.slow
def test_chunked_gradient_equals_lane_last_gradient():
    progs, _, _ = problems()
    p = jax.tree.map(lambda a: a[:12], progs)
    c = jax.random.normal(jax.random.PRNGKey(3), p.q.shape)
    g = {}
    for chunk in (None, 8):
        loss = lambda pb, chunk=chunk: jnp.sum(c * socp.solve_batch(pb, DIMS, settings=S64, chunk=chunk)[0])  # noqa: E731
        g[chunk] = jax.jit(jax.grad(loss))(p)
    # lanes that converged (the infeasible ones' least-squares gradients are ill-conditioned
    # and differ at the percent level between any two batchings, vmap included)
    conv = np.asarray(solve64()(p)[1].status) == socp.Status.CONVERGED
    assert conv.sum() >= 8
    for a, b in zip(jax.tree.leaves(g[None]), jax.tree.leaves(g[8])):
        assert np.all(np.isfinite(np.asarray(b)))
        a, b = np.asarray(a)[conv], np.asarray(b)[conv]
        np.testing.assert_allclose(b, a, rtol=_GRAD_RTOL, atol=1e-6 * np.max(np.abs(a)))


@pytest.mark.slow
def test_polyhedral_qp_matches_clarabel():
    """Linear cones only (the polyhedral problems of the benchmark, the CPU layout in chunks
    of 8): every problem Clarabel solves converges, to its objective and feasibility."""
    progs, _, _ = problems()
    n = 200
    sub = jax.tree.map(lambda a: a[:n], progs)
    poly = jax.vmap(lambda pr: rp.polyhedral_outer(pr, DIMS)[0])(sub)
    pdims = rp.polyhedral_outer(lane(sub, 0), DIMS)[1]
    assert pdims.soc == () and pdims.n_lin == 111
    st = socp.F64.replace(tol=1e-9, iterations=30)
    x1, i1 = jax.jit(lambda p: socp.solve_batch(p, pdims, settings=st, chunk=8))(poly)
    n_cmp = 0
    for i in range(n):
        xr, stc = clarabel_solve(lane(poly, i), pdims)
        if stc != "Solved":
            continue
        assert int(i1.status[i]) == socp.Status.CONVERGED, i
        pi = lane(poly, i)
        fr = objective(pi, xr)
        assert abs(objective(pi, np.asarray(x1[i])) - fr) <= _OBJ_RTOL * max(1.0, abs(fr)), i
        assert float(i1.cone_violation[i]) <= _VIOL_F64
        n_cmp += 1
    assert n_cmp >= 150


@pytest.mark.slow
def test_infeasibility_certificate_stops_only_infeasible_lanes():
    """A Farkas certificate (socp._certified) ends the main phase of a lane early only
    where Clarabel finds the problem infeasible; every status of the complete solve is
    the one without the certificate (certificate_tol = 0)."""
    progs, refs, _ = problems()
    n = progs.q.shape[0]
    idx = np.r_[0:200, n - N_INFEASIBLE:n]
    p = jax.tree.map(lambda a: a[idx], progs)
    infeasible = np.array([refs[i][1] in ("PrimalInfeasible", "AlmostPrimalInfeasible") for i in idx])
    assert infeasible.sum() >= 50
    st = S64.replace(iterations=20)
    (_, im), (_, i0) = [jax.jit(lambda pb, s=s: socp.solve_batch(pb, DIMS, settings=s.replace(elastic=False)))(p)
                        for s in (st, st.replace(certificate_tol=0.0))]
    its, its0 = np.asarray(im.iterations), np.asarray(i0.iterations)
    assert np.all(its[~infeasible] == its0[~infeasible])
    np.testing.assert_array_equal(np.asarray(im.status)[~infeasible], np.asarray(i0.status)[~infeasible])
    assert np.all(its0[infeasible] == 20) and np.all(its[infeasible] < 20)
    assert np.median(its[infeasible]) <= 10
    (x1, c1), (x0, c0) = [jax.jit(lambda pb, s=s: socp.solve_batch(pb, DIMS, settings=s))(p)
                          for s in (st, st.replace(certificate_tol=0.0))]
    np.testing.assert_array_equal(np.asarray(c1.status), np.asarray(c0.status))
    np.testing.assert_allclose(np.asarray(x1), np.asarray(x0), rtol=1e-9, atol=1e-9)


def _polyhedral_lanes():
    """37 polyhedral problems (feasible, planted-active, infeasible) and their ConeDims."""
    progs, _, _ = problems()
    n = progs.q.shape[0]
    idx = np.r_[0:13, N_RANDOM:N_RANDOM + 12, n - 12:n]
    sub = jax.tree.map(lambda a: a[idx], progs)
    poly = jax.vmap(lambda pr: rp.polyhedral_outer(pr, DIMS)[0])(sub)
    return poly, rp.polyhedral_outer(lane(sub, 0), DIMS)[1]


def _pallas_lane_extents(closed, tiles=False):
    """The padded lane extent of every pallas_call in a (closed) jaxpr, sub-jaxprs included
    (its third operand is c0, shape (lanes,); see pallas_qp.run); tiles: (extent, lanes per
    tile) pairs, the tile from the call's grid (one program per tile)."""
    from jax.extend import core as jcore

    found = []

    def walk(jaxpr):
        for eqn in jaxpr.eqns:
            if eqn.primitive.name == "pallas_call":
                n = eqn.invars[2].aval.shape[-1]
                found.append((n, n // eqn.params["grid_mapping"].grid[0]) if tiles else n)
            for v in eqn.params.values():
                for sub in v if isinstance(v, (tuple, list)) else (v,):
                    if isinstance(sub, jcore.ClosedJaxpr):
                        walk(sub.jaxpr)
                    elif isinstance(sub, jcore.Jaxpr):
                        walk(sub)

    walk(closed.jaxpr)
    return found


@pytest.mark.slow
def test_pallas_kernel_on_buffers_equals_xla_path():
    """Kernel.buffers: the first compact_after iterations of every lane on the XLA path, the
    kernel (Pallas' interpreter) on the straggler buffers only: the XLA path's statuses,
    solutions and iteration counts; the kernel runs on the buffers' lanes, not the batch's."""
    poly, pdims = _polyhedral_lanes()
    st = socp.F64.replace(tol=1e-9, iterations=30, compact_after=3)
    sk = st.replace(kernel=socp.Kernel(lanes=8, buffers=True))
    xa, ia = jax.jit(lambda p: socp.solve_batch(p, pdims, settings=st))(poly)
    xk, ik = jax.jit(lambda p: socp.solve_batch(p, pdims, settings=sk))(poly)
    # 37 lanes: buffers of ceil(37 / 8) = 5 lanes, one tile of 8; without Kernel.buffers the
    # kernel takes the whole batch (5 tiles, 40 lanes)
    trace = lambda s: jax.make_jaxpr(lambda p: socp.solve_batch(p, pdims, settings=s))(poly)  # noqa: E731
    assert _pallas_lane_extents(trace(sk)) == [8]
    assert _pallas_lane_extents(trace(sk.replace(kernel=socp.Kernel(lanes=8)))) == [40]
    assert _pallas_lane_extents(trace(st)) == []
    status, its = np.asarray(ia.status), np.asarray(ia.iterations)
    assert np.sum((its > 3) & (status == socp.Status.CONVERGED)) >= 5  # buffers ran, and converged lanes there
    np.testing.assert_array_equal(np.asarray(ik.status), status)
    conv = status == socp.Status.CONVERGED
    np.testing.assert_allclose(np.asarray(xk)[conv], np.asarray(xa)[conv], rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(np.asarray(xk)[~conv], np.asarray(xa)[~conv], rtol=1e-5, atol=1e-5)
    assert np.max(np.abs(np.asarray(ik.iterations) - its)) <= 1


@pytest.mark.slow
def test_pallas_elastic_tile_equals_xla_path():
    """Kernel.elastic_lanes / elastic_warps: the elastic kernel (dense 9-column rows) on
    tiles of one lane while the main phase's kernel keeps tiles of 8 (Pallas' interpreter):
    the XLA path's statuses, solutions and iteration counts; the traced program holds the
    two kernels with those tiles."""
    poly, pdims = _polyhedral_lanes()
    dd = pdims.replace(blocks=())
    st = socp.F64.replace(tol=1e-9, iterations=30)
    sk = st.replace(kernel=socp.Kernel(lanes=8, elastic=True, elastic_lanes=1, elastic_warps=4))
    trace = lambda s: jax.make_jaxpr(lambda p: socp.solve_batch(p, dd, settings=s))(poly)  # noqa: E731
    # main phase: 37 lanes in tiles of 8 (40); elastic phase: a buffer of 16 lanes in tiles of 1, or of 8 by default
    assert _pallas_lane_extents(trace(sk), tiles=True) == [(40, 8), (16, 1)]
    assert _pallas_lane_extents(trace(sk.replace(kernel=socp.Kernel(lanes=8, elastic=True))), tiles=True) == [(40, 8), (16, 8)]
    xa, ia = jax.jit(lambda p: socp.solve_batch(p, dd, settings=st))(poly)
    xk, ik = jax.jit(lambda p: socp.solve_batch(p, dd, settings=sk))(poly)
    status = np.asarray(ia.status)
    assert set(status) >= {socp.Status.CONVERGED, socp.Status.INFEASIBLE}
    np.testing.assert_array_equal(np.asarray(ik.status), status)
    np.testing.assert_allclose(np.asarray(xk), np.asarray(xa), rtol=1e-5, atol=1e-5)
    assert np.max(np.abs(np.asarray(ik.iterations) - np.asarray(ia.iterations))) <= 1


_TRACE_CONTEXT_SCRIPT = """
import jax, jax.numpy as jnp
from cooptele.solver import pallas_qp
L, M, k = 8, 16, 3
g = jax.jit(lambda h: jnp.sum(h, axis=0))
h = jnp.ones((M, L))
g(h)
z = lambda *s: jnp.zeros(s)
jax.block_until_ready(pallas_qp.run(jnp.eye(k)[:, :, None] * jnp.ones(L), z(k, L), z(L), z(k, M, L), h, z(k, L), h, h,
                                    jnp.zeros(L, bool), jnp.zeros(L, jnp.int32), jnp.zeros(L, bool), degree=M, n_iter=1,
                                    tol=1e-4, dual_tol=None, step_fraction=0.99, refine=False, cert_tol=1e-6, lanes=8))
g(h)
print(g._cache_size())
"""


def test_pallas_kernel_trace_keeps_other_jit_caches():
    """Tracing the kernel (Pallas' interpreter) must not change JAX's trace context: a
    function jitted before it is not traced and compiled again at its next call. In a fresh
    process, as only the first kernel trace of a process could change it."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _TRACE_CONTEXT_SCRIPT], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-1] == "1", out.stdout


def test_pallas_kernel_smoke():
    """The fused QP kernel (Pallas' interpreter), main phase only, on 8 polyhedral lanes in
    one tile: the XLA path's statuses, and its solutions where converged."""
    poly, pdims = _polyhedral_lanes()
    poly = jax.tree.map(lambda a: a[:8], poly)
    st = socp.F64.replace(tol=1e-9, iterations=30, elastic=False)
    xa, ia = jax.jit(lambda p: socp.solve_batch(p, pdims, settings=st))(poly)
    xk, ik = jax.jit(lambda p: socp.solve_batch(p, pdims, settings=st.replace(kernel=socp.Kernel(lanes=8))))(poly)
    status = np.asarray(ia.status)
    conv = status == socp.Status.CONVERGED
    assert conv.sum() >= 6
    np.testing.assert_array_equal(np.asarray(ik.status), status)
    np.testing.assert_allclose(np.asarray(xk)[conv], np.asarray(xa)[conv], rtol=1e-8, atol=1e-8)

@pytest.mark.slow
def test_pallas_kernel_equals_xla_path():
    """Kernel() (the fused QP kernel of pallas_qp, here in Pallas' interpreter) on
    polyhedral problems: the same statuses, solutions and SolverInfo as the XLA path, on
    feasible, planted-active and infeasible lanes (37 lanes: tiles of 16 padded), both
    phases (main k = 3, elastic k = 9 with Kernel.elastic, blocked rows and dense ones;
    the default, main phase only, too); jax.vmap(solve) reaches the kernel too; its gradient equals the XLA path's on
    converged lanes."""
    poly, pdims = _polyhedral_lanes()
    st = socp.F64.replace(tol=1e-9, iterations=30)
    sp = st.replace(kernel=socp.Kernel(lanes=16, elastic=True))
    xa, ia = jax.jit(lambda p: socp.solve_batch(p, pdims, settings=st))(poly)
    xb, ib = jax.jit(lambda p: socp.solve_batch(p, pdims, settings=sp))(poly)
    status = np.asarray(ia.status)
    # the default: the kernel in the main phase only, the elastic phase on the XLA path
    xm, im = jax.jit(lambda p: socp.solve_batch(p, pdims, settings=sp.replace(kernel=socp.Kernel(lanes=16))))(poly)
    np.testing.assert_array_equal(np.asarray(im.status), status)
    np.testing.assert_allclose(np.asarray(xm), np.asarray(xa), rtol=1e-5, atol=1e-5)
    # the elastic kernel with dense 9-column rows (no blocks declared) too
    xdk, idk = jax.jit(lambda p: socp.solve_batch(p, pdims.replace(blocks=()), settings=sp))(poly)
    np.testing.assert_array_equal(np.asarray(idk.status), status)
    np.testing.assert_allclose(np.asarray(xdk), np.asarray(xa), rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(np.asarray(ib.status), status)
    assert set(status) >= {socp.Status.CONVERGED, socp.Status.INFEASIBLE}
    conv = status == socp.Status.CONVERGED
    np.testing.assert_allclose(np.asarray(xb)[conv], np.asarray(xa)[conv], rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(np.asarray(xb)[~conv], np.asarray(xa)[~conv], rtol=1e-5, atol=1e-5)
    assert np.max(np.abs(np.asarray(ib.iterations) - np.asarray(ia.iterations))) <= 1
    for f in ("primal_res", "dual_res", "gap", "wrench_residual", "cone_violation", "z"):
        a, b = np.asarray(getattr(ia, f))[conv], np.asarray(getattr(ib, f))[conv]
        np.testing.assert_allclose(b, a, rtol=1e-4, atol=1e-8, err_msg=f)
    xv, iv = jax.jit(jax.vmap(lambda p: socp.solve(p, pdims, settings=sp)))(poly)
    np.testing.assert_array_equal(np.asarray(iv.status), status)
    np.testing.assert_allclose(np.asarray(xv)[conv], np.asarray(xa)[conv], rtol=1e-8, atol=1e-8)
    # implicit gradients do not depend on the iterations that found the solution
    c = jax.random.normal(jax.random.PRNGKey(5), poly.q.shape)
    g = [jax.jit(jax.grad(lambda p, s=s: jnp.sum(c * socp.solve_batch(p, pdims, settings=s)[0])))(poly) for s in (st, sp)]
    for a, b in zip(jax.tree.leaves(g[0]), jax.tree.leaves(g[1])):
        assert np.all(np.isfinite(np.asarray(b)))
        a, b = np.asarray(a)[conv], np.asarray(b)[conv]
        np.testing.assert_allclose(b, a, rtol=1e-5, atol=1e-7 * np.max(np.abs(a)))


def test_pallas_settings_are_checked():
    with pytest.raises(ValueError, match="kernel must be None or a Kernel"):
        socp.F64.replace(kernel="pallas")
    with pytest.raises(ValueError, match="Kernel.lanes must be a power of two"):
        socp.Kernel(lanes=12)
    with pytest.raises(ValueError, match="Kernel.warps must be a power of two"):
        socp.Kernel(warps=3)
    with pytest.raises(ValueError, match="Kernel.elastic_lanes must be a power of two >= 1 or None"):
        socp.Kernel(elastic_lanes=6)
    with pytest.raises(ValueError, match="Kernel.elastic_warps must be a power of two >= 1 or None"):
        socp.Kernel(elastic_warps=0)
    with pytest.raises(ValueError, match="Kernel.lanes must be a power of two >= 1, got 8.0"):
        socp.Kernel(lanes=8.0)
    with pytest.raises(ValueError, match="Kernel.warps must be a power of two >= 1, got True"):
        socp.Kernel(warps=True)
    lanes = socp.Kernel(lanes=np.int64(4)).lanes  # numpy ints are ints
    assert lanes == 4 and type(lanes) is int
    # the elastic phase's tile: its own where set, else the main phase's; the XLA path without Kernel.elastic
    e = socp.elastic_run_settings(socp.F64.replace(kernel=socp.Kernel(elastic=True, elastic_lanes=1)))
    assert (e.kernel.lanes, e.kernel.warps) == (1, socp.Kernel().warps)
    assert socp.elastic_run_settings(socp.F64.replace(kernel=socp.Kernel(elastic_lanes=1))).kernel is None
    with pytest.raises(ValueError, match="compact_after must be None or an int >= 1"):
        socp.F64.replace(compact_after=0)
    # compact_after None: by the backend the solve is traced for; an int is kept
    assert (socp.compaction_start(socp.F64, "cpu"), socp.compaction_start(socp.F64, "gpu")) == (5, 3)
    assert socp.compaction_start(socp.F64.replace(compact_after=7), "gpu") == 7


def test_float32():
    progs, refs, _ = problems()
    n = 512
    p32 = jax.tree.map(lambda a: a[:n].astype(jnp.float32), progs)
    x, info = jax.jit(lambda p: socp.solve_batch(p, DIMS, settings=S32))(p32)
    assert x.dtype == jnp.float32
    x64 = np.asarray(x, np.float64)
    status = np.asarray(info.status)
    solved = np.array([st == "Solved" for _, st in refs[:n]])
    assert np.mean(status[solved] == socp.Status.CONVERGED) >= 0.97
    for i in np.nonzero(solved & (status == socp.Status.CONVERGED))[0]:
        p = lane(progs, i)  # the f64 data
        viol = float(socp.cone_violation(p.h - p.G @ x64[i], DIMS))
        assert viol <= _VIOL_F32 and np.linalg.norm(p.A @ x64[i] - p.b) <= _VIOL_F32 * 10, (i, viol)
        fr = objective(p, refs[i][0])
        assert abs(objective(p, x64[i]) - fr) <= 1e-4 * max(1.0, abs(fr))


# Float32 benchmark QPs (random_problems.sample_allocation, keys of PRNGKey(0) split 65536
# ways, polyhedral) whose elastic lanes ran 20-40 iterations in the benchmark's batch of
# 65536 without elastic_dual_tol, and 16097, whose elastic solution there was 793x off.
_DUAL_FLOOR_LANES = [510, 5860, 6787, 9312, 12408, 16629, 19138, 23355, 25217, 28979, 31655, 32612, 34314, 38474,
                     44143, 45878, 46361, 47769, 50775, 58039, 64336, 64647, 16097]


@pytest.mark.slow
def test_float32_elastic_phase_stops_at_its_dual_floor():
    """SolverSettings.elastic_dual_tol (1e-2 in F32): the float32 elastic phase tests its
    dual residual at 1e-2, the floor its Newton solve reaches with the large multipliers of
    the penalty, instead of iterating on (and degrading) once gap and primal residual are
    met. On those lanes that reach the elastic phase (the others keep a main-phase force
    within infeasible_tol of every cone): every elastic solution within 1e-4 (relative merit)
    of Clarabel's solution of the same elastic problem, INFEASIBLE where Clarabel's
    least-squares wrench residual is clearly above infeasible_tol, and never more iterations
    than without it (fewer in all)."""
    keys = jax.random.split(jax.random.PRNGKey(0), 65536)[np.array(_DUAL_FLOOR_LANES)]
    progs = jax.vmap(lambda k: rp.sample_allocation(k, dtype=jnp.float32))(keys)
    poly = jax.vmap(lambda p: rp.polyhedral_outer(p, DIMS)[0])(progs)
    pdims = rp.polyhedral_outer(jax.tree.map(lambda a: a[0], progs), DIMS)[1]
    elim = jax.vmap(rp.wrench_elimination)(poly.A, poly.b)
    assert S32.elastic_dual_tol == 1e-2
    runs = {}
    for name, st in (("default", S32), ("without", S32.replace(elastic_dual_tol=None))):
        x, info = jax.jit(lambda pb, st=st: socp.solve_batch(pb, pdims, elim=elim, settings=st.replace(iterations=14),
                                                             chunk=8))(poly)
        runs[name] = np.asarray(x, np.float64), np.asarray(info.status), np.asarray(info.iterations), np.asarray(info.elastic)
    x, status, iters, elastic_lanes = runs["default"]
    np.testing.assert_array_equal(elastic_lanes, runs["without"][3])  # the main phase does not see elastic_dual_tol
    assert elastic_lanes.sum() >= 10, elastic_lanes.sum()
    rho = S32.elastic_penalty
    for i in np.flatnonzero(elastic_lanes):
        p = jax.tree.map(lambda a: np.asarray(a[i], np.float64), poly)
        elastic = socp.ConeProgram(P=p.P + rho * p.A.T @ p.A, q=p.q - rho * p.A.T @ p.b, A=np.zeros((0, p.P.shape[0])),
                                   b=np.zeros(0), G=p.G, h=p.h)
        xr, st = clarabel_solve(elastic, pdims)
        assert st == "Solved", (i, st)
        merit = lambda v: objective(p, v) + 0.5 * rho * np.sum((p.A @ v - p.b) ** 2)  # noqa: E731
        assert merit(x[i]) - merit(xr) <= 1e-4 * max(1.0, abs(merit(xr))), (i, merit(x[i]), merit(xr))
        assert float(socp.cone_violation(p.h - p.G @ x[i], pdims)) <= _VIOL_F32, i  # a lower merit is no cheat
        if np.linalg.norm(p.A @ xr - p.b) > 2 * S32.infeasible_tol:
            assert status[i] == socp.Status.INFEASIBLE, i
    without = runs["without"][2]
    # the looser test can only stop a lane at or before the strict one (same iterates): never more
    # iterations on any lane, and fewer in all (by how much depends on the CPU's round-off)
    assert np.all(iters <= without) and iters.sum() < without.sum(), (iters, without)
    for i in np.flatnonzero(~elastic_lanes):  # kept: the main phase's force, A x = b met, every cone to infeasible_tol
        p = jax.tree.map(lambda a: np.asarray(a[i], np.float64), poly)
        assert status[i] == socp.Status.MAX_ITER or status[i] == socp.Status.CONVERGED, i
        assert float(socp.cone_violation(p.h - p.G @ x[i], pdims)) <= S32.infeasible_tol, i


@pytest.mark.slow
def test_float32_socp_lanes_converge_to_clarabel():
    """Float32 on the benchmark's 8192 SOCPs (generated here; round-off differs between
    CPUs, so the thresholds are counts with margin, not lanes). A step that rounds onto a
    second-order cone's boundary is retried shorter (``ipm.BACKTRACK``) instead of stalling
    the lane: at most 0.5 % of the lanes end MAX_ITER (0.05 % measured: 10x margin), and
    256 converged lanes drawn at random meet Clarabel's objective within 1e-4 (relative to
    the size of its terms) with the cones met to 1e-4."""
    keys = jax.random.split(jax.random.PRNGKey(0), 8192)
    progs = jax.vmap(lambda k: rp.sample_allocation(k, dtype=jnp.float32))(keys)
    elim = jax.vmap(rp.wrench_elimination)(progs.A, progs.b)
    x, info = jax.jit(lambda pb: socp.solve_batch(pb, DIMS, elim=elim, settings=S32, chunk=8))(progs)
    status = np.asarray(info.status)
    assert np.sum(status == socp.Status.MAX_ITER) <= 0.005 * len(keys), np.bincount(status)
    conv = np.flatnonzero(status == socp.Status.CONVERGED)
    assert len(conv) >= 0.9 * len(keys)
    x = np.asarray(x, np.float64)
    for i in np.random.default_rng(0).choice(conv, 256, replace=False):
        p = jax.tree.map(lambda a: np.asarray(a[i], np.float64), progs)
        xr, st = clarabel_solve(p, DIMS)
        assert st in ("Solved", "AlmostSolved"), (i, st)
        fr = objective(p, xr)
        # relative to the size of its terms (as the solver's own gap test): 0.5 f^T P f and q^T f nearly cancel
        scale = max(1.0, abs(fr), 0.5 * xr @ p.P @ xr, abs(p.q @ xr))
        assert abs(objective(p, x[i]) - fr) <= 1e-4 * scale, (i, objective(p, x[i]), fr, scale)
        assert float(socp.cone_violation(p.h - p.G @ x[i], DIMS)) <= _VIOL_F32, i
        assert np.linalg.norm(p.A @ x[i] - p.b) <= _VIOL_F32 * 10, i


@pytest.mark.slow
def test_warm_start_and_closed_form_elimination():
    """Next control step (wrench moved ~1 %), warm from the previous solution, with the
    closed-form squeeze-mode null space: same answer as a cold Householder solve, fewer iterations."""
    progs, refs, _ = problems()
    p = progs
    x, info = solve64()(p)
    p2 = p.replace(b=p.b * 1.01)
    cold_x, cold = solve64()(p2)
    el = jax.vmap(lambda pr: rp.allocation_elimination(_positions(pr), pr.b))(p2)
    warm_x, warm = solve64_warm_elim()(p2, x, el)
    ok = (np.asarray(cold.status) == 0) & (np.asarray(info.status) == 0)
    assert ok.mean() > 0.8
    assert np.all(np.asarray(warm.status)[ok] == 0)
    np.testing.assert_allclose(np.asarray(warm_x)[ok], np.asarray(cold_x)[ok], atol=1e-4)
    assert np.mean(np.asarray(warm.iterations)[ok]) < np.mean(np.asarray(cold.iterations)[ok])


# Problems the constrained allocation posed in real flights of configs/paper.yaml with
# contact offsets at the full 10 %: the paper's mission as is (nothing active there), and
# a "moderate" variant (20 deg joint cone, weaker adhesion, the mission in 16 s)
# where joint cone and adhesion constraints are active and some wrenches unreachable.
_MODERATE = {"contacts.adhesion.k_m": 60.0, "vehicles.cone_half_angle_deg": 20.0,
             "reference.duration": 16.0, "flight.duration": 18.0}


@functools.cache
def flight_problems():
    from helpers import offsets_at_max, paper_cfg, paper_setup

    from cooptele.sim import loop
    from cooptele.testing import flight_problems as fp

    out = []
    for over, n_samples, duration, every in (({}, 4, 3.0, 1), (_MODERATE, 2, None, 2)):
        s = paper_setup(duration=duration, **{"allocation.solver": "ipm", **over})
        off = jnp.asarray(offsets_at_max(paper_cfg(), n_samples, seed=7))
        log = jax.jit(jax.vmap(lambda o: loop.fly(s.model, s.params, s.sample(o), s.ref_p, s.ref_v)[1]))(off)
        prog, dims, elim, x0 = fp.programs(s.params, jax.tree.map(lambda a: a[:, ::every], log))
        assert dims == DIMS
        refs = [clarabel_solve(lane(prog, i), DIMS) for i in range(prog.q.shape[0])]
        out.append((prog, elim, x0, refs))
    return out


@pytest.mark.slow
def test_flight_problems_match_clarabel():
    """>= 1000 problems from real flights (warm start, closed-form elimination, as in the
    loop): objective 1e-6 rel., violation 1e-6 in f64, 1e-4 in f32; infeasible ones flagged."""
    n_solved = n_active = n_infeasible = 0
    for prog, elim, x0, refs in flight_problems():
        x, info = solve64_warm_elim()(prog, x0, elim)
        x, status, z = np.asarray(x), np.asarray(info.status), np.asarray(info.z)
        x32, i32 = jax.jit(lambda p, x0, el: socp.solve_batch(p, DIMS, x0=x0, elim=el, settings=S32))(
            *jax.tree.map(lambda a: a.astype(jnp.float32), (prog, x0, elim)))
        x32, s32 = np.asarray(x32, np.float64), np.asarray(i32.status)
        for i, (xr, st) in enumerate(refs):
            p = lane(prog, i)
            if st != "Solved":
                assert st in ("PrimalInfeasible", "AlmostPrimalInfeasible"), st
                assert status[i] == socp.Status.INFEASIBLE, (i, status[i])
                assert hard_violation(p, x[i], DIMS) <= _VIOL_F64
                # float32 may find a force within its tolerance of every constraint only where
                # the wrench is within that of reach (float64's least miss)
                miss64 = max(float(info.wrench_residual[i]), float(info.cone_violation[i]))
                assert s32[i] == socp.Status.INFEASIBLE or (s32[i] == socp.Status.MAX_ITER and miss64 <= 2 * S32.infeasible_tol), \
                    (i, s32[i], miss64)
                n_infeasible += 1
                continue
            n_solved += 1
            n_active += bool(z[i].max() > 1e-6)
            fr = objective(p, xr)
            assert status[i] == socp.Status.CONVERGED, (i, status[i])
            assert abs(objective(p, x[i]) - fr) <= _OBJ_RTOL * max(1.0, abs(fr)), (i, objective(p, x[i]), fr)
            assert info.cone_violation[i] <= _VIOL_F64 and info.wrench_residual[i] <= _VIOL_F64
            assert s32[i] == socp.Status.CONVERGED, (i, s32[i])
            assert float(socp.cone_violation(p.h - p.G @ x32[i], DIMS)) <= _VIOL_F32
            assert abs(objective(p, x32[i]) - fr) <= 1e-4 * max(1.0, abs(fr))
    assert n_solved >= 1000 and n_active >= 100 and n_infeasible >= 10, (n_solved, n_active, n_infeasible)


# Lanes for the gradient tests: realistic (constraints mostly inactive) and planted
# with 1 or 2 active cones (non-degenerate: LICQ and strict complementarity hold).
_FD_LANES = (0, 2, 3, N_RANDOM + 0, N_RANDOM + 1, N_RANDOM + 3, N_RANDOM + 4)


@functools.cache
def grad64():
    loss = lambda pb, c: jnp.sum(c * socp.solve_batch(pb, DIMS, settings=S64)[0])  # noqa: E731
    return jax.jit(jax.grad(loss))


def test_gradients_match_finite_differences():
    """Reverse-mode (implicit) gradient w.r.t. P, q, A, b, G, h vs central differences."""
    progs, _, _ = problems()
    B = progs.q.shape[0]
    rng = np.random.default_rng(3)
    c = jnp.asarray(rng.normal(size=(B, 9)))
    g = grad64()(progs, c)
    fd_lanes = np.asarray(_FD_LANES)
    eps = 1e-6
    for name in ("P", "q", "A", "b", "G", "h"):
        d = np.zeros(getattr(progs, name).shape)
        d[fd_lanes] = rng.normal(size=(len(fd_lanes),) + d.shape[1:])
        if name == "P":
            d = d + np.swapaxes(d, 1, 2)
        d = jnp.asarray(d)
        fp = jnp.sum(c * solve64()(progs.replace(**{name: getattr(progs, name) + eps * d}))[0], axis=1)
        fm = jnp.sum(c * solve64()(progs.replace(**{name: getattr(progs, name) - eps * d}))[0], axis=1)
        fd = np.asarray((fp - fm) / (2 * eps))[fd_lanes]
        terms = np.asarray((getattr(g, name) * d).reshape(B, -1))[fd_lanes]
        an = terms.sum(axis=1)
        scale = np.maximum(np.abs(fd), 1e-3 * np.abs(terms).sum(axis=1)) + 1e-4
        assert np.all(np.abs(fd - an) / scale < _GRAD_RTOL), (name, fd, an)


@pytest.mark.slow
def test_vmap_grad_equals_batched_jacobian():
    progs, _, _ = problems()
    batch = jax.tree.map(lambda a: a[np.asarray(_FD_LANES[1:5])], progs)
    jac = jax.jit(jax.jacrev(lambda b: socp.solve_batch(batch.replace(b=b), DIMS, settings=S64)[0]))(batch.b)
    vg = jax.jit(jax.vmap(jax.jacrev(lambda pr, b: socp.solve(pr.replace(b=b), DIMS, settings=S64)[0], argnums=1)))(batch, batch.b)
    for i in range(4):
        np.testing.assert_allclose(np.asarray(jac[i, :, i]), np.asarray(vg[i]), rtol=1e-7, atol=1e-9)
        for j in range(4):
            if j != i:
                np.testing.assert_array_equal(np.asarray(jac[i, :, j]), 0.0)


def test_gradients_finite_when_active_or_infeasible():
    """Planted active constraints and INFEASIBLE (elastic) lanes: finite gradients everywhere."""
    progs, _, _ = problems()
    g = grad64()(progs, jnp.ones((progs.q.shape[0], 9)))
    for leaf in jax.tree.leaves(g):
        assert np.all(np.isfinite(np.asarray(leaf)))


@pytest.mark.slow
def test_float32_infeasible_is_infeasible_or_at_the_limit():
    """What INFEASIBLE resolves in float32 (docs/modeling.md): on the benchmark's 8192 SOCPs, every
    lane the F32 defaults call INFEASIBLE keeps the cones
    not declared soft, and Clarabel (float64) finds its program infeasible, or feasible with the
    re-solve missing the wrench or a soft cone by at most 1e-3 of |f_E|."""
    keys = jax.random.split(jax.random.PRNGKey(0), 8192)
    progs = jax.vmap(lambda k: rp.sample_allocation(k, dtype=jnp.float32))(keys)
    elim = jax.vmap(rp.wrench_elimination)(progs.A, progs.b)
    x, info = jax.jit(lambda pb: socp.solve_batch(pb, DIMS, elim=elim, settings=S32, chunk=8))(progs)
    status, wres = np.asarray(info.status), np.asarray(info.wrench_residual)
    idx = np.flatnonzero(status == socp.Status.INFEASIBLE)
    assert len(idx) >= 300, len(idx)  # the benchmark draws about 6 % unreachable wrenches
    at_limit = []
    for i in idx:
        p = jax.tree.map(lambda a: np.asarray(a[i], np.float64), progs)
        assert hard_violation(p, np.asarray(x[i], np.float64), DIMS) <= _VIOL_F32, i
        _, st = clarabel_solve(p, DIMS)
        if st in ("Solved", "AlmostSolved"):
            at_limit.append(i)
            miss = max(wres[i], float(info.cone_violation[i]))  # the wrench, or the soft cones it gave way
            assert miss <= 1e-3 * np.linalg.norm(p.b), (i, miss, np.linalg.norm(p.b))
        else:
            assert st in ("PrimalInfeasible", "AlmostPrimalInfeasible"), (i, st)
    assert len(at_limit) <= 0.01 * len(idx), at_limit
