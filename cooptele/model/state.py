"""What the sensors read: object and vehicle states from MuJoCo's qpos/qvel.

Perfect sensing. The layout is fixed by :mod:`cooptele.model.mjcf`: the
object's free joint (qpos 0:7, qvel 0:6: world position, quaternion, world
linear velocity, body angular velocity), then one ball joint per vehicle
(qpos 4, qvel 3: relative rotation and relative angular velocity in the
vehicle frame).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from cooptele import so3
from cooptele.struct import pytree_dataclass


@pytree_dataclass
class TeamState:
    """Object: p (3,) m world, R (3, 3) body->world, v (3,) m/s world, w (3,) rad/s body.
    Vehicles: R_v (n, 3, 3) body->world, w_v (n, 3) rad/s body."""

    p: jax.Array
    R: jax.Array
    v: jax.Array
    w: jax.Array
    R_v: jax.Array
    w_v: jax.Array


@pytree_dataclass
class ObjectAccel:
    """a (3,) m/s^2 world linear acceleration of the object CoM; alpha (3,) rad/s^2 body."""

    a: jax.Array
    alpha: jax.Array


def observe(qpos, qvel, neutral) -> TeamState:
    """TeamState from (nq,), (nv,) and the true vehicle mounting ``neutral`` (n, 3, 3)."""
    n = neutral.shape[0]
    r_o = so3.quat_to_mat(qpos[3:7])
    w_o = qvel[3:6]
    q_ball = qpos[7 : 7 + 4 * n].reshape(n, 4)
    w_ball = qvel[6 : 6 + 3 * n].reshape(n, 3)
    r_ball = so3.quat_to_mat(q_ball)
    r_v = jnp.einsum("ij,njk,nkl->nil", r_o, neutral, r_ball)
    w_v = jnp.einsum("nkj,nlk,l->nj", r_ball, neutral, w_o) + w_ball
    return TeamState(p=qpos[0:3], R=r_o, v=qvel[0:3], w=w_o, R_v=r_v, w_v=w_v)


def object_accel(qacc) -> ObjectAccel:
    return ObjectAccel(a=qacc[0:3], alpha=qacc[3:6])


def vehicle_accel_body(s: TeamState, acc: ObjectAccel, r):
    """Acceleration of points r (n, 3) fixed in the object, object frame, from (4):
    R^T a + alpha x r + w x (w x r)."""
    a_b = s.R.T @ acc.a
    return a_b + jnp.cross(acc.alpha, r) + jnp.cross(s.w, jnp.cross(s.w, r))
