"""Attitude-and-thrust controller (17)-(20) and the rotor mixer of one vehicle.

The desired thrust direction is the allocated force's; yaw follows the
object's (the desired b_1 is the object's heading projected orthogonally to
b_3d). omega_d = 0: the allocated force changes slowly against the attitude
loop, and a finite-difference omega_d at the 10 ms rate would amplify noise.
"""

from __future__ import annotations

import jax.numpy as jnp

from cooptele import so3
from cooptele.model.params import Gains, VehicleParams


def desired_attitude(f_w, yaw):
    """R_d of (17): b_3d = f/|f|, heading yaw (rad). f_w (3,) world."""
    b3 = f_w / so3.safe_norm(f_w)
    b1c = jnp.stack([jnp.cos(yaw), jnp.sin(yaw), jnp.zeros_like(yaw)])
    b2 = jnp.cross(b3, b1c)
    b2 = b2 / so3.safe_norm(b2)
    b1 = jnp.cross(b2, b3)
    return jnp.stack([b1, b2, b3], axis=-1)


def attitude_thrust(gains: Gains, vehicle: VehicleParams, f_w, r_v, w_v, yaw):
    """(lambda_d N, u (3,) N m body, R_d) for allocated force f_w (3,) world,
    vehicle attitude r_v (3, 3) and body rate w_v (3,)."""
    lam = jnp.maximum(f_w @ r_v[:, 2], 0.0)  # (17): thrust along the current body z
    r_d = desired_attitude(f_w, yaw)
    e_r = so3.attitude_error(r_v, r_d)  # (18)
    e_w = w_v  # (19) with omega_d = 0
    j = vehicle.inertia
    u = -gains.k_r * e_r - gains.k_omega * e_w + jnp.cross(w_v, j * w_v)  # (20)
    return lam, u, r_d


def mix(vehicle: VehicleParams, lam, u):
    """Rotor thrusts T (4,) N for [lambda, u], clipped to the rotor limits;
    also the number of clipped rotors (int)."""
    t = vehicle.mixer_inv @ jnp.concatenate([lam[None], u])
    t_clip = jnp.clip(t, vehicle.rotor_min, vehicle.rotor_max)
    return t_clip, jnp.sum((t < vehicle.rotor_min) | (t > vehicle.rotor_max))
