"""The linear-cone iterations of :mod:`cooptele.solver` as ONE Pallas kernel.

The Mehrotra predictor-corrector of a QP after elimination (``solver.ipm._run`` with
linear cones only, ``minimise 0.5 a^T P a + q^T a  s.t.  G a + s = h, s >= 0``; for
R+ the Nesterov-Todd direction is the plain primal-dual one) written as a kernel
over tiles of ``lanes`` problems: a tile's data (G, h, P, q and the iterate) are
loaded once as (rows, lanes) arrays (registers, or thread-local memory where
Triton spills), every iteration runs inside
the kernel (a ``while_loop`` that stops when all lanes of the tile are done), and
only the result is written back. With XLA each iteration is about a hundred
kernels, each a pass over (rows, batch) arrays in GPU memory; here the memory
traffic of a whole solve is one read of the problem. Same method, same per-lane
freezing, step rejection and convergence tests as the XLA path (every row reduction
stacked into one pass; the sums run in another order, so the iterates agree to
rounding, not bitwise).

Rows are padded to a power of two (Triton's tile sizes) with inert rows
(G = 0, h = 1, s = 1, z = 0) that every row reduction masks out; lanes are
padded to whole tiles with copies of the last lane, which start done.

Backend: Triton through ``jax.experimental.pallas`` on a GPU; on a CPU the same
kernel runs in Pallas' interpreter (correct, slow: for tests only).
Forward only: gradients come from the implicit differentiation of socp, which
uses the solution and not the iterations. The elastic phase of a program with
``ConeDims.blocks`` (the allocation: each row reads one vehicle) passes its rows
blocked: 3 stored coefficients per row and the 9 x 9 basis T (``basis``, ``runs`` of
:func:`run`), a third of the per-lane data of the dense 9-column rows. Speed on one
H100 against the XLA path: docs/performance.md, "Force allocation solvers".
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax import lax
from jax.experimental import pallas as pl
from jax.experimental.pallas import triton as pltr

# Registers a trace-context flag (pallas_fuser_disable_nested_fuse) at import. Pallas'
# interpreter imports this module lazily, during the first trace of a kernel; the flag then
# joined every jit cache key, so each function jitted before that was traced and compiled
# again at its next call (measured: the first timed call of a benchmark entry, 20 s).
try:
    from jax.experimental.pallas import fuser  # noqa: F401
except ImportError:  # a jax without it has no such flag either
    pass

from cooptele.solver import unrolled


def _next_pow2(n):
    return 1 << max(0, int(n - 1).bit_length())


def _kernel(k, M, Mp, n_iter, degree, tol, dual_tol, step_fraction, refine, cert_tol, blocks,
            p_ref, q_ref, c0_ref, g_ref, t_ref, h_ref, a_ref, s_ref, z_ref, done_ref, steps_ref, cert_ref,
            ao_ref, so_ref, zo_ref, doneo_ref, stepso_ref, certo_ref, rx_ref, rz_ref, gap_ref):
    dt = h_ref.dtype
    eps, tiny = float(jnp.finfo(dt).eps), float(jnp.finfo(dt).tiny)
    kg = k if blocks is None else blocks[0]  # stored columns of G
    G = [g_ref[pl.ds(j * Mp, Mp), :] for j in range(kg)]  # kg x (Mp, T)
    h = h_ref[...]
    P = [[p_ref[i * k + j] for j in range(k)] for i in range(k)]  # (T,)
    q = [q_ref[j] for j in range(k)]
    c0 = c0_ref[...]
    row = lax.broadcasted_iota(jnp.int32, h.shape, 0)
    valid = row < M  # (Mp, T)
    zero = jnp.zeros((), dt)
    rsum = lambda v: jnp.sum(v, axis=0)  # noqa: E731  (G-weighted terms vanish on padded rows)
    msum = lambda v: jnp.sum(jnp.where(valid, v, zero), axis=0)  # noqa: E731
    mmax = lambda v: jnp.max(jnp.where(valid, v, zero), axis=0)  # noqa: E731  (of |.|)
    mmin = lambda v: jnp.min(jnp.where(valid, v, jnp.inf), axis=0)  # noqa: E731
    amax_h = mmax(jnp.abs(h))
    amaxv = lambda vs: functools.reduce(jnp.maximum, [jnp.abs(v) for v in vs])  # noqa: E731
    dtol = tol if dual_tol is None else max(tol, dual_tol)
    if blocks is not None:  # G = G_x T: G holds the kb nonzero columns of each row's block
        kb, runs = blocks
        Tm = [[t_ref[i * k + j] for j in range(k)] for i in range(len(runs) * kb)]  # (n, m) of (T,)
        inb = [(row >= a) & (row < e) for a, e in runs]  # block b = rows [a, e)

    def xmv(v):  # x = T v
        return [functools.reduce(jnp.add, [Tm[i][j] * v[j] for j in range(k)]) for i in range(len(Tm))]

    def tmv(xs):  # T^T xs
        return [functools.reduce(jnp.add, [Tm[i][j] * xs[i] for i in range(len(Tm))]) for j in range(k)]

    def colmv(v):  # G v: (Mp, T)
        if blocks is None:
            return functools.reduce(jnp.add, [G[j] * v[j][None, :] for j in range(k)])
        x = xmv(v)
        return functools.reduce(jnp.add, [jnp.where(inb[b], functools.reduce(
            jnp.add, [G[j] * x[b * kb + j][None, :] for j in range(kb)]), zero) for b in range(len(inb))])

    def gtv(w):  # G^T w: k x (T,)
        if blocks is None:
            return [rsum(G[j] * w) for j in range(k)]
        return tmv([rsum(jnp.where(inb[b], G[j] * w, zero)) for b in range(len(inb)) for j in range(kb)])

    def gram(d):  # P + G^T diag(d) G, nested lists
        H = [[None] * k for _ in range(k)]
        if blocks is None:
            for i in range(k):
                for j in range(i + 1):
                    H[i][j] = H[j][i] = P[i][j] + rsum(G[i] * G[j] * d)
            return H
        B = []  # per block, kb x kb
        for b in range(len(inb)):
            db = jnp.where(inb[b], d, zero)
            Bb = [[None] * kb for _ in range(kb)]
            for i in range(kb):
                for j in range(i + 1):
                    Bb[i][j] = Bb[j][i] = rsum(G[i] * G[j] * db)
            B.append(Bb)
        # (T^T B T)[u][w] = sum_b sum_i T[b i][u] BT_b[i][w], BT_b = B_b T_b
        BT = [[[functools.reduce(jnp.add, [B[b][i][j] * Tm[b * kb + j][w] for j in range(kb)]) for w in range(k)]
               for i in range(kb)] for b in range(len(inb))]
        for u in range(k):
            for w in range(u + 1):
                acc = P[u][w]
                for b in range(len(inb)):
                    for i in range(kb):
                        acc = acc + Tm[b * kb + i][u] * BT[b][i][w]
                H[u][w] = H[w][u] = acc
        return H

    def sums(a, s, z):
        Ga = colmv(a)
        rz = Ga + s - h
        isv = 1.0 / s
        d = z * isv
        t_aff = d * rz - z
        Gz = gtv(z)
        H = gram(d)
        Pa = [functools.reduce(jnp.add, [P[i][j] * a[j] for j in range(k)]) for i in range(k)]
        rx = [Pa[i] + q[i] + Gz[i] for i in range(k)]
        return dict(rz=rz, isv=isv, d=d, H=H, gap=msum(s * z), Gt=gtv(t_aff),
                    Gis=gtv(isv), rx=rx, Pa=Pa, Gz=Gz,
                    amax_rz=mmax(jnp.abs(rz)), amax_Ga=mmax(jnp.abs(Ga)), amax_s=mmax(jnp.abs(s)))

    def converged(a, st, loose=False):
        pobj = functools.reduce(jnp.add, [a[i] * (0.5 * st["Pa"][i] + q[i]) for i in range(k)])
        if loose:
            pobj = pobj + c0
        big_d = jnp.maximum(jnp.maximum(amaxv(st["Pa"]), amaxv(q)), amaxv(st["Gz"]))
        big_p = jnp.maximum(jnp.maximum(st["amax_Ga"], st["amax_s"]), amax_h)
        return ((amaxv(st["rx"]) <= dtol * (1.0 + big_d)) & (st["amax_rz"] <= tol * (1.0 + big_p))
                & (st["gap"] <= tol * (1.0 + jnp.abs(pobj))))

    def step(a, s, z, st):
        rz, isv, d = st["rz"], st["isv"], st["d"]
        izv = 1.0 / z
        fac = unrolled.chol(st["H"], k, eps, tiny)
        mu = st["gap"] / degree
        rhs_aff = [-st["rx"][i] - st["Gt"][i] for i in range(k)]

        def solve(rhs):
            da = unrolled.chol_solve(fac, rhs)
            if refine:
                Gu = gtv(d * colmv(da))
                r = [rhs[i] - functools.reduce(jnp.add, [P[i][j] * da[j] for j in range(k)]) - Gu[i]
                     for i in range(k)]
                dd = unrolled.chol_solve(fac, r)
                da = [da[i] + dd[i] for i in range(k)]
            return da, -(rz + colmv(da))

        def max_step(ds, dz):
            t = jnp.max(jnp.where(valid, jnp.maximum(-ds * isv, -dz * izv), -jnp.inf), axis=0)
            return jnp.where(t > 0, 1.0 / jnp.where(t > 0, t, 1.0), jnp.inf)

        da, ds_a = solve(rhs_aff)
        dz_a = -d * ds_a - z
        alpha = jnp.minimum(1.0, max_step(ds_a, dz_a))
        dsdz = ds_a * dz_a * isv
        mu_aff = msum((s + alpha[None, :] * ds_a) * (z + alpha[None, :] * dz_a)) / degree
        sg = jnp.clip(mu_aff / mu, 0.0, 1.0)
        smu = sg * sg * sg * mu
        Gd = gtv(dsdz)
        rhs = [rhs_aff[i] + Gd[i] - smu * st["Gis"][i] for i in range(k)]
        da, ds = solve(rhs)
        dz = -d * ds - z - dsdz + smu[None, :] * isv
        alpha = jnp.minimum(1.0, step_fraction * max_step(ds, dz))
        s_new = jnp.where(valid, s + alpha[None, :] * ds, s)
        z_new = jnp.where(valid, z + alpha[None, :] * dz, z)
        return [a[i] + alpha * da[i] for i in range(k)], s_new, z_new

    def finite(v):
        return jnp.abs(v) < jnp.inf  # False for inf and NaN

    def body(c):
        n, a, s, z, done, steps, cert = c
        st = sums(a, s, z)
        done = done | converged(a, st)
        hz = msum(h * z)  # socp._certified: a Farkas certificate stops the lane
        new_cert = (hz < 0) & (amaxv(st["Gz"]) <= cert_tol * -hz) & ~done
        done, cert = done | new_cert, cert | new_cert
        a2, s2, z2 = step(a, s, z, st)
        low = jnp.minimum(mmin(s2), mmin(z2))
        ok = (low > 0) & finite(msum(s2 + z2) + functools.reduce(jnp.add, a2))
        keep = done | ~ok
        loose = ~ok & converged(a, st, loose=True)
        stalled = ~done & ~ok & ~loose  # socp._stop_if_stalled: a rejected step recurs unchanged
        cert = cert | stalled
        loose = loose | stalled
        done = done | loose
        a = [jnp.where(keep, a[i], a2[i]) for i in range(k)]
        s = jnp.where(keep[None, :], s, s2)
        z = jnp.where(keep[None, :], z, z2)
        return n + 1, a, s, z, done, jnp.where(keep, steps, steps + 1), cert

    def cond(c):
        return (c[0] < n_iter) & (jnp.max(jnp.where(c[4], 0, 1)) > 0)  # some lane of the tile not done

    init = (jnp.int32(0), [a_ref[j] for j in range(k)], s_ref[...], z_ref[...], done_ref[...] != 0, steps_ref[...],
            cert_ref[...] != 0)
    _, a, s, z, done, steps, cert = lax.while_loop(cond, body, init)
    st = sums(a, s, z)
    done = done | converged(a, st)
    for j in range(k):
        ao_ref[j] = a[j]
    so_ref[...] = s
    zo_ref[...] = z
    doneo_ref[...] = done.astype(jnp.int32)
    stepso_ref[...] = steps
    certo_ref[...] = cert.astype(jnp.int32)
    rx_ref[...] = amaxv(st["rx"])
    rz_ref[...] = st["amax_rz"]
    gap_ref[...] = st["gap"]


def run(P, q, c0, G, h, a, s, z, done, steps, cert, *, degree, n_iter, tol, dual_tol, step_fraction, refine,
        cert_tol, lanes=16, warps=4, interpret=None, basis=None, runs=None):
    """The main-phase (or elastic) iterations of a QP on lane-last data, one kernel call.

    Args (L lanes, k unknowns, M rows): P (k, k, L), q (k, L), c0 (L,), G (k, M, L)
    (column-major), h (M, L), iterate a (k, L), s, z (M, L) with s, z > 0,
    done (L,) bool, steps (L,) int32, cert (L,) bool (see socp._certified; a lane
    whose step is rejected stops, as socp._stop_if_stalled).
    Blocked G (lanes._BlockedG, the elastic phase with ConeDims.blocks): G is then
    (kb, M, L), the nonzero x-space columns of each row, basis (n, k, L) the basis T
    (constraint matrix G_x T) and runs ((start, stop), ...) the rows of block b,
    in block order, each block reading x[b kb : (b + 1) kb].
    Returns (a, s, z, done, steps, cert, amax |r_x|, amax |r_z|, s^T z) at exit.
    interpret: None = the interpreter unless the default backend is a GPU.
    """
    kg, M, L = G.shape
    k = kg if basis is None else basis.shape[1]
    dt = h.dtype
    Mp = _next_pow2(max(M, 16))
    T = int(lanes)
    Lp = -(-L // T) * T
    if interpret is None:
        interpret = jax.default_backend() not in ("gpu", "cuda", "rocm")

    def lanes_pad(x, fill=None):
        if Lp == L:
            return x
        if fill is None:
            return jnp.concatenate([x, jnp.repeat(x[..., -1:], Lp - L, axis=-1)], axis=-1)
        return jnp.concatenate([x, jnp.full(x.shape[:-1] + (Lp - L,), fill, x.dtype)], axis=-1)

    def rows_pad(x, fill):
        if Mp == M:
            return x
        widths = [(0, 0)] * x.ndim
        widths[-2] = (0, Mp - M)
        return jnp.pad(x, widths, constant_values=fill)

    Gp = lanes_pad(rows_pad(G, 0.0)).reshape(kg * Mp, Lp)
    Tp = lanes_pad(jnp.zeros((1, L), dt) if basis is None else basis.reshape(-1, L))
    hp = lanes_pad(rows_pad(h, 1.0))
    sp = lanes_pad(rows_pad(s, 1.0))
    zp = lanes_pad(rows_pad(z, 0.0))
    args = (lanes_pad(P.reshape(k * k, L)), lanes_pad(q), lanes_pad(c0), Gp, Tp, hp, lanes_pad(a), sp, zp,
            lanes_pad(done.astype(jnp.int32), 1), lanes_pad(steps.astype(jnp.int32)), lanes_pad(cert.astype(jnp.int32), 0))
    col = lambda r: pl.BlockSpec((r, T), lambda i: (0, i))  # noqa: E731
    vec = pl.BlockSpec((T,), lambda i: (i,))
    in_specs = [col(k * k), col(k), vec, col(kg * Mp), col(Tp.shape[0]), col(Mp), col(k), col(Mp), col(Mp), vec, vec, vec]
    out_specs = [col(k), col(Mp), col(Mp), vec, vec, vec, vec, vec, vec]
    sd = jax.ShapeDtypeStruct
    out_shape = [sd((k, Lp), dt), sd((Mp, Lp), dt), sd((Mp, Lp), dt), sd((Lp,), jnp.int32), sd((Lp,), jnp.int32),
                 sd((Lp,), jnp.int32), sd((Lp,), dt), sd((Lp,), dt), sd((Lp,), dt)]
    kern = functools.partial(_kernel, k, M, Mp, int(n_iter), float(degree), float(tol),
                             None if dual_tol is None else float(dual_tol), float(step_fraction), bool(refine),
                             float(cert_tol), None if basis is None else (kg, tuple((int(a), int(e)) for a, e in runs)))
    extra = {} if interpret else dict(compiler_params=pltr.CompilerParams(num_warps=warps, num_stages=1))
    out = pl.pallas_call(kern, grid=(Lp // T,), in_specs=in_specs, out_specs=out_specs, out_shape=out_shape,
                         interpret=interpret, **extra)(*args)
    ao, so, zo, do, sto, ce, rx, rz, gap = out
    return (ao[:, :L], so[:M, :L], zo[:M, :L], do[:L] != 0, sto[:L], ce[:L] != 0, rx[:L], rz[:L], gap[:L])


def supported(settings, lay):
    """True when the settings ask for the kernel and the cone is linear only."""
    return settings.kernel is not None and not lay[2]


__all__ = ["run", "supported"]
