"""Schema of the master side: device (7), feedback (21)-(26), environment, operators.

Included by the scenario schema under ``master:``, ``feedback:``, ``environment:`` and
``operator:``. Every number carries its unit; each model's ``to_params()`` returns the
JAX pytree its module consumes.
"""

from __future__ import annotations

import math
from typing import Literal

import jax.numpy as jnp
from pydantic import Field, model_validator

from cooptele.config.strict import Strict as _Strict
from cooptele.master.device import DeviceParams
from cooptele.master.feedback import FeedbackParams
from cooptele.master.operator import (
    ROUTES,
    SUBJECT_FIELDS,
    OperatorPopulation,
    ParamDist,
    route_templates,
)
from cooptele.scenario.collision import Environment

Vec3 = tuple[float, float, float]




def _f(x) -> jnp.ndarray:
    return jnp.asarray(x, dtype=float)


# --------------------------------------------------------------------------- master:


class MasterConfig(_Strict):
    """The haptic device of eq. (7): a Force Dimension omega.3 (3 actuated DoF)."""

    model: Literal["omega.3"] = Field("omega.3", description="device class the defaults describe")
    mass: float = Field(0.2, gt=0, le=5, description="kg, effective moving mass at the handle (estimate)")
    hand_mass: float = Field(
        0.3, ge=0, le=5, description="kg, effective mass of the hand and arm holding the probe (adds to mass)")
    damping: float = Field(0.5, ge=0, le=50, description="N s/m, viscous damping (stands in for C_m)")
    coulomb: float = Field(0.05, ge=0, le=2, description="N, Coulomb friction (tanh-smoothed)")
    coulomb_vel: float = Field(1e-3, gt=0, le=0.1, description="m/s, friction smoothing speed")
    workspace_radius: float = Field(0.080, gt=0, le=0.5, description="m, cylinder radius (datasheet: 160 mm)")
    workspace_half_height: float = Field(
        0.055, gt=0, le=0.5, description="m, cylinder half height (datasheet: 110 mm)"
    )
    wall_stiffness: float = Field(
        14.5e3, gt=0, le=2e5, description="N/m, workspace walls (datasheet closed-loop stiffness 14.5 N/mm)"
    )
    wall_damping: float = Field(60.0, ge=0, le=500, description="N s/m, wall damping along the normal")
    wall_smoothing: float = Field(5e-4, gt=0, le=0.01, description="m, C^1 onset depth of the walls")
    force_limit: float = Field(12.0, gt=0, le=100, description="N, continuous force limit (datasheet: 12 N)")
    velocity_scale: float = Field(
        10.0, gt=0, le=100, description="1/s, rate-control gain k_scale: v_d = k_scale x_m"
    )

    @model_validator(mode="after")
    def _stable(self):
        # Semi-implicit Euler at the 1 kHz haptic rate: keep the wall mode well resolved.
        w_dt = math.sqrt(self.wall_stiffness / self.mass) * 1e-3
        if w_dt > 1.0:
            raise ValueError(
                f"wall_stiffness/mass: sqrt(k/m) dt = {w_dt:.2f} > 1 at 1 kHz; the walls would ring"
            )
        if self.wall_damping * 1e-3 / self.mass > 1.0:
            raise ValueError("wall_damping: b dt / m > 1 at 1 kHz (explicit damping unstable)")
        return self

    def to_params(self) -> DeviceParams:
        d = self.model_dump(exclude={"model"})
        return DeviceParams(**{k: _f(v) for k, v in d.items()})


# --------------------------------------------------------------------------- feedback:


class CentringConfig(_Strict):
    """f_m of (22)-(23)."""

    enabled: bool = True
    k_h: Vec3 = Field((60.0, 60.0, 60.0), description="N/m, diagonal of K_h")
    b_h: Vec3 = Field((2.0, 2.0, 2.0), description="N s/m, diagonal of B_h")
    x_max: float = Field(0.04, gt=0, le=0.2, description="m, x_m^max of (23)")

    @model_validator(mode="after")
    def _positive(self):
        if min(self.k_h) <= 0 or min(self.b_h) <= 0:
            raise ValueError("k_h, b_h: (22) needs positive diagonal gains")
        return self


class ObstacleConfig(_Strict):
    """f_o of (24)-(25) (basic risk field)."""

    enabled: bool = True
    k_o: float = Field(0.1, gt=0, le=10, description="s, risk sensitivity k_o (risk = k_o (1+v)/d_res)")
    f_max: float = Field(4.0, gt=0, le=50, description="N, f_o^max, largest obstacle force felt")
    a_max: float = Field(1.0, gt=0, le=50, description="m/s^2, a_max of (25), team deceleration")


class TrackingConfig(_Strict):
    """f_e of (26)."""

    enabled: bool = True
    k_1: Vec3 = Field((6.0, 6.0, 6.0), description="N/m, diagonal of K_1 (N per m of slave error)")
    k_2: Vec3 = Field((1.0, 1.0, 1.0), description="N s/m, diagonal of K_2")
    sign: Literal["resist", "paper"] = Field(
        "resist",
        description="resist: f_e = -(K_1 x~ + K_2 x~') opposes the lag; paper: (26) as printed",
    )

    @model_validator(mode="after")
    def _positive(self):
        if min(self.k_1) < 0 or min(self.k_2) < 0:
            raise ValueError("k_1, k_2: (26) needs non-negative diagonal gains")
        return self


class FeedbackConfig(_Strict):
    """f_c = f_m + f_o + f_e of (21), each switchable (traced 0/1 weights)."""

    centring: CentringConfig = CentringConfig()
    obstacle: ObstacleConfig = ObstacleConfig()
    tracking: TrackingConfig = TrackingConfig()

    def to_params(self) -> FeedbackParams:
        c, o, t = self.centring, self.obstacle, self.tracking
        return FeedbackParams(
            w_centring=_f(float(c.enabled)),
            w_obstacle=_f(float(o.enabled)),
            w_tracking=_f(float(t.enabled)),
            k_h=_f(c.k_h),
            b_h=_f(c.b_h),
            x_max=_f(c.x_max),
            k_o=_f(o.k_o),
            f_o_max=_f(o.f_max),
            a_max=_f(o.a_max),
            k_1=_f(t.k_1),
            k_2=_f(t.k_2),
            tracking_sign=_f(-1.0 if t.sign == "resist" else 1.0),
        )


# --------------------------------------------------------------------------- environment:


class BoxConfig(_Strict):
    """An axis-aligned box obstacle."""

    center: Vec3 = Field((-2.1, 0.0, 0.5), description="m, world (the mission's box: docs/modeling.md, "
                         "'The mission's geometry')")
    size: Vec3 = Field((3.0, 6.0, 3.0), description="m, full lengths along x, y, z")

    @model_validator(mode="after")
    def _size(self):
        if min(self.size) <= 0:
            raise ValueError("size: every length must be > 0")
        return self

    def contains(self, p: Vec3) -> bool:
        return all(abs(p[i] - self.center[i]) <= 0.5 * self.size[i] for i in range(3))


class EnvironmentConfig(_Strict):
    """Obstacles, mission target and the operator's camera (Sec. IV)."""

    ground_z: float = Field(-1.0, description="m, ground plane height (1 m below the start)")
    boxes: tuple[BoxConfig, ...] = Field((BoxConfig(),), min_length=1, description="box obstacles")
    start: Vec3 = Field((0.0, 0.0, 0.0), description="m, initial object CoM (keep = initial.position)")
    target: Vec3 = Field((-7.0, 0.0, 0.0), description="m, mission target of the object CoM")
    completion_radius: float = Field(0.12, gt=0, le=2, description="m, mission complete inside it")
    camera: Vec3 = Field((1.0, -9.0, 2.0), description="m, the single fixed camera")
    clearance_temperature: float = Field(
        0.05, gt=0, le=1, description="m, soft-min temperature of the smooth clearance"
    )
    start_clearance: float = Field(
        0.02, ge=0, le=1, description="m, a team part closer than this to an obstacle at t = 0 is an invalid start"
    )

    @model_validator(mode="after")
    def _geometry(self):
        for name in ("start", "target", "camera"):
            p = getattr(self, name)
            if p[2] <= self.ground_z:
                raise ValueError(f"{name}: must be above the ground (z > {self.ground_z})")
            if any(b.contains(p) for b in self.boxes):
                raise ValueError(f"{name}: lies inside a box obstacle")
        return self

    def to_params(self, start: Vec3 | None = None) -> Environment:
        """``start`` overrides the start (e.g. with the scenario's ``initial.position``)."""
        return Environment(
            ground_z=_f(self.ground_z),
            box_center=_f([b.center for b in self.boxes]),
            box_half=_f([[0.5 * s for s in b.size] for b in self.boxes]),
            target=_f(self.target),
            start=_f(self.start if start is None else start),
            completion_radius=_f(self.completion_radius),
            camera=_f(self.camera),
            temperature=_f(self.clearance_temperature),
            start_clearance=_f(self.start_clearance),
        )


# --------------------------------------------------------------------------- operator:


class Dist(_Strict):
    """A population spread: truncated normal N(mean, std^2) on [low, high]."""

    mean: float
    std: float = Field(ge=0)
    low: float
    high: float

    @model_validator(mode="after")
    def _order(self):
        if not self.low <= self.mean <= self.high:
            raise ValueError(f"need low <= mean <= high, got {self.low}, {self.mean}, {self.high}")
        return self

    def to_params(self, scale: float = 1.0) -> ParamDist:
        return ParamDist(
            mean=_f(self.mean * scale),
            std=_f(self.std * scale),
            low=_f(self.low * scale),
            high=_f(self.high * scale),
        )


def _d(mean, std, low, high, what):
    return Field(Dist(mean=mean, std=std, low=low, high=high), description=what)


class RouteConfig(_Strict):
    """Probabilities of the three ways around the box (normalised on use)."""

    over: float = Field(0.25, ge=0)
    left: float = Field(0.15, ge=0, description="+y side (hidden behind the box from the camera)")
    right: float = Field(0.60, ge=0, description="-y side (camera side)")

    @model_validator(mode="after")
    def _some(self):
        if self.over + self.left + self.right <= 0:
            raise ValueError("routes: at least one probability must be > 0")
        return self


class OperatorConfig(_Strict):
    """Population of surrogate operators; each subject is drawn by ``sample_subject``."""

    delay_ms: Dist = _d(200.0, 40.0, 120.0, 350.0, "ms, visuomotor reaction delay")
    k_arm: Dist = _d(250.0, 60.0, 100.0, 500.0, "N/m, grip/arm stiffness on the probe")
    b_arm: Dist = _d(8.0, 2.0, 3.0, 15.0, "N s/m, grip/arm damping")
    tau_muscle: Dist = _d(0.06, 0.015, 0.03, 0.12, "s, neuromuscular lag")
    motor_noise: Dist = _d(0.3, 0.1, 0.0, 0.8, "N, std of the OU motor-noise force per axis")
    motor_tau: Dist = _d(0.1, 0.03, 0.03, 0.3, "s, motor-noise correlation time")
    percept_noise: Dist = _d(0.01, 0.004, 0.0, 0.025, "m/m, lateral perception error per m of range")
    depth_factor: Dist = _d(3.0, 0.5, 1.0, 5.0, "depth / lateral perception error ratio")
    percept_tau: Dist = _d(1.5, 0.4, 0.5, 3.0, "s, perception-error correlation time")
    tau_pos: Dist = _d(0.1, 0.02, 0.05, 0.2, "s, visual tracker position time constant")
    tau_vel: Dist = _d(0.4, 0.1, 0.15, 0.8, "s, visual tracker velocity time constant")
    memory_tau: Dist = _d(0.5, 0.15, 0.1, 2.0, "s, hidden: last-seen -> felt-command velocity estimate")
    hidden_drift: Dist = _d(0.05, 0.02, 0.0, 0.15, "m/sqrt(s), drift of the position estimate while hidden")
    cruise_speed: Dist = _d(0.6, 0.1, 0.3, 0.9, "m/s, wanted team speed")
    lookahead: Dist = _d(0.6, 0.15, 0.3, 1.2, "m, pursuit look-ahead")
    slow_radius: Dist = _d(0.8, 0.2, 0.4, 1.5, "m, slow-down distance before the target")
    min_speed: Dist = _d(0.05, 0.015, 0.02, 0.1, "m/s, final-approach speed floor")
    gain_belief: Dist = _d(10.0, 1.5, 6.0, 15.0, "1/s, believed rate gain (device default 10)")
    speed_gain: Dist = _d(1.0, 0.3, 0.2, 2.0, "1/s, visual speed-correction integral gain")
    speed_leak: Dist = _d(3.0, 1.0, 1.0, 8.0, "s, leak of that integral")
    reach: Dist = _d(0.075, 0.005, 0.06, 0.08, "m, probe displacement where the aimed-for one saturates "
                     "(smoothly; the device's travel)")
    spring_k: Dist = _d(55.0, 10.0, 0.0, 90.0, "N/m, internal model of the centring stiffness K_h (feed-forward; "
                        "0: none)")
    spring_reach: Dist = _d(0.04, 0.008, 0.01, 0.08, "m, where that model saturates (x_max of (23): 0.04)")
    force_slow: Dist = _d(3.0, 1.0, 1.0, 6.0, "N, unexpected felt force that halves the wanted speed")
    margin: Dist = _d(0.9, 0.25, 0.45, 1.6, "m, CoM clearance kept from the box at route corners")
    routes: RouteConfig = RouteConfig()
    buffer_len: int = Field(
        512, ge=2, le=4096, description="ticks, delay ring buffer (max delay = buffer_len - 1 ticks)"
    )

    @model_validator(mode="after")
    def _buffer(self):
        # At the 1 kHz haptic tick one slot is 1 ms.
        if self.delay_ms.high > self.buffer_len - 1:
            raise ValueError(
                f"delay_ms.high = {self.delay_ms.high} ms exceeds the buffer ({self.buffer_len - 1} ticks at 1 kHz)"
            )
        for name in SUBJECT_FIELDS:
            if name in ("delay", "motor_noise", "percept_noise", "hidden_drift", "spring_k"):
                continue
            if getattr(self, name).low <= 0:
                raise ValueError(f"{name}.low: must be > 0")
        return self

    def to_params(self, env: Environment) -> OperatorPopulation:
        """Population pytree; routes are built around ``env``'s boxes (from ``env.start``)."""
        dists = {
            n: (self.delay_ms.to_params(1e-3) if n == "delay" else getattr(self, n).to_params())
            for n in SUBJECT_FIELDS
        }
        probs = jnp.asarray([getattr(self.routes, r) for r in ROUTES], dtype=float)
        base, off = route_templates(env)
        return OperatorPopulation(
            dists=dists,
            margin=self.margin.to_params(),
            route_logits=jnp.log(probs / jnp.sum(probs)),
            route_base=base,
            route_offset=off,
            buffer_len=self.buffer_len,
        )
