"""The allocation programs (16) a flight actually posed, rebuilt from its StepLog.

Every control step logs its AllocationProblem (f_E, f_{k-1}, the predicted
vehicle load w, the lower-bound directions u); ``programs`` turns a log (any
leading axes: samples, steps) into a flat batch of ConeProgram for offline
re-solves: the reference-solver tests and the allocation benchmark.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from cooptele.allocation import ipm
from cooptele.allocation.problem import AllocationProblem
from cooptele.model.params import FlightParams


def problems(params: FlightParams, log) -> AllocationProblem:
    """AllocationProblem batch (B,) from a StepLog with leading axes (..., K)."""
    n = params.n
    f_e = jnp.reshape(log.f_E, (-1, 6))
    flat = lambda a: jnp.reshape(a, (-1, n, 3))  # noqa: E731
    eps = jnp.full(f_e.shape[:1], params.gains.epsilon, f_e.dtype)
    return AllocationProblem(f_E=f_e, f_prev=flat(log.alloc_f_prev), w=flat(log.alloc_w), epsilon=eps,
                             u=flat(log.alloc_u))


def programs(params: FlightParams, log):
    """(ConeProgram (B, ...), ConeDims, Elimination (B, ...), warm start x0 (B, 3n)) of every logged step."""
    prog, dims, elim, x0 = jax.vmap(lambda p: ipm.program(params, p))(problems(params, log))
    return prog, dims, elim, x0
