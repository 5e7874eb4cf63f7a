"""One flight as one pure function, multi-rate: physics every ``dt`` (1 ms),
control and allocation every ``control_every`` steps (10 ms) with zero-order
hold, all inside one ``lax.scan``.

``fly(model, params, sample, ref)`` is written for one sample; batch it with
``jax.vmap`` over ``sample`` (and ``params`` to sweep gains). The true grasp
is built from the sample's contact offsets inside the function, and enters
the MJX model through its traced ``body_pos``/``body_quat``; the controllers
see only ``params.nominal``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from mujoco import mjx

from cooptele import allocation, so3
from cooptele.allocation import constraints
from cooptele.allocation.problem import AllocationProblem, Status
from cooptele.control import attitude, pose
from cooptele.model import geometry
from cooptele.model.geometry import Grasp
from cooptele.model.params import GRAVITY, FlightParams
from cooptele.sim import metrics as mx
from cooptele.sim.state import TeamState, object_accel, observe, vehicle_accel_body
from cooptele.struct import pytree_dataclass


@pytree_dataclass
class Sample:
    """What differs between Monte Carlo samples: offsets (n, 2) m of the true contacts."""

    offsets: jax.Array


@pytree_dataclass
class Carry:
    """Named scan carry of one control step."""

    data: mjx.Data
    f_prev: jax.Array  # (n, 3) world, last allocation f_{k-1}
    acc: mx.Accumulator
    ok: jax.Array  # bool, False once the sample diverged (its state is frozen)


@pytree_dataclass
class StepLog:
    """One control step of the time series (leading axis: K steps)."""

    t: jax.Array
    p: jax.Array  # (3,) object position
    rpy: jax.Array  # (3,) object roll pitch yaw, rad
    v: jax.Array
    p_d: jax.Array
    pos_err: jax.Array  # |x_tilde|, m
    att_err: jax.Array  # rotation angle of R_d^T R, rad
    f_E: jax.Array  # (6,) object frame
    f_alloc: jax.Array  # (n, 3) world, allocated
    f_applied: jax.Array  # (n, 3) world, thrust actually produced
    d_contact: jax.Array  # (n, 3) object frame, force at the contacts
    vehicle_rpy: jax.Array  # (n, 3)
    vehicle_att_err: jax.Array  # (n,) rad, angle of R_d^T R_i of (18)
    rotor_thrust: jax.Array  # (n, 4)
    chi: jax.Array  # (n, 8) margins of (13)
    saturated: jax.Array  # rotors clipped this step
    alloc_status: jax.Array
    # the allocation problem (16) of this step (object frame), so that it can be re-solved
    # offline (tests compare the solver on these against a reference conic solver)
    alloc_f_prev: jax.Array  # (n, 3) f_{k-1}
    alloc_w: jax.Array  # (n, 3) predicted vehicle load
    alloc_u: jax.Array  # (n, 3) unit directions of the linearised lower thrust bound


def tool_body_ids(n: int):
    """Body index of tool i in the tree of mjcf.build_mjcf (world, object, tool0, vehicle0, ...)."""
    return [2 + 2 * i for i in range(n)]


def true_grasp(params: FlightParams, sample: Sample) -> Grasp:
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


def vehicle_load(m_v, s: TeamState, acc, r):
    """m_i (a_i + g w_3) in the object frame, (n, 3): what a vehicle's thrust spends on itself."""
    g_b = s.R.T @ jnp.array([0.0, 0.0, GRAVITY], dtype=s.p.dtype)
    return m_v * (vehicle_accel_body(s, acc, r) + g_b)


def control(params: FlightParams, s: TeamState, ref: pose.PoseRef, f_prev_w):
    """The whole control chain of one step: (8) -> (16) -> (17)-(20) -> mixer.

    Returns (rotor thrusts (n, 4), allocated f (n, 3) world, f_E (6,), AllocationInfo, clipped count,
    vehicle attitude errors (n,) rad: rotation angle of R_d^T R_i, the AllocationProblem solved).
    """
    f_e, acc_cmd = pose.pose_control(params.gains, params.nominal, s, ref)
    w = vehicle_load(params.vehicle.mass, s, acc_cmd, params.nominal.grasp.r)
    f_prev_b = f_prev_w @ s.R  # R^T f for each row
    u = f_prev_b / so3.safe_norm(f_prev_b)[:, None]
    prob = AllocationProblem(f_E=f_e, f_prev=f_prev_b, w=w, epsilon=params.gains.epsilon, u=u)
    f_b, info = allocation.allocate(params, prob)
    f_w = f_b @ s.R.T
    yaw = jnp.arctan2(s.R[1, 0], s.R[0, 0])
    lam, u_moment, r_d = jax.vmap(attitude.attitude_thrust, (None, None, 0, 0, 0, None))(
        params.gains, params.vehicle, f_w, s.R_v, s.w_v, yaw
    )
    thrust, n_sat = jax.vmap(attitude.mix, (None, 0, 0))(params.vehicle, lam, u_moment)
    att = jax.vmap(lambda a, b: so3.rotation_angle(a.T @ b))(r_d, s.R_v)
    return thrust, f_w, f_e, info, jnp.sum(n_sat), att, prob


def hover_allocation(params: FlightParams, s: TeamState):
    """Minimum-norm thrusts (n, 3) world that hold the team still: the initial f_{k-1}."""
    zero = jnp.zeros(3, s.p.dtype)
    f_e = pose.team_wrench(params.nominal, s, pose.ObjectAccel(a=zero, alpha=zero))
    return (params.nominal.G_pinv @ f_e).reshape(-1, 3) @ s.R.T


def initial_carry(model: mjx.Model, params: FlightParams, grasp: Grasp) -> Carry:
    data = mjx.make_data(model)
    s = observe(data.qpos, data.qvel, grasp.neutral)
    return Carry(data=data, f_prev=hover_allocation(params, s), acc=mx.init(data.qpos.dtype), ok=jnp.array(True))


def _finite(tree):
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]))


def control_period(model, params: FlightParams, grasp: Grasp, carry: Carry, k, ref: pose.PoseRef):
    """Control step k then ``control_every`` physics steps under zero-order hold."""
    d0 = carry.data
    s = observe(d0.qpos, d0.qvel, grasp.neutral)
    thrust, f_w, f_e, info, n_sat, veh_att, prob = control(params, s, ref, carry.f_prev)
    # All control_every physics steps in one loop (one trace of mjx.step); the qacc of the
    # first sub-step is kept for the applied contact force.
    def sub(j, dq):
        d, qacc0 = dq
        d = mjx.step(model, d)
        return d, jnp.where(j == 0, d.qacc, qacc0)

    d_end, qacc1 = jax.lax.fori_loop(
        0, params.control_every, sub, (d0.replace(ctrl=thrust.reshape(-1).astype(d0.ctrl.dtype)), d0.qacc))
    # Margins on what was applied: the produced thrust and the contact force from the
    # object acceleration MuJoCo computed at this state (qacc of the first sub-step).
    f_applied_w = jnp.sum(thrust, -1)[:, None] * s.R_v[:, :, 2]
    f_applied_b = f_applied_w @ s.R
    d_contact = f_applied_b - vehicle_load(params.vehicle.mass, s, object_accel(qacc1), grasp.r)
    chi = constraints.margins(f_applied_b, d_contact, grasp, params.vehicle, params.limits)


    e_p, e_r, _ = pose.pose_errors(s, ref)
    pos_err = so3.safe_norm(e_p, 1e-9)  # finite gradient at zero error
    att_err = so3.rotation_angle(ref.R.T @ s.R)
    healthy = carry.ok & _finite((d_end.qpos, d_end.qvel)) & (pos_err < params.divergence_error)
    # freeze a diverged sample: its state (qpos, qvel, time) stays at the last healthy step
    keep = lambda new, old: jnp.where(healthy, new, old)  # noqa: E731
    data = d_end.replace(qpos=keep(d_end.qpos, d0.qpos), qvel=keep(d_end.qvel, d0.qvel), time=keep(d_end.time, d0.time))
    acc = mx.update(
        carry.acc, healthy, k, pos_err, att_err, chi, n_sat, jnp.max(thrust), info.status != Status.CONVERGED
    )
    new = Carry(data=data, f_prev=jnp.where(healthy, f_w, carry.f_prev), acc=acc, ok=healthy)
    log = StepLog(
        t=k * params.dt * params.control_every, p=s.p, rpy=so3.rpy(s.R), v=s.v, p_d=ref.p,
        pos_err=pos_err, att_err=att_err, f_E=f_e, f_alloc=f_w, f_applied=f_applied_w,
        d_contact=d_contact, vehicle_rpy=jax.vmap(so3.rpy)(s.R_v), vehicle_att_err=veh_att, rotor_thrust=thrust, chi=chi,
        saturated=n_sat, alloc_status=info.status, alloc_f_prev=prob.f_prev, alloc_w=prob.w, alloc_u=prob.u,
    )
    return new, log


def start(model: mjx.Model, params: FlightParams, sample: Sample):
    """(plant model, true grasp, initial Carry) of one sample."""
    grasp = true_grasp(params, sample)
    m = plant_model(model, params, grasp)
    return m, grasp, initial_carry(m, params, grasp)


def advance(m, params: FlightParams, grasp: Grasp, carry: Carry, ks, ref_p, ref_v, record: bool = True):
    """Fly control steps ``ks`` (K,) along reference rows (K, 3): (Carry, StepLog or None)."""
    eye = jnp.eye(3, dtype=ref_p.dtype)
    zero = jnp.zeros(3, ref_p.dtype)

    @jax.checkpoint
    def body(c, xs):
        k, p_d, v_d = xs
        c, log = control_period(m, params, grasp, c, k, pose.PoseRef(p=p_d, v=v_d, R=eye, w=zero))
        return c, (log if record else None)

    return jax.lax.scan(body, carry, (ks, ref_p, ref_v))


def fly(model: mjx.Model, params: FlightParams, sample: Sample, ref_p, ref_v, record: bool = True):
    """Fly one sample along a reference (K, 3) positions and velocities, one per control step.

    Returns (Metrics, StepLog with a leading K axis, or None when ``record`` is False).
    Orientation reference: identity (the paper's zero orientation).
    """
    m, grasp, carry = start(model, params, sample)
    carry, logs = advance(m, params, grasp, carry, jnp.arange(ref_p.shape[0]), ref_p, ref_v, record)
    return mx.finalize(carry.acc, params.dt * params.control_every), logs


SERIES_FIELDS = tuple(f.name for f in dataclasses.fields(StepLog))  # what a sweep can keep over time


def fly_downsampled(model: mjx.Model, params: FlightParams, sample: Sample, ref_p, ref_v, every: int,
                    fields: tuple[str, ...]):
    """``fly`` keeping only ``fields`` of the StepLog at every ``every``-th control step.

    Returns (Metrics, {field: (K // every, ...)}), rows at control steps 0, every, 2 every, ...
    Only one block of ``every`` steps is logged at a time (memory independent of the
    flight length); the metrics equal those of ``fly``.
    """
    m, grasp, carry = start(model, params, sample)
    K = ref_p.shape[0]
    nb = K // every
    ks = jnp.arange(K)
    blocks = lambda a: a[: nb * every].reshape((nb, every) + a.shape[1:])  # noqa: E731

    def block(c, xs):
        c, log = advance(m, params, grasp, c, *xs)
        return c, {f: getattr(log, f)[0] for f in fields}

    carry, series = jax.lax.scan(block, carry, (blocks(ks), blocks(ref_p), blocks(ref_v)))
    if nb * every < K:
        carry, _ = advance(m, params, grasp, carry, ks[nb * every :], ref_p[nb * every :], ref_v[nb * every :],
                           record=False)
    return mx.finalize(carry.acc, params.dt * params.control_every), series
