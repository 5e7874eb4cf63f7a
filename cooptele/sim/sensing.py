"""What the controllers read: a motion-capture (or onboard) estimate of the object, the
vehicles' IMU attitude and rates, all from the sample's PRNG key.

Once per control period: the true object pose is measured with white noise (position per
axis, attitude as a random rotation vector), delayed by the measurement latency (a ring
buffer of :mod:`cooptele.sim.delay`), and fed to an alpha-beta filter on R^3 x SO(3) that
estimates the pose and both velocities; the vehicles' attitude and angular velocity come
from their onboard estimator with white noise and no latency (they run at kHz rates on
board). With the sensing switch off the controllers read the true state.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from cooptele import so3
from cooptele.model.params import PlantParams
from cooptele.model.state import TeamState
from cooptele.sim import delay
from cooptele.struct import pytree_dataclass


@pytree_dataclass
class SensorState:
    """The latency line of object-pose measurements and the filter's estimate.

    Attributes:
      line_p: Line of (3,) measured positions; line_R: Line of (3, 3) measured attitudes.
      p, v: (3,) estimated position m and velocity m/s, world.
      R: (3, 3) estimated attitude; w: (3,) estimated angular velocity, body, rad/s.
    """

    line_p: delay.Line
    line_R: delay.Line
    p: jax.Array
    v: jax.Array
    R: jax.Array
    w: jax.Array


def init(s: TeamState, slots: int) -> SensorState:
    """The estimator at rest on the true initial pose (the team is sensed before take-off)."""
    return SensorState(line_p=delay.line_init(s.p, slots), line_R=delay.line_init(s.R, slots), p=s.p,
                       v=jnp.zeros_like(s.v), R=s.R, w=jnp.zeros_like(s.w))  # fmt: skip


def measure(pp: PlantParams, st: SensorState, s: TeamState, k, key, t_c: float):
    """Period k's reading: (SensorState', TeamState the controllers see)."""
    kp, kr, kv, kg = jax.random.split(key, 4)
    dtype = s.p.dtype
    n = s.R_v.shape[0]
    p_m = s.p + pp.pos_noise * jax.random.normal(kp, (3,), dtype)
    r_m = s.R @ so3.exp(pp.att_noise * jax.random.normal(kr, (3,), dtype))
    line_p = delay.line_push(st.line_p, p_m, k)
    line_r = delay.line_push(st.line_R, r_m, k)
    lat = pp.latency.astype(jnp.int32)
    z_p = delay.line_read(line_p, k, lat)
    z_r = delay.line_read(line_r, k, lat)
    # alpha-beta filter: predict over one period, correct with the (delayed) measurement
    a, b = pp.filter_alpha, pp.filter_beta
    p_pred = st.p + t_c * st.v
    e_p = z_p - p_pred
    p_hat = p_pred + a[0] * e_p
    v_hat = st.v + (b[0] / t_c) * e_p
    r_pred = st.R @ so3.exp(t_c * st.w)
    e_r = so3.log(r_pred.T @ z_r)  # body frame
    r_hat = r_pred @ so3.exp(a[1] * e_r)
    w_hat = st.w + (b[1] / t_c) * e_r
    rv_m = jnp.einsum("nij,njk->nik", s.R_v,
                      jax.vmap(so3.exp)(pp.veh_att_noise * jax.random.normal(kv, (n, 3), dtype)))
    wv_m = s.w_v + pp.gyro_noise * jax.random.normal(kg, (n, 3), dtype)
    new = SensorState(line_p=line_p, line_R=line_r, p=p_hat, v=v_hat, R=r_hat, w=w_hat)
    est = TeamState(p=p_hat, R=r_hat, v=v_hat, w=w_hat, R_v=rv_m, w_v=wv_m)
    on = pp.on_sensing > 0.5
    seen = jax.tree.map(lambda e, t: jnp.where(on, e, t), est, s)
    return new, seen
