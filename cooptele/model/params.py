"""Traced parameters of one flight, built from a validated config.

Every number a user may sweep or tune is a jax leaf here (gains, epsilon,
masses, limits); sizes and choices are static. The controllers see only
``nominal`` (the planned grasp); the plant's true grasp comes from a
sample's contact offsets (:mod:`cooptele.sim.loop`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from cooptele.model import geometry, mjcf
from cooptele.model.geometry import Grasp
from cooptele.struct import pytree_dataclass, static_field

GRAVITY = 9.81  # m/s^2, MuJoCo's default, along -w_3
# Static ring-buffer lengths of the plant's delays (fixed, so that a delay is a sweep axis).
ACTUATOR_BUFFER = 16  # physics ticks: control-to-ESC delays up to 15 ms at 1 kHz
SENSOR_BUFFER = 8  # control periods: measurement latencies up to 7 periods
CHANNEL_BUFFER = 128  # physics ticks: channel delay plus jitter up to 127 ms at 1 kHz


@pytree_dataclass
class Gains:
    """kp, kd: (6,) of (8), world xyz then body roll-pitch-yaw; epsilon of (15);
    k_r, k_omega: (3,) of (20)."""

    kp: jax.Array
    kd: jax.Array
    epsilon: jax.Array
    k_r: jax.Array
    k_omega: jax.Array


@pytree_dataclass
class VehicleParams:
    """mass kg; inertia (3,) kg m^2; mixer (4, 4) with [lambda, u] = mixer @ T;
    rotor_min/max N per rotor; f_min/f_max N of (10); cos_gamma of (9)."""

    mass: jax.Array
    inertia: jax.Array
    mixer: jax.Array
    mixer_inv: jax.Array
    rotor_min: jax.Array
    rotor_max: jax.Array
    f_min: jax.Array
    f_max: jax.Array
    cos_gamma: jax.Array


@pytree_dataclass
class ContactLimits:
    """Limits of (11)-(12): k_m N, mu_s, mu_t m, r_d m, fragility N."""

    k_m: jax.Array
    mu_s: jax.Array
    mu_t: jax.Array
    r_d: jax.Array
    fragility: jax.Array


@pytree_dataclass
class TeamModel:
    """What the object pose controller (8) and the allocation know: the nominal
    rigid team (object plus vehicles as point masses at their joints, whose
    rotations are decoupled by the spherical joints), object frame.

    Attributes:
      mass: kg, m_o + sum m_i.
      com: (3,) m, team CoM relative to the object CoM.
      inertia: (3, 3) kg m^2 about the object CoM.
      grasp: nominal Grasp.
      G: (6, 3n) grasp matrix (3); G_pinv: (3n, 6) its Moore-Penrose inverse.
      null: (3n, 3n - 6) orthonormal basis of G's null space (the internal forces).
    """

    mass: jax.Array
    com: jax.Array
    inertia: jax.Array
    grasp: Grasp
    G: jax.Array
    G_pinv: jax.Array
    null: jax.Array


@pytree_dataclass
class PlantParams:
    """The plant's effects (:mod:`cooptele.sim.plant`), traced; ``on_*`` are 0/1 switches.

    Attributes:
      on_actuators, tau, rate_limit, kf_std, delay_ticks: rotor lag s, slew N/s, std of the
        per-rotor thrust coefficient (fraction), control-to-ESC delay (physics ticks, a whole number).
      on_sensing, pos_noise m, att_noise rad, latency (control periods, a whole number), filter_alpha,
        filter_beta (2,): alpha-beta filter gains of position and attitude, veh_att_noise rad,
        gyro_noise rad/s.
      on_mismatch, mass_std, inertia_std (fractions), com_std m.
      on_joints, joint_damping N m s/rad, joint_friction N m, friction_speed rad/s.
      on_channel, channel_delay, channel_jitter (ticks, whole numbers), channel_loss.
    """

    on_actuators: jax.Array
    tau: jax.Array
    rate_limit: jax.Array
    kf_std: jax.Array
    delay_ticks: jax.Array
    on_sensing: jax.Array
    pos_noise: jax.Array
    att_noise: jax.Array
    latency: jax.Array
    filter_alpha: jax.Array
    filter_beta: jax.Array
    veh_att_noise: jax.Array
    gyro_noise: jax.Array
    on_mismatch: jax.Array
    mass_std: jax.Array
    inertia_std: jax.Array
    com_std: jax.Array
    on_joints: jax.Array
    joint_damping: jax.Array
    joint_friction: jax.Array
    friction_speed: jax.Array
    on_channel: jax.Array
    channel_delay: jax.Array
    channel_jitter: jax.Array
    channel_loss: jax.Array


def alpha_beta_gains(sigma_a: float, sigma_z: float, t: float) -> tuple[float, float]:
    """Steady-state gains of the alpha-beta (kinematic Kalman) filter for white acceleration
    of std ``sigma_a`` and measurement noise ``sigma_z`` at period ``t`` (Kalata's tracking
    index lambda = sigma_a t^2 / sigma_z). Without noise the filter passes the measurement."""
    if sigma_z <= 0:
        return 1.0, 1.0
    lam = sigma_a * t * t / sigma_z
    r = np.sqrt(lam * lam + 8 * lam)
    alpha = -(lam * lam + 8 * lam - (lam + 4) * r) / 8
    beta = (lam * lam + 4 * lam - lam * r) / 4
    return float(alpha), float(beta)


def plant_params(cfg, dtype) -> PlantParams:
    a = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    i = lambda x: jnp.asarray(float(x), dtype)  # a whole number; float so params stay differentiable  # noqa: E731
    p, ch = cfg.plant, cfg.channel
    ac, se, mm, jo = p.actuators, p.sensing, p.mismatch, p.joints
    dt = cfg.rates.physics_dt
    t_c = dt * cfg.rates.control_every
    pos_n, att_n = se.value("position_noise"), np.radians(se.value("attitude_noise_deg"))
    g_p = alpha_beta_gains(se.max_acceleration, pos_n, t_c)
    g_r = alpha_beta_gains(se.max_acceleration, att_n, t_c)
    return PlantParams(
        on_actuators=a(float(ac.enabled)), tau=a(ac.time_constant), rate_limit=a(ac.rate_limit),
        kf_std=a(ac.thrust_coefficient_std), delay_ticks=i(round(ac.delay / dt)),
        on_sensing=a(float(se.enabled)), pos_noise=a(pos_n), att_noise=a(att_n),
        latency=i(round(se.value("latency") / t_c)), filter_alpha=a([g_p[0], g_r[0]]), filter_beta=a([g_p[1], g_r[1]]),
        veh_att_noise=a(np.radians(se.vehicle_attitude_noise_deg)), gyro_noise=a(se.gyro_noise),
        on_mismatch=a(float(mm.enabled)), mass_std=a(mm.mass_std), inertia_std=a(mm.inertia_std),
        com_std=a(mm.com_offset_std),
        on_joints=a(float(jo.enabled)), joint_damping=a(jo.damping), joint_friction=a(jo.friction),
        friction_speed=a(jo.friction_speed),
        on_channel=a(float(ch.enabled)), channel_delay=i(round(ch.delay / dt)), channel_jitter=i(round(ch.jitter / dt)),
        channel_loss=a(ch.loss),
    )  # fmt: skip


@pytree_dataclass
class FlightParams:
    """All traced parameters of a flight plus its static sizes."""

    gains: Gains
    vehicle: VehicleParams
    limits: ContactLimits
    nominal: TeamModel
    object_mass: jax.Array
    object_inertia: jax.Array  # (3,) principal, object frame
    divergence_error: jax.Array
    plant: PlantParams
    n: int = static_field()
    dt: float = static_field()
    control_every: int = static_field()
    solver: str = static_field()
    shape: str = static_field()
    object_size: tuple = static_field()
    tool_length: float = static_field()


def team_model(m_o, j_o_diag, m_v, grasp: Grasp) -> TeamModel:
    r = grasp.r
    n = r.shape[0]
    mass = m_o + n * m_v
    com = m_v * jnp.sum(r, 0) / mass
    eye = jnp.eye(3, dtype=r.dtype)
    j = jnp.diag(j_o_diag) + m_v * jnp.sum(
        jnp.einsum("ni,ni->n", r, r)[:, None, None] * eye - jnp.einsum("ni,nj->nij", r, r), 0
    )
    g = geometry.grasp_matrix(r)
    g_pinv = g.T @ jnp.linalg.inv(g @ g.T)
    null = jnp.linalg.svd(g, full_matrices=True)[2][6:].T  # once per sample, outside the loop
    return TeamModel(mass=mass, com=com, inertia=j, grasp=grasp, G=g, G_pinv=g_pinv, null=null)


def flight_params(cfg, dtype=None) -> FlightParams:
    """Traced parameters for a validated ScenarioConfig."""
    dtype = dtype or (jnp.float64 if cfg.precision == "float64" else jnp.float32)
    a = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    v, c, g = cfg.vehicles, cfg.contacts.adhesion, cfg.gains
    mixer = mjcf.mixer_matrix(v.arm_length, v.yaw_moment_coefficient)
    nominal = jax.tree.map(a, geometry.grasp_from_config(cfg, offsets=np.zeros((v.count, 2))))
    j_o = a(mjcf.object_inertia(cfg))
    return FlightParams(
        gains=Gains(kp=a(g.kp), kd=a(g.kd), epsilon=a(g.epsilon), k_r=a(g.k_r), k_omega=a(g.k_omega)),
        vehicle=VehicleParams(
            mass=a(v.mass), inertia=a(v.inertia), mixer=a(mixer), mixer_inv=a(np.linalg.inv(mixer)),
            rotor_min=a(v.rotor_thrust[0]), rotor_max=a(v.rotor_thrust[1]),
            f_min=a(v.thrust[0]), f_max=a(v.thrust[1]), cos_gamma=a(np.cos(v.gamma)),
        ),
        limits=ContactLimits(k_m=a(c.k_m), mu_s=a(c.mu_s), mu_t=a(c.mu_t), r_d=a(c.disc_radius), fragility=a(c.fragility)),
        nominal=team_model(a(cfg.object.mass), j_o, a(v.mass), nominal),
        object_mass=a(cfg.object.mass),
        object_inertia=j_o,
        divergence_error=a(cfg.flight.divergence_error),
        plant=plant_params(cfg, dtype),
        n=v.count,
        dt=float(cfg.rates.physics_dt),
        control_every=int(cfg.rates.control_every),
        solver=cfg.allocation.solver,
        shape=cfg.object.shape,
        object_size=tuple(float(s) for s in cfg.object.size),
        tool_length=float(cfg.contacts.tool_length),
    )
