"""Haptic feedback force on the master, eqs. (21)-(26).

    f_c = sat_F( w_m f_m + w_o f_o + w_e f_e )                                 (21)

with traced 0/1 weights ``w_*`` (so feedback on/off can be one ``vmap`` axis) and
``sat_F`` the device's norm limit.

* Centring, (22)-(23): ``f_m = -K_h sat(x_m, x_max) - B_h x'_m``, ``sat`` exactly (23).
* Obstacle repulsion from the basic risk field, (24)-(25). (24) as printed is
  discontinuous (its "otherwise" value ``k_o (1+v)/d_res`` equals 1, not ``f_o^max``,
  where the saturated branch starts) and its first two cases overlap for
  ``d_res <= 0``. We read it as

      f_o = f_max n_o                                  if d_res <= 0
      f_o = 0                                          if d_res > 0 and 1 + v <= 0
      f_o = f_max min(1, k_o (1+v)/d_res) n_o          otherwise,

  i.e. ``k_o (1+v)/d_res`` is the normalised risk (saturating at 1 exactly where the
  paper saturates, ``(1+v)/d_res >= 1/k_o``) scaled by the largest force the operator
  may feel. It reduces to the printed formula when ``f_max = 1 N`` and is continuous
  everywhere except across ``d_res = 0`` while receding faster than 1 m/s (only
  reachable from inside an obstacle).
* Tracking, (26): ``f_e = s (K_1 x~ + K_2 x~')``, ``x~ = x_d - x``. The paper's sign
  (``s = +1``) pushes the probe *along* the slave's lag, which under rate control
  raises the commanded velocity and the lag further (positive feedback). We default to
  ``s = -1``: the operator feels the lagging slave as a force resisting further
  command, like the position-error coupling of position-position teleoperation.

All forces are in the device frame (aligned with the world), N. Written for one sample.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from cooptele.master.device import clip_norm, safe_norm
from cooptele.struct import pytree_dataclass


@pytree_dataclass
class FeedbackParams:
    """Gains and switches of (21)-(26). Diagonal gain matrices are stored as (3,) vectors.

    Attributes:
      w_centring: ()  weight of ``f_m`` (0 = off, 1 = on).
      w_obstacle: ()  weight of ``f_o``.
      w_tracking: ()  weight of ``f_e``.
      k_h: (3,)  centring stiffness ``K_h``, N/m.
      b_h: (3,)  centring damping ``B_h``, N s/m.
      x_max: ()  saturation radius ``x_m^max`` of (23), m.
      k_o: ()  risk sensitivity ``k_o`` of (24), s: the risk ``k_o (1+v)/d_res`` is
        dimensionless with the "1" read as 1 m/s and ``d_res`` in m.
      f_o_max: ()  largest obstacle force to be felt ``f_o^max``, N.
      a_max: ()  maximum deceleration toward the obstacle ``a_max`` of (25), m/s^2.
      k_1: (3,)  tracking stiffness ``K_1``, N per m of slave error.
      k_2: (3,)  tracking damping ``K_2``, N per m/s of slave error rate.
      tracking_sign: ()  ``s`` of ``f_e = s (K_1 x~ + K_2 x~')``; -1 resists the lag
        (default), +1 is the paper's literal sign.
    """

    w_centring: jax.Array
    w_obstacle: jax.Array
    w_tracking: jax.Array
    k_h: jax.Array
    b_h: jax.Array
    x_max: jax.Array
    k_o: jax.Array
    f_o_max: jax.Array
    a_max: jax.Array
    k_1: jax.Array
    k_2: jax.Array
    tracking_sign: jax.Array


@pytree_dataclass
class FeedbackTerms:
    """The three terms of (21), their sum and the saturated command (all (3,), N).

    Attributes:
      f_m: (3,)  centring force (22), unweighted.
      f_o: (3,)  obstacle force (24), unweighted.
      f_e: (3,)  tracking force (26), unweighted.
      d_res: ()  reserve avoidance distance (25), m.
      f_sum: (3,)  ``w_m f_m + w_o f_o + w_e f_e``.
      f_c: (3,)  ``f_sum`` clipped by norm to the device limit.
    """

    f_m: jax.Array
    f_o: jax.Array
    f_e: jax.Array
    d_res: jax.Array
    f_sum: jax.Array
    f_c: jax.Array


def sat(x: jax.Array, x_max: jax.Array) -> jax.Array:
    """(23): ``x`` if ``|x| <= x_max`` else ``x_max x/|x|``. x: (3,), x_max: () (m)."""
    n = safe_norm(x)
    return jnp.where(n <= x_max, x, x * (x_max / jnp.maximum(n, x_max)))


def centring_force(params: FeedbackParams, x_m: jax.Array, v_m: jax.Array) -> jax.Array:
    """(22): ``f_m = -K_h sat(x_m, x_max) - B_h x'_m`` (3,), N."""
    return -params.k_h * sat(x_m, params.x_max) - params.b_h * v_m


def reserve_distance(d: jax.Array, v: jax.Array, a_max: jax.Array) -> jax.Array:
    """(25): ``d_res = d + v^2/(2 a_max)`` for v <= 0, ``d - v^2/(2 a_max)`` for v > 0.

    d: () clearance, m; v: () approach speed (positive toward the obstacle), m/s.
    Equal to ``d - v|v|/(2 a_max)``: continuous and C^1 in v.
    """
    return d - v * jnp.abs(v) / (2.0 * a_max)


def obstacle_force(
    params: FeedbackParams, d: jax.Array, n_o: jax.Array, v: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """(24) as read in the module docstring. Returns ``(f_o (3,) N, d_res () m)``.

    d: () signed clearance to the nearest obstacle, m; n_o: (3,) unit vector away from
    it; v: () velocity component toward it (positive approaching), m/s.
    Piecewise smooth; the gradient is finite everywhere (zero in the flat branches).
    """
    d_res = reserve_distance(d, v, params.a_max)
    inside = d_res <= 0.0
    approach = 1.0 + v
    safe_d = jnp.where(inside, 1.0, d_res)
    risk = params.k_o * jnp.maximum(approach, 0.0) / safe_d
    level = jnp.where(inside, 1.0, jnp.minimum(risk, 1.0))
    return params.f_o_max * level * n_o, d_res


def tracking_force(
    params: FeedbackParams,
    x_d: jax.Array,
    v_d: jax.Array,
    x: jax.Array,
    v: jax.Array,
) -> jax.Array:
    """(26): ``f_e = s (K_1 (x_d - x) + K_2 (x'_d - x'))`` (3,), N.

    x_d, v_d: (3,) slave position reference and its rate; x, v: (3,) slave (object CoM)
    position and velocity, world frame (m, m/s).
    """
    return params.tracking_sign * (params.k_1 * (x_d - x) + params.k_2 * (v_d - v))


def feedback_force(
    params: FeedbackParams,
    x_m: jax.Array,
    v_m: jax.Array,
    d: jax.Array,
    n_o: jax.Array,
    v_o: jax.Array,
    x_d: jax.Array,
    v_d: jax.Array,
    x: jax.Array,
    v: jax.Array,
    force_limit: jax.Array,
) -> FeedbackTerms:
    """(21): all feedback terms and ``f_c``, saturated by ``force_limit`` () N.

    Args:
      x_m, v_m: (3,) probe position (m) and velocity (m/s).
      d, n_o, v_o: clearance (), direction away from the obstacle (3,), approach speed ()
        -- as returned by :func:`cooptele.scenario.collision.clearance`.
      x_d, v_d: (3,) slave reference position and rate (world, m, m/s).
      x, v: (3,) slave position and velocity (world, m, m/s).
      force_limit: () device force limit, N.
    """
    f_m = centring_force(params, x_m, v_m)
    f_o, d_res = obstacle_force(params, d, n_o, v_o)
    f_e = tracking_force(params, x_d, v_d, x, v)
    f_sum = params.w_centring * f_m + params.w_obstacle * f_o + params.w_tracking * f_e
    return FeedbackTerms(
        f_m=f_m, f_o=f_o, f_e=f_e, d_res=d_res, f_sum=f_sum, f_c=clip_norm(f_sum, force_limit)
    )
