"""The interior-point iterations on a reduced problem without equalities (lane-last):
residuals, convergence and certificate tests, the NT-scaled Mehrotra predictor-corrector
step, backtracking on second-order cones, and the iteration loops."""

from __future__ import annotations


import jax
import jax.numpy as jnp
from jax import lax

from cooptele.solver import pallas_qp
from cooptele.solver.cones import (
    _apply,
    _identity,
    _jordan,
    _ldiv,
    _max_step,
    _min_eig,
    _nt_scaling,
)
from cooptele.solver.lanes import _BlockedG, _cgram, _chol, _chol_solve, _cmtv, _cmv, _mv
from cooptele.struct import pytree_dataclass

# ---------------------------------------------------------------------------
# Conventions: every per-problem array carries a TRAILING lane axis L (see
# cooptele.solver.lanes); `solve` uses L = 1, `solve_batch` moves the batch axis last.


# ---------------------------------------------------------------------------
# The interior-point method on a reduced problem without equalities.


@pytree_dataclass
class _Core:
    """minimise 0.5 a^T P a + q^T a  s.t.  G a + s = h, s in K (internal order), lane-last.

    G is stored column-major, (m, M, L); c0 (L,) is the objective's constant (at x_p)."""

    P: jax.Array
    q: jax.Array
    G: jax.Array
    h: jax.Array
    c0: jax.Array


@pytree_dataclass
class _Iterate:
    a: jax.Array  # (m, L)
    s: jax.Array  # (M, L)
    z: jax.Array  # (M, L)
    done: jax.Array  # (L,) bool: the lane stopped (converged, or cert)
    steps: jax.Array  # (L,) int32
    cert: jax.Array  # (L,) bool: stopped unconverged (a certificate of primal infeasibility, or stalled)


def _amax(v):
    return jnp.max(jnp.abs(v), axis=0)


def _residuals(core: _Core, it: _Iterate):
    Pa, Gz, Ga = _mv(core.P, it.a), _cmtv(core.G, it.z), _cmv(core.G, it.a)
    rx = Pa + core.q + Gz
    rz = Ga + it.s - core.h
    gap = jnp.sum(it.s * it.z, axis=0)
    return rx, rz, gap, (Pa, Gz, Ga)


def _scales(core, it, terms, tol, loose=False, dual_tol=None):
    """What the dual residual, the primal residual and the gap are each held to (see
    :func:`_converged`), per lane."""
    Pa, Gz, Ga = terms
    pobj = jnp.sum(it.a * (0.5 * Pa + core.q), axis=0) + (core.c0 if loose else 0.0)
    big_d = jnp.maximum(jnp.maximum(_amax(Pa), _amax(core.q)), _amax(Gz))
    big_p = jnp.maximum(jnp.maximum(_amax(Ga), _amax(it.s)), _amax(core.h))
    dtol = tol if dual_tol is None else max(tol, dual_tol)
    return dtol * (1.0 + big_d), tol * (1.0 + big_p), tol * (1.0 + jnp.abs(pobj))


def _converged(core, it, rx, rz, gap, terms, tol, loose=False, dual_tol=None):
    """Residuals and gap relative to the size of their terms, each <= tol.

    dual: |P a + q + G^T z| <= tol (1 + max(|P a|, |q|, |G^T z|)); primal likewise
    with (|G a|, |s|, |h|); gap: s^T z <= tol (1 + |reduced objective|). loose: the
    gap relative to the objective of the original problem (constant at x_p included),
    accepted only for a lane whose next step hits the rounding limit of the cone."""
    d, p, g = _scales(core, it, terms, tol, loose, dual_tol)
    return (_amax(rx) <= d) & (_amax(rz) <= p) & (gap <= g)


def _distance(core, it, rx, rz, gap, terms, tol, dual_tol=None):
    """How far a lane is from :func:`_converged`: the largest of its dual residual, primal
    residual and gap, each over what it is held to (<= 1: converged)."""
    d, p, g = _scales(core, it, terms, tol, dual_tol=dual_tol)
    return jnp.maximum(jnp.maximum(_amax(rx) / d, _amax(rz) / p), gap / g)


def _certified(Gz, hz, settings):
    """Per lane: z certifies that no a meets G a + s = h, s in K (Farkas): z in K (kept by
    the iterations), h^T z < 0 and |G^T z|_inf <= certificate_tol (-h^T z). Scale-free."""
    return (hz < 0) & (_amax(Gz) <= settings.certificate_tol * -hz)


def _stop_if_certified(it, cert):
    """Stop (freeze) a running lane that carries a certificate of infeasibility."""
    new = cert & ~it.done
    return it.replace(done=it.done | new, cert=it.cert | new)


def _stop_if_stalled(it, stalled):
    """Stop (freeze, unconverged) a lane whose step was rejected and that is not converged:
    its iterate is unchanged, so every later iteration of the same loop would compute and
    reject the same step. Stopping it changes no output; only its buffer (a while_loop) or
    kernel tile can exit sooner. Not in the fixed-count scans before compaction: there
    the lane goes on in a straggler buffer, a differently compiled loop whose round-off
    can accept the step."""
    return it.replace(done=it.done | stalled, cert=it.cert | stalled)


def _inside(v, lay):
    """Per lane: v strictly inside K and finite."""
    return jnp.all(_min_eig(v, lay) > 0, axis=0) & jnp.all(jnp.isfinite(v), axis=0)


def _newton(core, s, z, lay):
    """Scaling, lambda, scaled constraint matrix W^-1 G and factored H = P + G^T W^-2 G."""
    scal = _nt_scaling(s, z, lay)
    lam = _apply(scal, z, lay, False)
    Gs = _apply(scal, core.G, lay, True)
    fac = _chol(core.P + _cgram(Gs))
    return scal, lam, Gs, fac


def _direction(core, scal, Gs, fac, rx, rz, c, lay, refine=False):
    """Solve the scaled Newton system with lam o (dz~ + ds~) = lam o c.

    refine: one step of iterative refinement on P da + Gs^T (Gs da + t) = -rx
    (for the elastic phase, whose H is badly conditioned)."""
    t = _apply(scal, rz, lay, True) + c
    rhs = -rx - _cmtv(Gs, t)
    da = _chol_solve(fac, rhs)
    if refine:
        da = da + _chol_solve(fac, rhs - _mv(core.P, da) - _cmtv(Gs, _cmv(Gs, da)))
    dz_t = _cmv(Gs, da) + t
    ds_t = c - dz_t
    return da, ds_t, dz_t


# On second-order cones the fraction of the longest step that is taken falls from
# step_fraction (for a step that could go the whole way) to STEP_FRACTION_BLOCKED (for one
# blocked at its start), gamma = 0.9 + 0.09 min(1, t_max) as in SDPT3. A fixed 0.99 let
# float32 iterates near the capacity boundary put a multiplier on a cone's rounding limit
# (lambda_min(z) ~ eps |z|), from which no step is accepted. QPs keep the fixed fraction
# (their iterations also run in the fused kernel).
STEP_FRACTION_BLOCKED = 0.9


def _step_length(tmax, settings, lay, main):
    """alpha = min(1, gamma t_max) (see STEP_FRACTION_BLOCKED); main: a step of the method
    (not a Newton step to the relaxed point of the gradient)."""
    if main and lay[2]:
        lo = min(STEP_FRACTION_BLOCKED, settings.step_fraction)
        return jnp.minimum(1.0, (lo + (settings.step_fraction - lo) * jnp.minimum(1.0, tmax)) * tmax)
    return jnp.minimum(1.0, settings.step_fraction * tmax)


def _ipm_step(core, it, lay, degree, settings, kappa=None, refine=False):
    """One Mehrotra predictor-corrector step; with kappa, one Newton step to s o z = kappa e."""
    rx, rz, _, _ = _residuals(core, it)
    scal, lam, Gs, fac = _newton(core, it.s, it.z, lay)
    e = _identity(lay, it.s.dtype)
    if kappa is None:
        mu = jnp.sum(lam * lam, axis=0) / degree
        # float32 needs the predictor refined too; float64 does not (same statuses, faster)
        refine_aff = refine and it.s.dtype == jnp.float32
        da, ds_t, dz_t = _direction(core, scal, Gs, fac, rx, rz, -lam, lay, refine_aff)
        alpha = jnp.minimum(1.0, jnp.minimum(_max_step(lam, ds_t, lay), _max_step(lam, dz_t, lay)))
        mu_aff = jnp.sum((lam + alpha * ds_t) * (lam + alpha * dz_t), axis=0) / degree
        sigma = jnp.clip(mu_aff / mu, 0.0, 1.0) ** 3
        rc = -_jordan(lam, lam, lay) - _jordan(ds_t, dz_t, lay) + e * (sigma * mu)
    else:
        rc = -_jordan(lam, lam, lay) + kappa * e
    c = _ldiv(lam, rc, lay)
    da, ds_t, dz_t = _direction(core, scal, Gs, fac, rx, rz, c, lay, refine)
    tmax = jnp.minimum(_max_step(lam, ds_t, lay), _max_step(lam, dz_t, lay))
    alpha = _step_length(tmax, settings, lay, kappa is None)
    return _Iterate(
        a=it.a + alpha * da,
        s=it.s + alpha * _apply(scal, ds_t, lay, False),
        z=it.z + alpha * _apply(scal, dz_t, lay, True),
        done=it.done,
        steps=it.steps + 1,
        cert=it.cert,
    )


# A step rejected on a second-order cone (it rounds onto the boundary, or overflows) is
# retried at these fractions of its length, along the same direction: without it a float32
# lane stalls with the gap at 1e-3 .. 1e-2. QPs never take it.
BACKTRACK = (0.5, 0.1)


def _backtrack(it, new, ok, lay, factors):
    """Where the step to ``new`` is rejected (ok False: it rounds onto a cone's boundary or
    overflows), try the shorter steps it + f (new - it), f in ``factors`` in turn, and take
    the first that lies strictly inside K; (new, ok) updated. Same direction, no new solve.
    Skipped (lax.cond) when no running lane was rejected, the common case."""
    if not factors:
        return new, ok

    def retry(c):
        new, ok = c
        for f in factors:
            cand = new.replace(a=it.a + f * (new.a - it.a), s=it.s + f * (new.s - it.s), z=it.z + f * (new.z - it.z))
            ok_c = _inside(cand.s, lay) & _inside(cand.z, lay) & jnp.all(jnp.isfinite(cand.a), axis=0)
            take = ~ok & ok_c
            new = jax.tree.map(lambda c, n: jnp.where(take, c, n), cand, new)
            ok = ok | ok_c
        return new, ok

    return lax.cond(jnp.any(~ok & ~it.done), retry, lambda c: c, (new, ok))


def _run(core, it, lay, degree, settings, n_iter, kappa=None, refine=False, early_exit=False, exit_when_done=False,
         keep_best=False):
    """n_iter steps in lax.scan; a lane freezes (jnp.where) once converged.

    With kappa: Newton steps towards the relaxed point, no convergence test.
    exit_when_done: a while_loop that stops once every lane is done (same per-lane
    arithmetic). early_exit: that, and a stalled lane stops (for compacted buffers and
    loops that nothing follows). keep_best: a lane that does not converge ends at its
    iterate nearest convergence (:func:`_distance`), not its last (see :func:`_better`; on the
    XLA path: the fused kernel ends at its last)."""

    dense = not isinstance(core.G, _BlockedG)
    keep_best = keep_best and kappa is None
    if kappa is None and pallas_qp.supported(settings, lay):
        if dense:
            G, blk = core.G, {}
        else:  # linear rows sorted by block: one run per block, in block order
            assert [b for _, _, b in core.G.runs] == list(range(core.G.nb)), core.G.runs
            G, blk = core.G.Gx, dict(basis=core.G.T, runs=tuple((a, e) for a, e, _ in core.G.runs))
        out = pallas_qp.run(
            core.P, core.q, core.c0, G, core.h, it.a, it.s, it.z, it.done, it.steps, it.cert, degree=degree,
            n_iter=n_iter, tol=settings.tol, dual_tol=settings.dual_tol, step_fraction=settings.step_fraction,
            refine=refine, cert_tol=settings.certificate_tol, lanes=settings.kernel.lanes, warps=settings.kernel.warps,
            **blk)
        a, s, z, done, steps, cert, rx, rz, gap = out
        # The kernel returns max |r_x|, max |r_z| per lane; as (1, L) rows they read as the residuals.
        return _Iterate(a=a, s=s, z=z, done=done, steps=steps, cert=cert), (rx[None], rz[None], gap)

    def body(it):
        if keep_best:
            it, best = it
        if kappa is None:
            rx, rz, gap, terms = _residuals(core, it)
            if keep_best:
                best = _better(best, it, _distance(core, it, rx, rz, gap, terms, settings.tol, settings.dual_tol))
            it = it.replace(done=it.done | _converged(core, it, rx, rz, gap, terms, settings.tol, dual_tol=settings.dual_tol))
            it = _stop_if_certified(it, _certified(terms[1], jnp.sum(core.h * it.z, axis=0), settings))
        new = _ipm_step(core, it, lay, degree, settings, kappa, refine)
        # A step that rounds onto the cone boundary (or overflows) is rejected; such
        # a lane is accepted if it meets tol with the gap relative to the full objective.
        ok = _inside(new.s, lay) & _inside(new.z, lay) & jnp.all(jnp.isfinite(new.a), axis=0)
        if kappa is None and lay[2]:
            new, ok = _backtrack(it, new, ok, lay, BACKTRACK)
        keep = it.done | ~ok
        new = jax.tree.map(lambda n, o: jnp.where(keep, o, n), new, it)
        if kappa is None:
            loose = ~ok & _converged(core, it, rx, rz, gap, terms, settings.tol, loose=True, dual_tol=settings.dual_tol)
            new = new.replace(done=new.done | loose)
            if early_exit:
                new = _stop_if_stalled(new, ~it.done & ~ok & ~loose)
        return (new, best) if keep_best else new

    if keep_best:
        it = (it, (jnp.full(it.done.shape, jnp.inf, it.s.dtype), it.a, it.s, it.z))
    done = (lambda c: jnp.all(c[0].done)) if keep_best else (lambda c: jnp.all(c.done))
    if (early_exit or exit_when_done) and kappa is None:
        _, it = lax.while_loop(lambda c: (c[0] < n_iter) & ~done(c[1]), lambda c: (c[0] + 1, body(c[1])), (0, it))
    else:
        it, _ = lax.scan(lambda c, _: (body(c), None), it, None, length=n_iter)
    rx, rz, gap, terms = _residuals(core, it[0] if keep_best else it)
    if keep_best:
        it, best = it
        conv = _converged(core, it, rx, rz, gap, terms, settings.tol, dual_tol=settings.dual_tol)
        back = ~conv & ~(_distance(core, it, rx, rz, gap, terms, settings.tol, settings.dual_tol) <= best[0])
        it = it.replace(a=jnp.where(back, best[1], it.a), s=jnp.where(back, best[2], it.s), z=jnp.where(back, best[3], it.z))
        rx, rz, gap, terms = _residuals(core, it)
    it = it.replace(done=it.done | _converged(core, it, rx, rz, gap, terms, settings.tol, dual_tol=settings.dual_tol))
    return it, (rx, rz, gap)


# In the elastic phase the penalty makes H = P + G^T W^-2 G badly conditioned as the gap
# closes: on a lane whose dual residual stops short of its tolerance, the iterations that
# follow can lose it by orders of magnitude (measured: from 3e-6 to 1e6 within 25 steps,
# the elastic objective 8 % above its optimum). That phase therefore ends each lane that
# does not converge at the iterate nearest convergence it visited.
def _better(best, it, dist):
    """(distance, a, s, z) of the nearest-to-convergence iterate so far, ``it`` at ``dist``
    taken where it is nearer (a frozen lane's iterate does not move, so it changes nothing)."""
    take = dist < best[0]
    return (jnp.where(take, dist, best[0]),) + tuple(jnp.where(take, n, o) for n, o in zip((it.a, it.s, it.z), best[1:]))
