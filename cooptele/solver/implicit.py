"""Gradients by implicit differentiation: the adjoint of the KKT system with the
complementarity relaxed to s o z = kappa e, at a point reached by Newton steps from the
solution (``jax.custom_vjp``; reverse mode only)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from cooptele.solver.cones import _apply, _layout_internal, _soft_rows
from cooptele.solver.ipm import _newton, _run
from cooptele.solver.lanes import _chol_solve, _cmv, _mtv, _mv
from cooptele.solver.phases import _coords, _elastic, _elastic_basis, _reduced, _start
from cooptele.solver.types import ConeProgram
from cooptele.struct import pytree_dataclass

# ---------------------------------------------------------------------------
# Implicit differentiation.


@pytree_dataclass
class _Primal:
    """The float part of a solution that the relaxed point starts from (lane-last)."""

    x: jax.Array
    s: jax.Array
    z: jax.Array
    elastic: jax.Array


def _elastic_core(prog, elim, settings, dims):
    soft = _soft_rows(dims)
    return _elastic(prog, elim, settings.elastic_penalty, soft=soft, rho_s=settings.soft_penalty), soft


def _relaxed_points(prog, elim, sol, dims, settings):
    """Newton steps from the solution to s o z = kappa e, for the main and the elastic problem."""
    lay, degree = _layout_internal(dims), dims.degree
    a1 = _coords(elim.N, sol.x - elim.x_p)
    a2 = jnp.concatenate([a1, float(np.sqrt(settings.elastic_penalty)) * (_mv(prog.A, sol.x) - prog.b)], axis=0)
    core2, soft = _elastic_core(prog, elim, settings, dims)
    if soft:  # v' = sqrt(rho_s) v, v the soft rows' relaxation: s - (h - G x) there
        v = (sol.s - (prog.h - _mv(prog.G, sol.x)))[np.asarray(soft)]
        a2 = jnp.concatenate([a2, float(np.sqrt(settings.soft_penalty)) * v], axis=0)
    # Elastic multipliers are ~ rho |A x - b|, so its relaxation is scaled by sqrt(rho)
    # (s = kappa / z must stay well above the rounding of s_0 - |s_1|).
    kappa_el = settings.kappa * float(np.sqrt(settings.elastic_penalty))
    out = []
    for core, a, kap in (
        (_reduced(prog, elim), a1, settings.kappa),
        (core2, a2, kappa_el),
    ):
        it, _ = _run(core, _start(a, sol.s, sol.z), lay, degree, settings, settings.relax_iterations, kap, True)
        out.append(it)
    return out


@functools.partial(jax.custom_vjp, nondiff_argnums=(0, 1))
def _implicit_x(settings, dims, prog, elim, sol):
    del settings, dims, prog, elim
    return sol.x


def _implicit_fwd(settings, dims, prog, elim, sol):
    it1, it2 = _relaxed_points(prog, elim, sol, dims, settings)
    return sol.x, (prog, elim, sol, it1.a, it1.s, it1.z, it2.a, it2.s, it2.z)


def _outer(u, v):
    return u[:, None] * v[None]


def _implicit_bwd(settings, dims, res, xbar):
    """Adjoint of the relaxed KKT system (see module docstring); everything lane-last."""
    prog, elim, sol, a1, s1, z1, a2, s2, z2 = res
    lay = _layout_internal(dims)
    rho = settings.elastic_penalty
    grads = []
    for core, (a, s, z), T, elastic in (
        (_reduced(prog, elim), (a1, s1, z1), elim.N, False),
        (_elastic_core(prog, elim, settings, dims)[0], (a2, s2, z2), _elastic_basis(elim, rho), True),
    ):
        scal, _, Gs, fac = _newton(core, s, z, lay)
        m = T.shape[1]  # unknowns beyond m: the soft rows' relaxation (no x-space column)
        x = elim.x_p + _mv(T, a[:m])
        rhs = _mtv(T, xbar)
        w = _chol_solve(fac, jnp.pad(rhs, ((0, a.shape[0] - m), (0, 0))))
        u1 = _mv(T, w[:m])
        u3 = _apply(scal, _cmv(Gs, w), lay, True)  # W^-2 G u1
        if elastic:
            y = rho * (_mv(prog.A, x) - prog.b)
            u2 = float(np.sqrt(rho)) * w[elim.N.shape[1] : m]
        else:
            y = -_mtv(elim.R, _mv(prog.P, x) + prog.q + _mtv(prog.G, z))
            u2 = _mtv(elim.R, xbar - _mv(prog.P, u1) - _mtv(prog.G, u3))
        grads.append(
            ConeProgram(
                P=-_outer(u1, x),
                q=-u1,
                A=-(_outer(y, u1) + _outer(u2, x)),
                b=u2,
                G=-(_outer(z, u1) + _outer(u3, x)),
                h=u3,
            )
        )
    use2 = sol.elastic > 0.5
    pbar = jax.tree.map(lambda g1, g2: jnp.where(use2, g2, g1), grads[0], grads[1])
    # Safety net: a lane whose relaxed point could not be formed gets a zero gradient
    # (never NaN); tests check that this does not happen on the test problems.
    finite = functools.reduce(jnp.logical_and, [jnp.all(jnp.isfinite(g), axis=tuple(range(g.ndim - 1))) for g in jax.tree.leaves(pbar)])
    pbar = jax.tree.map(lambda g: jnp.where(finite, g, 0.0), pbar)
    zeros = lambda t: jax.tree.map(jnp.zeros_like, t)  # noqa: E731
    return pbar, zeros(elim), zeros(sol)


_implicit_x.defvjp(_implicit_fwd, _implicit_bwd)
