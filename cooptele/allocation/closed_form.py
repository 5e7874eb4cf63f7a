"""Closed-form allocation: minimise (15) under the wrench equality (14) alone.

Stationarity of 0.5|f|^2 + eps|f - f_prev|^2 + lambda^T (G f - f_E) gives
f = G^+ f_E + w (I - G^+ G) f_prev with w = 2 eps / (1 + 2 eps): epsilon
only weighs how much of the previous internal (null-space) force is kept.
"""

from __future__ import annotations

import jax.numpy as jnp

from cooptele.allocation.problem import AllocationInfo, AllocationProblem, Status
from cooptele.model.params import FlightParams


def allocate(params: FlightParams, prob: AllocationProblem):
    """(f (n, 3) object frame, AllocationInfo)."""
    team = params.nominal
    fp = prob.f_prev.reshape(-1)
    wgt = 2 * prob.epsilon / (1 + 2 * prob.epsilon)
    f = team.G_pinv @ prob.f_E + wgt * (fp - team.G_pinv @ (team.G @ fp))
    res = jnp.linalg.norm(team.G @ f - prob.f_E)
    zero = jnp.zeros((), f.dtype)
    info = AllocationInfo(
        status=jnp.asarray(Status.CONVERGED, jnp.int32), iterations=jnp.asarray(0, jnp.int32),
        wrench_residual=res, primal_res=res, dual_res=zero,
    )
    return f.reshape(-1, 3), info
