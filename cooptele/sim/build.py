"""Everything a flight needs from one validated config, built once."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from cooptele._engine import mjx
from cooptele.model import geometry, mjcf
from cooptele.model.params import FlightParams, flight_params
from cooptele.sim import reference
from cooptele.sim.plant import Sample, tool_body_ids


@dataclasses.dataclass(frozen=True)
class Setup:
    cfg: object
    mj_model: mujoco.MjModel  # nominal grasp (the MuJoCo C reference uses its own)
    model: mjx.Model
    params: FlightParams
    ref_p: jnp.ndarray  # (K, 3)
    ref_v: jnp.ndarray
    steps: int  # K control steps

    @property
    def t_control(self) -> float:
        return self.params.dt * self.params.control_every

    def sample(self, offsets=None, key=None) -> Sample:
        """The config's sample: its explicit contact offsets (or the nominal grasp) and the
        plant's random effects drawn from ``plant.seed`` (or ``key``, a raw PRNG key)."""
        n = self.params.n
        if offsets is None:
            offsets = self.cfg.contacts.offsets if self.cfg.contacts.offsets is not None else np.zeros((n, 2))
        key = jax.random.PRNGKey(self.cfg.plant.seed) if key is None else key
        return Sample(offsets=jnp.asarray(offsets, self.ref_p.dtype), key=jnp.asarray(key, jnp.uint32))


def control_steps(cfg, duration: float | None = None) -> int:
    """K: control steps of a flight of ``duration`` (default ``flight.duration``) s."""
    t_c = cfg.rates.physics_dt * cfg.rates.control_every
    return int(math.ceil((duration or cfg.flight.duration) / t_c))


def setup(cfg, duration: float | None = None) -> Setup:
    """Build model, params and reference; jax x64 must already match cfg.precision."""
    dtype = jnp.float64 if cfg.precision == "float64" else jnp.float32
    nominal = geometry.grasp_from_config(cfg, offsets=np.zeros((cfg.vehicles.count, 2)))
    mj_model = mjcf.build_model(cfg, nominal)
    ids = [mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_BODY, i) for i in tool_body_ids(cfg.vehicles.count)]
    assert ids == [f"tool{i}" for i in range(cfg.vehicles.count)], ids
    model = mjx.put_model(mj_model, device=jax.local_devices()[0], impl="jax")  # this host's device
    params = flight_params(cfg, dtype)
    steps = control_steps(cfg, duration)
    ref = reference.from_config(cfg, steps)
    return Setup(cfg=cfg, mj_model=mj_model, model=model, params=params,
                 ref_p=jnp.asarray(ref.p, dtype), ref_v=jnp.asarray(ref.v, dtype), steps=steps)
