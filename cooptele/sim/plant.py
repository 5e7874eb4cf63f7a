"""The plant stage of the episode: the slave team in MJX as it really is, for ONE sample.

The controllers know the nominal team; the plant carries the sample's truth, drawn from
its contact offsets and PRNG key (:func:`make`): the true grasp (in the MJX model's
traced ``body_pos`` / ``body_quat``), the true object mass, inertia and CoM
(``body_mass`` / ``body_inertia`` / ``body_ipos``), each rotor's thrust coefficient,
the spherical joints' damping (``dof_damping``). Between the controllers and the
physics, each switchable (:class:`cooptele.model.params.PlantParams`):

* **actuators** (every physics tick): the commanded rotor thrusts reach the ESCs after
  ``delay_ticks`` (a ring buffer), each rotor follows its set point as a first-order lag
  (exact discretisation of time constant ``tau``) under a slew-rate limit, and produces
  its thrust coefficient times that;
* **joint friction** (every tick): a tanh-smoothed Coulomb torque on each ball joint
  (``qfrc_applied``), besides MuJoCo's viscous ``dof_damping`` (explicit: the model's
  Euler has its implicit damping off, docs/modeling.md "Integrator");
* **sensing** (every control period, :mod:`cooptele.sim.sensing`).

The episode drives the plant through pure functions of one sample: :func:`init`,
:func:`sense`, :func:`command`, :func:`tick`, :func:`truth`, :func:`freeze`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from cooptele import so3
from cooptele._engine import mjx
from cooptele.model import geometry
from cooptele.model.geometry import Grasp
from cooptele.model.params import ACTUATOR_BUFFER, SENSOR_BUFFER, FlightParams
from cooptele.model.state import TeamState, observe
from cooptele.sim import delay, sensing
from cooptele.struct import pytree_dataclass

OBJECT_BODY = 1  # the object's body index in the tree of mjcf.build_mjcf
BALL_DOF0 = 6  # the first ball-joint dof (after the object's free joint)


@pytree_dataclass
class Sample:
    """What differs between Monte Carlo samples.

    Attributes:
      offsets: (n, 2) m, the true contacts' offsets from the nominal ones.
      key: (2,) uint32 raw PRNG key of the plant's random effects (thrust coefficients,
        object mismatch, sensor noise); None: the key 0.
    """

    offsets: jnp.ndarray
    key: jnp.ndarray | None = None


@pytree_dataclass
class Truth:
    """The sample's plant as it is (drawn once per sample).

    Attributes:
      grasp: the true Grasp.
      kf: (n, 4) thrust-coefficient ratio of each rotor (1: nominal).
      object_mass: () kg; object_inertia: (3,) kg m^2 principal; object_com: (3,) m, object frame.
      noise_key: (2,) uint32, the sensor noise's key (folded with the control step).
    """

    grasp: Grasp
    kf: jax.Array
    object_mass: jax.Array
    object_inertia: jax.Array
    object_com: jax.Array
    noise_key: jax.Array


@pytree_dataclass
class MjState:
    """The part of MJX's ``Data`` the plant carries from tick to tick: what the Euler step
    reads (qpos, qvel, ctrl, qfrc_applied, time; the model has no activations, mocap
    bodies, applied Cartesian forces or constraints) and the acceleration it computed.
    The rest of ``Data`` (kinematics, composite inertias, the factorised mass matrix,
    actuator moments, geom and site frames) is recomputed from these by every step, so it
    is neither carried (9 KB a sample, float32) nor computed where nothing reads it."""

    qpos: jax.Array
    qvel: jax.Array
    ctrl: jax.Array
    qfrc_applied: jax.Array
    time: jax.Array
    qacc: jax.Array


def _carried(d: mjx.Data) -> MjState:
    return MjState(qpos=d.qpos, qvel=d.qvel, ctrl=d.ctrl, qfrc_applied=d.qfrc_applied, time=d.time, qacc=d.qacc)


def _step(model: mjx.Model, s: MjState) -> MjState:
    """``mjx.step`` of the state ``s`` (the fields it does not carry as ``make_data`` has them)."""
    contact = not int(model.opt.disableflags) & int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    if model.na or model.nmocap or model.neq or np.any(model.jnt_limited) or contact:
        raise ValueError("plant.MjState carries what the Euler step reads of a model without activations, mocap "
                         "bodies, equality constraints, joint limits or contacts; this model has one of them")
    d = mjx.make_data(model).replace(qpos=s.qpos, qvel=s.qvel, ctrl=s.ctrl, qfrc_applied=s.qfrc_applied,
                                     time=s.time, qacc=s.qacc)  # fmt: skip
    return _carried(mjx.step(model, d))


@pytree_dataclass
class PlantState:
    """The plant's carry.

    Attributes:
      data: MjState, the MJX state.
      thrust: (n, 4) N, the thrust each rotor produces now (before its coefficient).
      esc: delay Line of (n, 4) commanded thrusts, one slot per physics tick.
      tick: () int, physics ticks flown.
      sensor: SensorState of the estimator.
    """

    data: MjState
    thrust: jax.Array
    esc: delay.Line
    tick: jax.Array
    sensor: sensing.SensorState


def true_grasp(params: FlightParams, sample: Sample) -> Grasp:
    """The grasp the sample's contact offsets give, on the nominal contacts' surface points."""
    nom = params.nominal.grasp
    az = jnp.arctan2(nom.contact[:, 1], nom.contact[:, 0])
    h = nom.contact[:, 2]
    return geometry.make_grasp(params.shape, params.object_size, az, h, params.tool_length, sample.offsets)


def _key(sample: Sample):
    return jnp.zeros((2,), jnp.uint32) if sample.key is None else jnp.asarray(sample.key, jnp.uint32)


def draw_truth(params: FlightParams, sample: Sample) -> Truth:
    """The sample's truth: its grasp, and the random effects drawn from its key (standard
    normals scaled by the configured spreads, so that common random numbers hold across
    grid points of the spreads)."""
    pp = params.plant
    dtype = params.object_mass.dtype
    k_kf, k_m, k_j, k_c, k_noise = jax.random.split(_key(sample), 5)
    kf = 1.0 + pp.on_actuators * pp.kf_std * jax.random.normal(k_kf, (params.n, 4), dtype)
    kf = jnp.maximum(kf, 0.1)
    mass = params.object_mass * jnp.exp(pp.on_mismatch * pp.mass_std * jax.random.normal(k_m, (), dtype))
    j = params.object_inertia * jnp.exp(pp.on_mismatch * pp.inertia_std * jax.random.normal(k_j, (3,), dtype))
    j = jnp.minimum(j, jnp.sum(j) - j)  # keep the triangle inequality of principal moments
    com = pp.on_mismatch * pp.com_std * jax.random.normal(k_c, (3,), dtype)
    return Truth(grasp=true_grasp(params, sample), kf=kf, object_mass=mass, object_inertia=j, object_com=com,
                 noise_key=k_noise)  # fmt: skip


def tool_body_ids(n: int):
    """Body index of tool i in the tree of mjcf.build_mjcf (world, object, tool0, vehicle0, ...)."""
    return [2 + 2 * i for i in range(n)]


def plant_model(model: mjx.Model, params: FlightParams, truth: Truth | Grasp) -> mjx.Model:
    """The MJX model of the true team (traced fields only, no recompile): the tools at the
    true contacts and, for a Truth, the object's true mass, inertia and CoM and the ball
    joints' damping."""
    grasp = truth if isinstance(truth, Grasp) else truth.grasp
    ids = jnp.asarray(tool_body_ids(params.n))
    bp = model.body_pos.at[ids].set(grasp.contact.astype(model.body_pos.dtype))
    bq = model.body_quat.at[ids].set(so3.mat_to_quat(grasp.frame).astype(model.body_quat.dtype))
    model = model.replace(body_pos=bp, body_quat=bq)
    if isinstance(truth, Grasp):
        return model
    dtype = model.body_mass.dtype
    dm = truth.object_mass.astype(dtype) - model.body_mass[OBJECT_BODY]
    pp = params.plant
    damp = jnp.where(jnp.arange(model.dof_damping.shape[0]) >= BALL_DOF0,
                     (pp.on_joints * pp.joint_damping).astype(dtype), model.dof_damping)  # fmt: skip
    return model.replace(
        body_mass=model.body_mass.at[OBJECT_BODY].set(truth.object_mass.astype(dtype)),
        body_subtreemass=model.body_subtreemass.at[: OBJECT_BODY + 1].add(dm),
        body_inertia=model.body_inertia.at[OBJECT_BODY].set(truth.object_inertia.astype(dtype)),
        body_ipos=model.body_ipos.at[OBJECT_BODY].set(truth.object_com.astype(dtype)),
        dof_damping=damp,
    )


def truth(state: PlantState, grasp: Grasp) -> TeamState:
    """The true team state (metrics, collisions, the operator's view)."""
    return observe(state.data.qpos, state.data.qvel, grasp.neutral)


def init(model: mjx.Model, params: FlightParams, tr: Truth) -> PlantState:
    """The plant at rest in the model's initial pose, rotors at the hover set point of the
    nominal team (what the ESCs hold before the first command)."""
    data = _carried(mjx.make_data(model))
    dtype = data.qpos.dtype
    hover = jnp.full((params.n, 4), (params.nominal.mass * 9.81 / (4 * params.n)), dtype)
    s = truth(PlantState(data=data, thrust=hover, esc=None, tick=None, sensor=None), tr.grasp)
    return PlantState(data=data, thrust=hover, esc=delay.line_init(hover, ACTUATOR_BUFFER),
                      tick=jnp.zeros((), jnp.int32), sensor=sensing.init(s, SENSOR_BUFFER))  # fmt: skip


def sense(params: FlightParams, tr: Truth, state: PlantState, k):
    """Period k's reading: (PlantState', TeamState the controllers see)."""
    key = jax.random.fold_in(jax.random.wrap_key_data(tr.noise_key), k)
    t_c = params.dt * params.control_every
    sensor, seen = sensing.measure(params.plant, state.sensor, truth(state, tr.grasp), k, key, t_c)
    return state.replace(sensor=sensor), seen


def command(state: PlantState, thrust) -> PlantState:
    """Not applied here: the set points (n, 4) N go through the ESC delay line, one write
    per tick (:func:`tick`); this only holds them (zero-order) until the next command."""
    return state.replace(data=state.data.replace(ctrl=thrust.reshape(-1).astype(state.data.ctrl.dtype)))


def rotor_response(params: FlightParams, thrust, target):
    """One tick of a rotor's first-order lag under the slew-rate limit: the next thrust."""
    pp = params.plant
    dt = params.dt
    a = jnp.where(pp.tau > 0, -jnp.expm1(-dt / jnp.maximum(pp.tau, 1e-9)), 1.0)
    step = jnp.clip(a * (target - thrust), -pp.rate_limit * dt, pp.rate_limit * dt)
    return thrust + step


def tick(model: mjx.Model, params: FlightParams, tr: Truth, state: PlantState) -> PlantState:
    """One physics step (``dt``) under the held set points ``data.ctrl``."""
    pp = params.plant
    d = state.data
    on_a = pp.on_actuators > 0.5
    set_point = d.ctrl.reshape(params.n, 4)
    esc = delay.line_push(state.esc, set_point, state.tick)
    target = delay.line_read(esc, state.tick, pp.delay_ticks.astype(jnp.int32))
    thrust = jnp.where(on_a, rotor_response(params, state.thrust, target), set_point)
    produced = jnp.where(on_a, tr.kf * thrust, set_point)
    w = d.qvel[BALL_DOF0:]
    friction = -pp.on_joints * pp.joint_friction * jnp.tanh(w / pp.friction_speed)
    qfrc = d.qfrc_applied.at[BALL_DOF0:].set(friction.astype(d.qfrc_applied.dtype))
    ctrl = d.ctrl
    d = _step(model, d.replace(ctrl=produced.reshape(-1).astype(ctrl.dtype), qfrc_applied=qfrc))
    return PlantState(data=d.replace(ctrl=ctrl), thrust=thrust, esc=esc, tick=state.tick + 1,
                      sensor=state.sensor)  # fmt: skip


def produced_thrust(params: FlightParams, tr: Truth, state: PlantState):
    """(n, 4) N, the thrust the rotors produce in ``state``."""
    on_a = params.plant.on_actuators > 0.5
    return jnp.where(on_a, tr.kf * state.thrust, state.data.ctrl.reshape(params.n, 4))


def freeze(keep_new, new: PlantState, old: PlantState) -> PlantState:
    """``new`` where ``keep_new``, else ``old``; of the MJX state only (qpos, qvel, time): the
    Euler step is a function of (qpos, qvel, ctrl, qfrc_applied), so the other fields of a
    frozen sample are recomputed from them at its next step. The ESC line and its tick
    count are ``new``'s either way: a frozen sample never flies again, nothing reads what is
    written to its line, and a select of the whole line each tick would cost more than
    the write."""
    w = lambda a, b: jnp.where(keep_new, a, b)  # noqa: E731
    d = new.data.replace(qpos=w(new.data.qpos, old.data.qpos), qvel=w(new.data.qvel, old.data.qvel),
                         time=w(new.data.time, old.data.time))  # fmt: skip
    thrust, sensor = jax.tree.map(w, (new.thrust, new.sensor), (old.thrust, old.sensor))
    return PlantState(data=d, thrust=thrust, esc=new.esc, tick=new.tick, sensor=sensor)
