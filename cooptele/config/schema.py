"""Scenario schema: what a YAML file in ``configs/`` may say, with ranges.

Every number carries its unit in the field description. Loading refuses an
unknown key, a wrong type or a non-physical value before any compute (see
:mod:`cooptele.config.load`).
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, model_validator

from cooptele.allocation import SOLVERS
from cooptele.config.master_schema import (
    EnvironmentConfig,
    FeedbackConfig,
    MasterConfig,
    OperatorConfig,
)
from cooptele.config.plant_schema import ChannelConfig, PlantConfig
from cooptele.config.strict import Strict as _Strict
from cooptele.model import shapes
from cooptele.model.params import SENSOR_BUFFER

Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]




class ObjectConfig(_Strict):
    """The grasped object (the paper's barrel)."""

    shape: str = Field("cylinder", description="a registered shape (cooptele.model.shapes): cylinder, box, sphere, ...")
    size: tuple[float, ...] = Field(
        (0.12, 0.30),
        description="m; cylinder: (radius, height); box: (x, y, z) full lengths; sphere: (radius,)",
    )
    mass: float = Field(2.4, gt=0, le=1000, description="kg")
    inertia: Vec3 | None = Field(
        None, description="kg m^2, principal moments about the CoM; default: uniform solid"
    )

    @model_validator(mode="after")
    def _size(self):
        if self.shape not in shapes.SHAPES:
            raise ValueError(f"shape: unknown shape {self.shape!r}; known: {', '.join(sorted(shapes.SHAPES))}")
        shape = shapes.SHAPES[self.shape]
        if len(self.size) != shape.n_size:
            raise ValueError(f"size: a {self.shape} takes {shape.n_size} numbers {shape.size_doc}, got {len(self.size)}")
        if any(s <= 0 for s in self.size):
            raise ValueError("size: every dimension must be > 0")
        if self.inertia is not None:
            a, b, c = self.inertia
            if min(self.inertia) <= 0 or a + b < c or a + c < b or b + c < a:
                raise ValueError("inertia: principal moments must be > 0 and obey the triangle inequality")
        return self

    @property
    def characteristic_size(self) -> float:
        """m; the largest extent, the reference for contact uncertainty."""
        return float(shapes.SHAPES[self.shape].characteristic_size(self.size))


class VehicleConfig(_Strict):
    """One quadrotor (all n are identical)."""

    count: int = Field(3, ge=3, le=12, description="n; at least 3 for a rank-6 grasp")
    mass: float = Field(0.7, gt=0, le=100, description="kg, including the adhesive tool (paper Sec. IV)")
    inertia: Vec3 = Field((0.005, 0.005, 0.009), description="kg m^2, principal moments")
    arm_length: float = Field(0.17, gt=0, description="m, CoM to rotor axis ('+' layout)")
    rotor_radius: float = Field(0.06, gt=0, description="m, propeller disc radius")
    rotor_thrust: tuple[float, float] = Field(
        (0.1, 7.0), description="N, (min, max) thrust of one rotor"
    )
    yaw_moment_coefficient: float = Field(
        0.016, gt=0, description="m, rotor drag moment per unit thrust"
    )
    thrust: tuple[float, float] = Field(
        (2.0, 24.0), description="N, (f_p^min, f_p^max) of eq. (10), total thrust of one vehicle"
    )
    cone_half_angle_deg: float = Field(
        40.0, gt=0, lt=90, description="deg, gamma of eq. (9): spherical-joint swing limit"
    )

    @model_validator(mode="after")
    def _limits(self):
        lo, hi = self.rotor_thrust
        if not 0 <= lo < hi:
            raise ValueError("rotor_thrust: need 0 <= min < max")
        fmin, fmax = self.thrust
        if not 0 < fmin < fmax:
            raise ValueError("thrust: need 0 < f_min < f_max")
        if fmax > 4 * hi or fmin < 4 * lo:
            raise ValueError(
                f"thrust: (f_min, f_max) must lie within four rotors' range [{4 * lo:g}, {4 * hi:g}] N"
            )
        a, b, c = self.inertia
        if min(self.inertia) <= 0 or a + b < c or a + c < b or b + c < a:
            raise ValueError("inertia: principal moments must be > 0 and obey the triangle inequality")
        return self

    @property
    def gamma(self) -> float:
        return math.radians(self.cone_half_angle_deg)


class AdhesionConfig(_Strict):
    """Contact limits of eqs. (11)-(12) (one adhesive disc per tool)."""

    k_m: float = Field(120.0, gt=0, description="N, adhesion force k^m (suction cup pull-off)")
    mu_s: float = Field(0.6, gt=0, description="linear static friction coefficient")
    mu_t: float = Field(0.02, gt=0, description="m, rotational friction coefficient (torque per normal force)")
    disc_radius: float = Field(0.04, gt=0, description="m, adhesive disc radius r_d")
    fragility: float = Field(60.0, gt=0, description="N, f_m^n of eq. (11): max compression")


class ContactsConfig(_Strict):
    """Where the tools stick to the object, nominal and uncertain."""

    azimuths_deg: tuple[float, ...] | None = Field(
        None, description="deg, azimuth of each contact about the object z axis; default evenly spaced"
    )
    azimuth0_deg: float = Field(0.0, description="deg, azimuth of contact 0 when evenly spaced")
    heights: float | tuple[float, ...] = Field(
        0.0, description="m, height of each contact above the object CoM (object frame)"
    )
    tool_length: float = Field(0.25, gt=0, le=5.0, description="m, contact point to spherical joint, along the normal")
    offset_fraction: float = Field(
        0.10, ge=0, le=0.5, description="max contact offset as a fraction of the object size"
    )
    offsets: tuple[tuple[float, float], ...] | None = Field(
        None,
        description="m, explicit (tangential, vertical) offset of each true contact from its nominal one",
    )
    adhesion: AdhesionConfig = AdhesionConfig()


class GainsConfig(_Strict):
    """Controller gains (eqs. 8, 15, 20)."""

    kp: Vec6 = Field((9.0, 9.0, 9.0, 25.0, 25.0, 25.0), description="K_P of (8): 1/s^2, (x,y,z,roll,pitch,yaw)")
    kd: Vec6 = Field((6.0, 6.0, 6.0, 10.0, 10.0, 10.0), description="K_D of (8): 1/s")
    epsilon: float = Field(1.0, ge=0, description="epsilon of (15), weight of force variation")
    k_r: Vec3 = Field((3.0, 3.0, 1.0), description="K_R of (20): N m / rad")
    k_omega: Vec3 = Field((0.2, 0.2, 0.12), description="K_omega of (20): N m s / rad")

    @model_validator(mode="after")
    def _positive(self):
        for name in ("kp", "kd", "k_r", "k_omega"):
            if min(getattr(self, name)) <= 0:
                raise ValueError(f"{name}: every gain must be > 0")
        return self


class AllocationConfig(_Strict):
    solver: str = Field(
        "ipm", description="a registered allocator (cooptele.allocation.SOLVERS): closed_form: (15) "
        "under (14) only; ipm: the full program (16)"
    )

    @model_validator(mode="after")
    def _known(self):
        if self.solver not in SOLVERS:
            raise ValueError(f"solver: unknown allocator {self.solver!r}; known: {', '.join(sorted(SOLVERS))}")
        return self


class RatesConfig(_Strict):
    physics_dt: float = Field(0.001, gt=0, le=0.01, description="s, MuJoCo step (paper: 1 ms)")
    control_every: int = Field(10, ge=1, le=100, description="physics steps per control/allocation step (paper: 10 ms)")


class InitialConfig(_Strict):
    position: Vec3 = Field((0.0, 0.0, 0.0), description="m, object CoM in the world")
    yaw_deg: float = Field(0.0, description="deg")


class ReferenceConfig(_Strict):
    """Scripted object reference (until a haptic operator flies the mission)."""

    kind: Literal["detour", "hover"] = "detour"
    waypoints: tuple[Vec3, ...] = Field(
        ((0.0, 0.0, 0.0), (0.6, -4.0, 0.0), (-4.2, -4.0, 0.0), (-7.0, 0.0, 0.0)),
        description="m, polyline corners of the detour around the box obstacle",
    )
    corner_radius: float = Field(1.0, gt=0, description="m, rounding of polyline corners")
    duration: float = Field(30.0, gt=0, description="s, minimum-jerk travel time along the path")


class FlightConfig(_Strict):
    duration: float = Field(32.0, gt=0, le=600, description="s, simulated time")
    divergence_error: float = Field(
        3.0, gt=0, description="m, position error beyond which a sample is flagged diverged"
    )


class ScenarioConfig(_Strict):
    """A whole scenario: one YAML file of ``configs/``."""

    name: str = "scenario"
    precision: Literal["float32", "float64"] = "float64"
    object: ObjectConfig = ObjectConfig()
    vehicles: VehicleConfig = VehicleConfig()
    contacts: ContactsConfig = ContactsConfig()
    gains: GainsConfig = GainsConfig()
    allocation: AllocationConfig = AllocationConfig()
    rates: RatesConfig = RatesConfig()
    initial: InitialConfig = InitialConfig()
    reference: ReferenceConfig = ReferenceConfig()
    flight: FlightConfig = FlightConfig()
    # The teleoperated mission: haptic device, feedback, obstacles, operators.
    master: MasterConfig = MasterConfig()
    feedback: FeedbackConfig = FeedbackConfig()
    environment: EnvironmentConfig = EnvironmentConfig()
    operator: OperatorConfig = OperatorConfig()
    # Effects between the controllers and the physics, and the master-slave link.
    plant: PlantConfig = PlantConfig()
    channel: ChannelConfig = ChannelConfig()

    @model_validator(mode="after")
    def _sensor_latency(self):
        t_c = self.rates.physics_dt * self.rates.control_every
        lat = self.plant.sensing.value("latency")
        if round(lat / t_c) > SENSOR_BUFFER - 1:
            raise ValueError(f"plant.sensing.latency: {lat:g} s is {round(lat / t_c)} control periods; "
                             f"at most {SENSOR_BUFFER - 1}")
        return self

    @model_validator(mode="after")
    def _explicit_joint_damping(self):
        # The joints' viscous damping is integrated explicitly (eulerdamp off, docs/modeling.md):
        # keep dt * damping / inertia, the fraction of a joint's spin it removes per tick, small.
        j = self.plant.joints
        limit = 0.1 * min(self.vehicles.inertia) / self.rates.physics_dt
        if j.enabled and j.damping > limit:
            raise ValueError(f"plant.joints.damping: {j.damping:g} N m s/rad, at most 0.1 x the smallest vehicle "
                             f"inertia / rates.physics_dt = {limit:g} (explicit damping)")
        return self

    @model_validator(mode="after")
    def _per_contact_lengths(self):
        n = self.vehicles.count
        c = self.contacts
        if c.azimuths_deg is not None and len(c.azimuths_deg) != n:
            raise ValueError(f"contacts.azimuths_deg: need {n} values (vehicles.count), got {len(c.azimuths_deg)}")
        if isinstance(c.heights, tuple) and len(c.heights) != n:
            raise ValueError(f"contacts.heights: need {n} values (vehicles.count), got {len(c.heights)}")
        if c.offsets is not None and len(c.offsets) != n:
            raise ValueError(f"contacts.offsets: need {n} pairs (vehicles.count), got {len(c.offsets)}; "
                             "set contacts.offsets=null for the nominal contacts")
        return self
