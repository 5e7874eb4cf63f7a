"""Constrained allocation: the full program (16) by the conic interior-point solver.

Maps one control step's AllocationProblem onto a ConeProgram
(:func:`cooptele.allocation.program.allocation_program`, every constraint of the
table in :mod:`cooptele.allocation.constraints`) and solves it with
:mod:`cooptele.solver`, warm-started from f_{k-1}. A wrench out of reach of (16) comes
back flagged INFEASIBLE by the degradation policy (docs/modeling.md): the wrench met
with the joint cones (9) exceeded by the least amount, the thrust bounds (10) and the
grasp (11)-(12) kept; beyond those, the wrench met in least squares. The flight goes on.
"""

from __future__ import annotations

import jax.numpy as jnp

from cooptele import solver
from cooptele.allocation import constraints
from cooptele.allocation.problem import AllocationInfo, AllocationProblem
from cooptele.allocation.program import allocation_dims, allocation_program, program_arrays
from cooptele.model.params import FlightParams


def settings_for(dtype) -> solver.SolverSettings:
    return solver.F64 if dtype == jnp.float64 else solver.F32


def program(params: FlightParams, prob: AllocationProblem):
    """(ConeProgram, ConeDims, Elimination, warm start x0 (3n,)) of one step's problem (16)."""
    r, t, o, n, r_b, a = program_arrays(params.nominal.grasp)
    lim = constraints.limits(params.vehicle, params.limits)
    prog = allocation_program(r, t, o, n, r_b, prob.w, a, prob.u, prob.f_E, prob.f_prev, prob.epsilon, lim)
    team = params.nominal  # G is constant in the object frame: its inverse and null space are precomputed
    elim = solver.Elimination(x_p=team.G_pinv @ prob.f_E, N=team.null, R=team.G_pinv)
    return prog, allocation_dims(params.n), elim, prob.f_prev.reshape(-1)


def allocate(params: FlightParams, prob: AllocationProblem):
    """(f (n, 3) object frame, AllocationInfo)."""
    prog, dims, elim, x0 = program(params, prob)
    x, info = solver.solve(prog, dims, x0=x0, elim=elim, settings=settings_for(prob.f_E.dtype))
    return x.reshape(-1, 3), AllocationInfo(
        status=info.status, iterations=info.iterations, wrench_residual=info.wrench_residual,
        primal_res=info.primal_res, dual_res=info.dual_res)
