"""The plant stage of the episode: the slave team in MJX, with the sample's true grasp.

The controllers see the nominal grasp; the plant carries the true one, built from the
sample's contact offsets and put into the MJX model's traced ``body_pos`` /
``body_quat`` (no recompile per sample). The episode drives the plant through four
pure functions of one sample (``init``, ``command``, ``step``, ``sense``); effects
between the controller and the physics (actuator lags, sensing noise, delays) belong
here, behind the same functions.
"""

from __future__ import annotations

import jax.numpy as jnp

from cooptele import so3
from cooptele._engine import mjx
from cooptele.model import geometry
from cooptele.model.geometry import Grasp
from cooptele.model.params import FlightParams
from cooptele.model.state import TeamState, observe
from cooptele.struct import pytree_dataclass


@pytree_dataclass
class Sample:
    """What differs between Monte Carlo samples: offsets (n, 2) m of the true contacts."""

    offsets: jnp.ndarray


def tool_body_ids(n: int):
    """Body index of tool i in the tree of mjcf.build_mjcf (world, object, tool0, vehicle0, ...)."""
    return [2 + 2 * i for i in range(n)]


def true_grasp(params: FlightParams, sample: Sample) -> Grasp:
    """The grasp the sample's contact offsets give, on the nominal contacts' surface points."""
    nom = params.nominal.grasp
    az = jnp.arctan2(nom.contact[:, 1], nom.contact[:, 0])
    h = nom.contact[:, 2]
    return geometry.make_grasp(params.shape, params.object_size, az, h, params.tool_length, sample.offsets)


def plant_model(model: mjx.Model, params: FlightParams, grasp: Grasp) -> mjx.Model:
    """The MJX model with the tools at ``grasp``'s contacts (traced fields only)."""
    ids = jnp.asarray(tool_body_ids(params.n))
    bp = model.body_pos.at[ids].set(grasp.contact.astype(model.body_pos.dtype))
    bq = model.body_quat.at[ids].set(so3.mat_to_quat(grasp.frame).astype(model.body_quat.dtype))
    return model.replace(body_pos=bp, body_quat=bq)


def init(model: mjx.Model) -> mjx.Data:
    """The plant's state at rest in the model's initial pose."""
    return mjx.make_data(model)


def command(data: mjx.Data, thrust) -> mjx.Data:
    """Apply rotor thrusts (n, 4) N, held (zero-order) until the next command."""
    return data.replace(ctrl=thrust.reshape(-1).astype(data.ctrl.dtype))


def step(model: mjx.Model, data: mjx.Data) -> mjx.Data:
    """One physics step (``dt``)."""
    return mjx.step(model, data)


def sense(data: mjx.Data, grasp: Grasp) -> TeamState:
    """What the controllers read: perfect sensing of the team state."""
    return observe(data.qpos, data.qvel, grasp.neutral)


def truth(data: mjx.Data, grasp: Grasp) -> TeamState:
    """The true team state (metrics, collisions, the operator's view)."""
    return observe(data.qpos, data.qvel, grasp.neutral)


def freeze(keep_new, new: mjx.Data, old: mjx.Data) -> mjx.Data:
    """``new`` where ``keep_new``, else ``old``, by the state alone (qpos, qvel, time): the
    Euler step is a function of (qpos, qvel, ctrl), so the other fields of a frozen sample
    are recomputed from them at its next step."""
    w = lambda a, b: jnp.where(keep_new, a, b)  # noqa: E731
    return new.replace(qpos=w(new.qpos, old.qpos), qvel=w(new.qvel, old.qvel), time=w(new.time, old.time))
