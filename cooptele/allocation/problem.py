"""The allocation problem (16) of one control step, and the solvers' common interface.

Variables: thrusts f (n, 3) in the object frame. Cost (15):
0.5 |f|^2 + epsilon |f - f_prev|^2. Equality (14): G f = f_E. Inequalities:
chi (13) on f and on the predicted contact force d = f - w, with w the
vehicles' weight and inertial force predicted from the commanded object
acceleration (see constraints.py).
"""

from __future__ import annotations

import enum

import jax

from cooptele.struct import pytree_dataclass


class Status(enum.IntEnum):
    CONVERGED = 0
    MAX_ITER = 1
    INFEASIBLE = 2


@pytree_dataclass
class AllocationProblem:
    """f_E (6,) object-frame wrench; f_prev (n, 3) last solution; w (n, 3) predicted
    weight + inertial force of each vehicle (object frame); epsilon of (15); u (n, 3)
    unit directions for the linearised lower thrust bound (the previous thrust's)."""

    f_E: jax.Array
    f_prev: jax.Array
    w: jax.Array
    epsilon: jax.Array
    u: jax.Array


@pytree_dataclass
class AllocationInfo:
    """Per-sample solver status as values (never an exception)."""

    status: jax.Array  # int32, Status
    iterations: jax.Array  # int32
    wrench_residual: jax.Array  # |G f - f_E|, N or N m
    primal_res: jax.Array
    dual_res: jax.Array
