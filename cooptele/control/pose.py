"""Object pose controller, eq. (8), on SO(3).

f_E = M_hat mu + b_hat + g_hat for the nominal rigid team (object plus
vehicles as point masses at their joints). Position error x_tilde is taken in
the world frame; the orientation error is the geometric e_R of Lee et al.
(the same as (18)), in the object frame, so mu's angular part is
alpha = -K_P,rot e_R - K_D,rot e_w. f_E is returned in the object frame, where
the grasp matrix (3) is constant.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from cooptele import so3
from cooptele.model.params import GRAVITY, Gains, TeamModel
from cooptele.model.state import ObjectAccel, TeamState
from cooptele.struct import pytree_dataclass


@pytree_dataclass
class PoseRef:
    """Desired object pose: p (3,) m, v (3,) m/s world; R (3, 3); w (3,) rad/s body."""

    p: jax.Array
    v: jax.Array
    R: jax.Array
    w: jax.Array


def pose_errors(s: TeamState, ref: PoseRef):
    """(position error (3,) world = p_d - p, attitude error e_R (3,), angular-velocity error e_w (3,))."""
    e_r = so3.attitude_error(s.R, ref.R)
    e_w = s.w - s.R.T @ ref.R @ ref.w
    return ref.p - s.p, e_r, e_w


def commanded_accel(gains: Gains, s: TeamState, ref: PoseRef) -> ObjectAccel:
    """mu of (8): world linear and body angular acceleration commands."""
    e_p, e_r, e_w = pose_errors(s, ref)
    a = gains.kp[:3] * e_p + gains.kd[:3] * (ref.v - s.v)
    alpha = -gains.kp[3:] * e_r - gains.kd[3:] * e_w
    return ObjectAccel(a=a, alpha=alpha)


def team_wrench(team: TeamModel, s: TeamState, acc: ObjectAccel):
    """Newton-Euler of the rigid team about the object CoM, object frame (6,):
    the total thrust wrench G f that produces ``acc`` against gravity."""
    m, c, j = team.mass, team.com, team.inertia
    a_g = s.R.T @ (acc.a + jnp.array([0.0, 0.0, GRAVITY], dtype=acc.a.dtype))
    w, alpha = s.w, acc.alpha
    force = m * (a_g + jnp.cross(alpha, c) + jnp.cross(w, jnp.cross(w, c)))
    torque = j @ alpha + jnp.cross(w, j @ w) + m * jnp.cross(c, a_g)
    return jnp.concatenate([force, torque])


def pose_control(gains: Gains, team: TeamModel, s: TeamState, ref: PoseRef):
    """(f_E (6,) object frame, commanded ObjectAccel) of (8)."""
    acc = commanded_accel(gains, s, ref)
    return team_wrench(team, s, acc), acc
