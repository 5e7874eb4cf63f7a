"""Constrained allocation: the full program (16) by the interior-point solver.

Maps one control step's AllocationProblem onto a ConeProgram
(:func:`random_problems.allocation_program`, every constraint of (9)-(13)
as settled in constraints.py) and solves it with :mod:`socp`, warm-started
from f_{k-1}. An infeasible wrench comes back with every cone kept and
G f = f_E met in least squares, flagged INFEASIBLE; the flight goes on.
"""

from __future__ import annotations

import jax.numpy as jnp

from cooptele.allocation import socp
from cooptele.allocation.problem import AllocationInfo, AllocationProblem
from cooptele.allocation.random_problems import Limits, allocation_dims, allocation_program
from cooptele.model.params import FlightParams


def settings_for(dtype) -> socp.SolverSettings:
    return socp.F64 if dtype == jnp.float64 else socp.F32


def program(params: FlightParams, prob: AllocationProblem):
    """(ConeProgram, ConeDims, Elimination, warm start x0 (3n,)) of one step's problem (16)."""
    g = params.nominal.grasp
    v, c = params.vehicle, params.limits
    lim = Limits(f_max=v.f_max, f_min=v.f_min, cos_gamma=v.cos_gamma, k=c.k_m, mu_s=c.mu_s, mu_t=c.mu_t,
                 r_d=c.r_d, f_frag=c.fragility)
    o, t, n = g.frame[:, :, 0], g.frame[:, :, 1], g.frame[:, :, 2]
    prog = allocation_program(g.r, t, o, n, g.r_b, prob.w, g.cone_axis, prob.u, prob.f_E, prob.f_prev,
                              prob.epsilon, lim)
    team = params.nominal  # G is constant in the object frame: its inverse and null space are precomputed
    elim = socp.Elimination(x_p=team.G_pinv @ prob.f_E, N=team.null, R=team.G_pinv)
    return prog, allocation_dims(params.n), elim, prob.f_prev.reshape(-1)


def allocate(params: FlightParams, prob: AllocationProblem):
    """(f (n, 3) object frame, AllocationInfo)."""
    prog, dims, elim, x0 = program(params, prob)
    x, info = socp.solve(prog, dims, x0=x0, elim=elim, settings=settings_for(prob.f_E.dtype))
    return x.reshape(-1, 3), AllocationInfo(
        status=info.status, iterations=info.iterations, wrench_residual=info.wrench_residual,
        primal_res=info.primal_res, dual_res=info.dual_res)
