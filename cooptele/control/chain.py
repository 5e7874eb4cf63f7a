"""The control chain of one control step: pose (8) -> allocation (16) -> attitude (17)-(20) -> mixer.

Written for one sample; the controllers see only the nominal team of
``params.nominal`` and the sensed :class:`~cooptele.model.state.TeamState`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from cooptele import allocation, so3
from cooptele.allocation.problem import AllocationInfo, AllocationProblem
from cooptele.control import attitude, pose
from cooptele.model.params import GRAVITY, FlightParams
from cooptele.model.state import ObjectAccel, TeamState, vehicle_accel_body
from cooptele.struct import pytree_dataclass


@pytree_dataclass
class Command:
    """What one control step decides (object frame unless noted).

    Attributes:
      thrust: (n, 4) N, rotor thrusts after the mixer's clipping.
      f_world: (n, 3) N, allocated thrust per vehicle, world frame (the next f_{k-1}).
      f_E: (6,) the pose controller's wrench (8).
      info: AllocationInfo of the allocation.
      saturated: () int, rotors clipped by the mixer.
      vehicle_att_err: (n,) rad, rotation angle of R_d^T R_i of (18).
      problem: the AllocationProblem (16) that was solved.
    """

    thrust: jax.Array
    f_world: jax.Array
    f_E: jax.Array
    info: AllocationInfo
    saturated: jax.Array
    vehicle_att_err: jax.Array
    problem: AllocationProblem


def vehicle_load(m_v, s: TeamState, acc: ObjectAccel, r):
    """m_i (a_i + g w_3) in the object frame, (n, 3): what a vehicle's thrust spends on itself."""
    g_b = s.R.T @ jnp.array([0.0, 0.0, GRAVITY], dtype=s.p.dtype)
    return m_v * (vehicle_accel_body(s, acc, r) + g_b)


def control(params: FlightParams, s: TeamState, ref: pose.PoseRef, f_prev_w) -> Command:
    """The whole chain for sensed state ``s``, pose reference ``ref`` and last allocation
    ``f_prev_w`` (n, 3) world."""
    f_e, acc_cmd = pose.pose_control(params.gains, params.nominal, s, ref)
    w = vehicle_load(params.vehicle.mass, s, acc_cmd, params.nominal.grasp.r)
    f_prev_b = f_prev_w @ s.R  # R^T f for each row
    u = f_prev_b / so3.safe_norm(f_prev_b)[:, None]
    prob = AllocationProblem(f_E=f_e, f_prev=f_prev_b, w=w, epsilon=params.gains.epsilon, u=u)
    f_b, info = allocation.allocate(params, prob)
    f_w = f_b @ s.R.T
    yaw = jnp.arctan2(s.R[1, 0], s.R[0, 0])
    lam, u_moment, r_d = jax.vmap(attitude.attitude_thrust, (None, None, 0, 0, 0, None))(
        params.gains, params.vehicle, f_w, s.R_v, s.w_v, yaw
    )
    thrust, n_sat = jax.vmap(attitude.mix, (None, 0, 0))(params.vehicle, lam, u_moment)
    att = jax.vmap(lambda a, b: so3.rotation_angle(a.T @ b))(r_d, s.R_v)
    return Command(thrust=thrust, f_world=f_w, f_E=f_e, info=info, saturated=jnp.sum(n_sat), vehicle_att_err=att,
                   problem=prob)


def hover_allocation(params: FlightParams, s: TeamState):
    """Minimum-norm thrusts (n, 3) world that hold the team still: the initial f_{k-1}."""
    zero = jnp.zeros(3, s.p.dtype)
    f_e = pose.team_wrench(params.nominal, s, ObjectAccel(a=zero, alpha=zero))
    return (params.nominal.G_pinv @ f_e).reshape(-1, 3) @ s.R.T
