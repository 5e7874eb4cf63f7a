"""Schema of the plant's effects (``plant:``) and of the master-slave channel (``channel:``).

Every effect has ``enabled`` (a traced 0/1 switch: one compiled program flies an effect
on and off, so an ablation is one sweep) and realistic defaults; the values and their
sources are in docs/modeling.md ("The plant").
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from cooptele.config.strict import Strict as _Strict
from cooptele.model.params import ACTUATOR_BUFFER, CHANNEL_BUFFER


class ActuatorConfig(_Strict):
    """Rotors: first-order thrust lag, slew-rate limit, per-rotor thrust-coefficient error, delay."""

    enabled: bool = True
    time_constant: float = Field(0.03, ge=0, le=0.5, description="s, first-order rotor thrust lag")
    rate_limit: float = Field(100.0, gt=0, le=1e5, description="N/s, max thrust slew rate of one rotor")
    thrust_coefficient_std: float = Field(
        0.03, ge=0, le=0.3, description="fraction, std of each rotor's thrust-coefficient error (per sample)")
    delay: float = Field(0.005, ge=0, le=0.015, description="s, control-to-ESC delay")


SENSING_PRESETS = {
    # position m, attitude deg, latency s (object pose); vehicle attitude deg, gyro rad/s
    "mocap": dict(position_noise=5e-4, attitude_noise_deg=0.2, latency=0.01),
    "onboard": dict(position_noise=0.02, attitude_noise_deg=1.0, latency=0.03),
}


class SensingConfig(_Strict):
    """What the controllers read: the object pose from motion capture (or an onboard
    estimate), velocities from an alpha-beta filter; the vehicles' attitude and rates from
    their IMUs."""

    enabled: bool = True
    source: Literal["mocap", "onboard"] = Field("mocap", description="preset of the object pose's noise and latency")
    position_noise: float | None = Field(None, ge=0, le=0.5, description="m, std per axis (default: the preset's)")
    attitude_noise_deg: float | None = Field(None, ge=0, le=20, description="deg, std per axis (default: the preset's)")
    latency: float | None = Field(None, ge=0, le=0.07, description="s, measurement latency (default: the preset's)")
    max_acceleration: float = Field(
        3.0, gt=0, le=100, description="m/s^2 (rad/s^2), the filter's manoeuvre level (sets its gains)")
    vehicle_attitude_noise_deg: float = Field(0.3, ge=0, le=10, description="deg, onboard attitude estimate std")
    gyro_noise: float = Field(0.01, ge=0, le=1, description="rad/s, gyro std per axis")

    def value(self, name: str) -> float:
        v = getattr(self, name)
        return SENSING_PRESETS[self.source][name] if v is None else v


class MismatchConfig(_Strict):
    """The object as it really is; the controllers know only the nominal ``object:`` values."""

    enabled: bool = True
    mass_std: float = Field(0.1, ge=0, le=0.5, description="fraction, std of the true object mass")
    inertia_std: float = Field(0.15, ge=0, le=0.5, description="fraction, std of each true principal moment")
    com_offset_std: float = Field(0.005, ge=0, le=0.05, description="m, std per axis of the true CoM offset")


class JointsConfig(_Strict):
    """Friction in the spherical joints: viscous damping plus a smoothed Coulomb term."""

    enabled: bool = True
    damping: float = Field(2e-3, ge=0, le=1, description="N m s/rad, viscous damping per axis (explicit: at most "
                           "0.1 x the smallest vehicle inertia / rates.physics_dt)")
    friction: float = Field(0.01, ge=0, le=1, description="N m, Coulomb friction torque per axis")
    friction_speed: float = Field(0.05, gt=0, le=10, description="rad/s, tanh smoothing of the Coulomb term")


class PlantConfig(_Strict):
    """The slave team's effects between the controllers and the physics."""

    seed: int = Field(0, ge=0, description="draw of the random effects of one fly or mission run (sweeps draw per sample)")
    actuators: ActuatorConfig = ActuatorConfig()
    sensing: SensingConfig = SensingConfig()
    mismatch: MismatchConfig = MismatchConfig()
    joints: JointsConfig = JointsConfig()

    @model_validator(mode="after")
    def _buffers(self):
        if self.actuators.delay > (ACTUATOR_BUFFER - 1) * 1e-3 + 1e-12:
            raise ValueError(f"actuators.delay: at most {(ACTUATOR_BUFFER - 1)} ms")
        return self


class ChannelConfig(_Strict):
    """The master-slave link, both directions: delay, jitter (uniform extra delay per
    packet), packet loss (the receiver holds the newest packet it has). One packet per
    haptic tick each way."""

    enabled: bool = True
    delay: float = Field(0.01, ge=0, le=0.1, description="s, one-way delay, master to slave and back")
    jitter: float = Field(0.005, ge=0, le=0.05, description="s, extra delay per packet, uniform in [0, jitter]")
    loss: float = Field(0.01, ge=0, lt=1, description="probability that a packet is lost")

    @model_validator(mode="after")
    def _buffer(self):
        if self.delay + self.jitter > (CHANNEL_BUFFER - 1) * 1e-3 + 1e-12:
            raise ValueError(f"delay + jitter: at most {CHANNEL_BUFFER - 1} ms (the channel buffer)")
        return self


# Every effect off: the ideal team of the paper's equations (baselines, ablations).
IDEAL = {"plant.actuators.enabled": False, "plant.sensing.enabled": False, "plant.mismatch.enabled": False,
         "plant.joints.enabled": False, "channel.enabled": False}
