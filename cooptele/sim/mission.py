"""The teleoperated mission of Sec. IV for ONE sample: operator -> haptic device ->
reference -> team, with haptic feedback, obstacle clearance and mission outcome.

Two rates inside one ``lax.scan`` over control periods (``jax.checkpoint`` per period):

* every physics step ``dt`` (1 kHz, the paper's haptic loop), on the MJX state of
  that step: the team's sphere cover is posed, the camera renders it, the operator
  acts on the probe, the clearance to the box and the ground is taken, the feedback
  (21)-(26) is computed and the device (7) is stepped; then ``mjx.step``;
* every ``control_every`` steps: :func:`cooptele.sim.loop.control` with the pose
  reference ``x_d`` (the device's integrated, scaled probe position), ``v_d = k x_m``
  and zero orientation, held (zero-order) over the period; margins chi on the applied
  force as in :func:`cooptele.sim.loop.control_period`.

A sample ends (its whole state frozen with ``jnp.where``; the batch goes on) when
any team sphere touches an obstacle (``d <= 0``: FAILED, with time, part, obstacle and
place), when the object CoM comes within ``completion_radius`` of the target
(COMPLETED, ``t_f``), or when it diverges (as in the scripted loop). What is still
flying at the time limit (``periods`` control periods) is INCOMPLETE.

Feedback on/off is the traced weights of :class:`FeedbackParams`, so one ``vmap``
holds both arms of a study. Written for one sample: batch with
``jax.vmap(fly_mission, in_axes=(None, None, mission_axes(...), 0, 0, 0))``.
"""

from __future__ import annotations

import enum

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from cooptele import so3
from cooptele.allocation import constraints
from cooptele.allocation.problem import Status
from cooptele.control import pose
from cooptele.master import device as dv
from cooptele.master import feedback as fb
from cooptele.master import operator as op
from cooptele.model.geometry import Grasp
from cooptele.model.mjcf import ROTOR_ANGLES
from cooptele.model.params import FlightParams
from cooptele.scenario import collision as co
from cooptele.sim import loop
from cooptele.sim import metrics as mx
from cooptele.sim.loop import Sample, StepLog
from cooptele.sim.state import TeamState, object_accel, observe
from cooptele.struct import pytree_dataclass, static_field

ROTOR_HUB_Z = 0.02  # m, rotor discs sit 2 cm above the arms (cooptele.model.mjcf)
TOOL_ROD_RADIUS = 0.008  # m, the tool capsule of cooptele.model.mjcf
TOOL_SPHERES = 4  # spheres per tool rod


class Outcome(enum.IntEnum):
    """How a sample's mission ended (``MissionMetrics.outcome``)."""

    INCOMPLETE = 0  # still flying at the time limit
    COMPLETED = 1
    COLLIDED = 2  # FAILED: a team part touched an obstacle
    DIVERGED = 3


# --------------------------------------------------------------------------- parameters


@pytree_dataclass
class MissionParams:
    """Everything of the mission beyond the flight: master, feedback, world, geometry.

    Attributes:
      device: DeviceParams of (7).
      feedback: FeedbackParams of (21)-(26) (weights w_* switch the terms; a vmap axis).
      env: Environment (obstacles, target, completion radius, camera, soft-min T).
      object_centres: (P_o, 3)  sphere cover of the object, object frame, m.
      object_radii: (P_o,)  m.
      hubs: (5, 3)  vehicle-frame sphere centres: the body, then the 4 rotor hubs, m.
      hub_radii: (5,)  m.
      clearance_margin: ()  m, clearance below which the smooth penalty starts.
      completion_softness: ()  m, width of the sigmoid of the smooth completion.
      periods: static, control periods until the time limit.
    """

    device: dv.DeviceParams
    feedback: fb.FeedbackParams
    env: co.Environment
    object_centres: jax.Array
    object_radii: jax.Array
    hubs: jax.Array
    hub_radii: jax.Array
    clearance_margin: jax.Array
    completion_softness: jax.Array
    periods: int = static_field()


def object_cover(cfg):
    """(centres (P, 3), radii (P,)) covering the object's surface, object frame."""
    o = cfg.object
    if o.shape == "cylinder":
        return co.sphere_cover_cylinder(o.size[0], o.size[1])
    if o.shape == "box":
        return co.sphere_cover_box(np.asarray(o.size) / 2)
    return co.sphere_cover_sphere(o.size[0])


def vehicle_cover(cfg):
    """(centres (5, 3), radii (5,)), vehicle frame: one body sphere reaching the inner
    edge of the rotor discs (it covers the arms' inner part), one sphere per rotor disc
    of the propeller radius at its hub (the discs' outer rim, the farthest points)."""
    v = cfg.vehicles
    hubs = np.stack([v.arm_length * np.array([np.cos(a), np.sin(a), 0.0]) for a in ROTOR_ANGLES])
    hubs[:, 2] = ROTOR_HUB_Z
    body_r = v.arm_length - v.rotor_radius + 0.01
    centres = np.concatenate([np.zeros((1, 3)), hubs])
    radii = np.array([body_r] + [v.rotor_radius] * 4)
    return centres, radii


def part_names(cfg) -> list[str]:
    """Name of every sphere of the team cover, in the order of :func:`team_spheres`."""
    n = cfg.vehicles.count
    p_o = np.asarray(object_cover(cfg)[1]).shape[0]
    names = [f"object[{j}]" for j in range(p_o)]
    names += [f"tool{i}[{j}]" for i in range(n) for j in range(TOOL_SPHERES)]
    names += [f"vehicle{i}.body" for i in range(n)]
    names += [f"vehicle{i}.rotor{k}" for i in range(n) for k in range(4)]
    return names


def obstacle_names(cfg) -> list[str]:
    return ["ground"] + [f"box{b}" for b in range(len(cfg.environment.boxes))]


def mission_params(cfg, time_limit: float | None = None, dtype=None) -> MissionParams:
    """MissionParams of a validated config; ``time_limit`` s defaults to ``flight.duration``."""
    import math

    dtype = dtype or (jnp.float64 if cfg.precision == "float64" else jnp.float32)
    cast = lambda tree: jax.tree.map(lambda x: jnp.asarray(x, dtype), tree)  # noqa: E731
    oc, orad = object_cover(cfg)
    vc, vrad = vehicle_cover(cfg)
    t_c = cfg.rates.physics_dt * cfg.rates.control_every
    limit = cfg.flight.duration if time_limit is None else time_limit
    return MissionParams(
        device=cast(cfg.master.to_params()),
        feedback=cast(cfg.feedback.to_params()),
        env=cast(cfg.environment.to_params(start=cfg.initial.position)),
        object_centres=jnp.asarray(oc, dtype),
        object_radii=jnp.asarray(orad, dtype),
        hubs=jnp.asarray(vc, dtype),
        hub_radii=jnp.asarray(vrad, dtype),
        clearance_margin=jnp.asarray(0.3, dtype),
        completion_softness=jnp.asarray(0.05, dtype),
        periods=int(math.ceil(limit / t_c)),
    )


def feedback_off(fbp: fb.FeedbackParams) -> fb.FeedbackParams:
    """The same gains with every term switched off (no force on the operator)."""
    z = jnp.zeros_like(fbp.w_centring)
    return fbp.replace(w_centring=z, w_obstacle=z, w_tracking=z)


def mission_axes(mp: MissionParams, feedback: bool = True):
    """``in_axes`` for ``mp`` with only its feedback params batched (or nothing)."""
    return MissionParams(
        device=None, feedback=0 if feedback else None, env=None, object_centres=None,
        object_radii=None, hubs=None, hub_radii=None, clearance_margin=None,
        completion_softness=None, periods=mp.periods,
    )  # fmt: skip


# --------------------------------------------------------------------------- geometry


def team_spheres(mp: MissionParams, grasp: Grasp, rigid_c, rigid_r, s: TeamState):
    """Posed team cover: centres (P, 3), radii (P,), velocities (P, 3), joints (n, 3).

    ``rigid_c`` (P_r, 3) object-frame centres of the object cover and tool rods (true
    grasp). Vehicles: joint at ``p + R r_i``; their body/rotor spheres rotate with R_v.
    """
    w_world = s.R @ s.w
    c_r, v_r = co.rigid_points(s.p, s.R, s.v, w_world, rigid_c)
    joints, v_joints = co.rigid_points(s.p, s.R, s.v, w_world, grasp.r)
    arm = jnp.einsum("nij,kj->nki", s.R_v, mp.hubs)  # (n, 5, 3)
    w_v_world = jnp.einsum("nij,nj->ni", s.R_v, s.w_v)
    c_v = joints[:, None] + arm
    v_v = v_joints[:, None] + jnp.cross(w_v_world[:, None], arm)
    n = grasp.r.shape[0]
    # Order: rigid (object, tools), vehicle bodies, then rotors vehicle by vehicle.
    c_v = jnp.concatenate([c_v[:, 0], c_v[:, 1:].reshape(-1, 3)])
    v_v = jnp.concatenate([v_v[:, 0], v_v[:, 1:].reshape(-1, 3)])
    r_v = jnp.concatenate([jnp.broadcast_to(mp.hub_radii[0], (n,)), jnp.tile(mp.hub_radii[1:], n)])
    return (jnp.concatenate([c_r, c_v]), jnp.concatenate([rigid_r, r_v]),
            jnp.concatenate([v_r, v_v]), joints)  # fmt: skip


def rigid_cover(mp: MissionParams, grasp: Grasp):
    """Object-frame spheres (centres, radii) of the object and the n tool rods."""
    tc, tr = jax.vmap(lambda a, b: co.segment_spheres(a, b, TOOL_ROD_RADIUS, TOOL_SPHERES))(
        grasp.contact, grasp.r
    )
    dtype = mp.object_centres.dtype
    c = jnp.concatenate([mp.object_centres, tc.reshape(-1, 3).astype(dtype)])
    r = jnp.concatenate([mp.object_radii, tr.reshape(-1).astype(dtype)])
    return c, r


# --------------------------------------------------------------------------- state


@pytree_dataclass
class MissionAcc:
    """Mission outcome and 1 kHz integrals, accumulated in the carry.

    Attributes:
      ticks: ()  int, haptic ticks flown while active.
      completed, collided, diverged: ()  bool.
      t_f: ()  s, completion time (nan until completed).
      t_collision: ()  s (nan).
      collision_point: (3,)  world centre of the touching sphere, m (nan).
      collision_com: (3,)  object CoM at the touch, m (nan).
      collision_part, collision_obstacle: ()  int (-1): part index (:func:`part_names`),
        obstacle index (0 ground, 1 + b box b).
      t_diverged: ()  s (nan).
      min_clearance: ()  m, hard min over time of the clearance d.
      lse_clearance: ()  logsumexp over ticks of -d_soft/T (soft min over time).
      clearance_penalty: ()  m^2 s, int relu(margin - d_soft)^2 dt.
      effort_sq: ()  N^2 s, int |f_h|^2 dt.
      effort_abs: ()  N s, int |f_h| dt.
      feedback_abs: ()  N s, int |f_c| dt.
      feedback_max: ()  N, max |f_c|.
      obstacle_max: ()  N, max |w_o f_o|.
      dist_int: ()  m s, int |p - target| dt.
      min_dist: ()  m.
      dist: ()  m, distance to the target at the last active tick.
    """

    ticks: jax.Array
    completed: jax.Array
    collided: jax.Array
    diverged: jax.Array
    t_f: jax.Array
    t_collision: jax.Array
    collision_point: jax.Array
    collision_com: jax.Array
    collision_part: jax.Array
    collision_obstacle: jax.Array
    t_diverged: jax.Array
    min_clearance: jax.Array
    lse_clearance: jax.Array
    clearance_penalty: jax.Array
    effort_sq: jax.Array
    effort_abs: jax.Array
    feedback_abs: jax.Array
    feedback_max: jax.Array
    obstacle_max: jax.Array
    dist_int: jax.Array
    min_dist: jax.Array
    dist: jax.Array


def _acc_init(dtype, dist0) -> MissionAcc:
    z = jnp.zeros((), dtype)
    nan = jnp.full((), jnp.nan, dtype)
    f, m1 = jnp.asarray(False), jnp.asarray(-1, jnp.int32)
    return MissionAcc(
        ticks=jnp.zeros((), jnp.int32), completed=f, collided=f, diverged=f, t_f=nan,
        t_collision=nan, collision_point=jnp.full((3,), jnp.nan, dtype),
        collision_com=jnp.full((3,), jnp.nan, dtype), collision_part=m1, collision_obstacle=m1,
        t_diverged=nan, min_clearance=jnp.full((), jnp.inf, dtype),
        lse_clearance=jnp.full((), -1e6, dtype), clearance_penalty=z, effort_sq=z, effort_abs=z,
        feedback_abs=z, feedback_max=z, obstacle_max=z, dist_int=z, min_dist=dist0, dist=dist0,
    )  # fmt: skip


@pytree_dataclass
class MissionCarry:
    """Named scan carry of one control period."""

    data: mjx.Data
    f_prev: jax.Array  # (n, 3) world, last allocation
    flight: mx.Accumulator  # control-rate flight metrics (tracking error vs x_d, chi, ...)
    dev: dv.DeviceState
    op: op.OperatorState
    mis: MissionAcc
    active: jax.Array  # bool: still flying (not completed, collided, diverged)


@pytree_dataclass
class HapticLog:
    """Master side at the first tick of each control period (leading axis K)."""

    x_m: jax.Array  # (3,) probe, m
    v_m: jax.Array
    x_d: jax.Array  # (3,) reference, m
    v_d: jax.Array
    f_h: jax.Array  # (3,) operator force, N
    f_m: jax.Array  # (3,) centring (22), unweighted
    f_o: jax.Array  # (3,) obstacle (24), unweighted
    f_e: jax.Array  # (3,) tracking (26), unweighted
    f_c: jax.Array  # (3,) saturated weighted sum sent to the device
    d: jax.Array  # () clearance, m
    d_res: jax.Array  # () (25), m
    v_o: jax.Array  # () approach speed, m/s
    part: jax.Array  # () nearest part
    obstacle: jax.Array  # () nearest obstacle
    visible: jax.Array  # () camera sees the team
    p_hat: jax.Array  # (3,) operator's estimate of the object position
    active: jax.Array  # () bool


@pytree_dataclass
class MissionLog:
    flight: StepLog
    haptic: HapticLog


@pytree_dataclass
class MissionMetrics:
    """Scalar results of one mission (batched: a leading axis on every leaf).

    ``flight`` holds the control-rate metrics of :class:`cooptele.sim.metrics.Metrics`
    over the flown time (up to completion or failure); ``flight.tracking_performance_m``
    is the paper's (1/t_f) int |x~| dt with ``x~ = x_d - x`` against the haptic reference.
    """

    outcome: jax.Array  # int, Outcome
    completed: jax.Array
    t_f_s: jax.Array  # nan unless completed
    collided: jax.Array
    collision_time_s: jax.Array
    collision_point_m: jax.Array  # (3,)
    collision_com_m: jax.Array  # (3,)
    collision_part: jax.Array  # int, -1
    collision_obstacle: jax.Array  # int, -1
    diverged: jax.Array
    diverged_time_s: jax.Array
    timed_out: jax.Array
    flown_time_s: jax.Array
    min_clearance_m: jax.Array
    final_distance_m: jax.Array
    min_distance_m: jax.Array
    effort_sq_N2s: jax.Array  # int |f_h|^2 dt
    mean_hand_force_N: jax.Array
    mean_feedback_force_N: jax.Array
    max_feedback_force_N: jax.Array
    max_obstacle_force_N: jax.Array
    flight: mx.Metrics
    # Smooth surrogates for the tuner.
    soft_min_clearance_m: jax.Array  # -T logsumexp_t(-d_soft/T) <= min_t d_soft
    loss_clearance: jax.Array  # int relu(margin - d_soft)^2 dt, m^2 s
    smooth_completion: jax.Array  # sigmoid((r_c - final distance) / softness)
    loss_distance: jax.Array  # (1/T) int |p - target| dt, m


# --------------------------------------------------------------------------- one tick


def _select(keep_new, new, old):
    """``jnp.where(keep_new, new, old)`` leaf by leaf (PRNG keys always advance)."""

    def sel(a, b):
        if jax.dtypes.issubdtype(a.dtype, jax.dtypes.prng_key):
            return a
        return jnp.where(keep_new, a, b)

    return jax.tree.map(sel, new, old)


def _tick(params: FlightParams, mp: MissionParams, subject, grasp, rigid, carry: MissionCarry,
          d: mjx.Data, tick, model):
    """One 1 kHz tick on MJX state ``d``: master side, events, then one physics step.

    Returns (data', dev', op', mis', active', HapticLog of this tick).
    """
    dt = params.dt
    env, dev = mp.env, mp.device
    s = observe(d.qpos, d.qvel, grasp.neutral)
    centres, radii, vels, joints = team_spheres(mp, grasp, rigid[0], rigid[1], s)
    obs = op.camera_view(env, s.p, joints)
    ds = carry.dev
    os_, f_h = op.operator_step(subject, carry.op, obs, dv.probe_of(ds), dt)
    c = co.clearance(centres, radii, vels, env)
    v_d = dv.reference_rate(dev, ds)
    terms = fb.feedback_force(mp.feedback, ds.x_m, ds.v_m, c.d, c.n_o, c.v, ds.x_d, v_d, s.p, s.v,
                              dev.force_limit)  # fmt: skip
    ds_new = dv.device_step(dev, ds, f_h, terms.f_c, dt)

    a = carry.mis
    t = tick.astype(radii.dtype) * dt
    dist = so3.safe_norm(s.p - env.target, 1e-12)
    active = carry.active
    hit = active & (c.d <= 0.0)
    done = active & ~hit & (dist < env.completion_radius)
    still = active & ~hit & ~done
    stf = still.astype(radii.dtype)
    T = env.temperature
    nan3 = jnp.full((3,), jnp.nan, radii.dtype)
    mis = a.replace(
        ticks=a.ticks + still.astype(jnp.int32),
        completed=a.completed | done,
        collided=a.collided | hit,
        t_f=jnp.where(done, t, a.t_f),
        t_collision=jnp.where(hit, t, a.t_collision),
        collision_point=jnp.where(hit, centres[c.index], a.collision_point),
        collision_com=jnp.where(hit, s.p, jnp.where(a.collided, a.collision_com, nan3)),
        collision_part=jnp.where(hit, c.index.astype(jnp.int32), a.collision_part),
        collision_obstacle=jnp.where(hit, c.obstacle.astype(jnp.int32), a.collision_obstacle),
        min_clearance=jnp.where(active, jnp.minimum(a.min_clearance, c.d), a.min_clearance),
        lse_clearance=jnp.where(active, jnp.logaddexp(a.lse_clearance, -c.d_soft / T), a.lse_clearance),
        clearance_penalty=a.clearance_penalty + stf * dt * jax.nn.relu(mp.clearance_margin - c.d_soft) ** 2,
        effort_sq=a.effort_sq + stf * dt * jnp.sum(f_h**2),
        effort_abs=a.effort_abs + stf * dt * so3.safe_norm(f_h, 1e-12),
        feedback_abs=a.feedback_abs + stf * dt * so3.safe_norm(terms.f_c, 1e-12),
        feedback_max=jnp.where(still, jnp.maximum(a.feedback_max, so3.safe_norm(terms.f_c, 1e-12)), a.feedback_max),
        obstacle_max=jnp.where(
            still, jnp.maximum(a.obstacle_max, mp.feedback.w_obstacle * so3.safe_norm(terms.f_o, 1e-12)),
            a.obstacle_max),
        dist_int=a.dist_int + stf * dt * dist,
        min_dist=jnp.where(active, jnp.minimum(a.min_dist, dist), a.min_dist),
        dist=jnp.where(active, dist, a.dist),
    )  # fmt: skip
    # Freeze by the state only: the Euler step is a function of (qpos, qvel, ctrl), so the
    # other Data fields of a frozen sample are recomputed from them (and never read).
    d_new = mjx.step(model, d)
    d_next = d_new.replace(qpos=jnp.where(still, d_new.qpos, d.qpos), qvel=jnp.where(still, d_new.qvel, d.qvel),
                           time=jnp.where(still, d_new.time, d.time))
    log = HapticLog(
        x_m=ds.x_m, v_m=ds.v_m, x_d=ds.x_d, v_d=v_d, f_h=f_h, f_m=terms.f_m, f_o=terms.f_o,
        f_e=terms.f_e, f_c=terms.f_c, d=c.d, d_res=terms.d_res, v_o=c.v, part=c.index,
        obstacle=c.obstacle, visible=obs.visible, p_hat=os_.p_hat, active=active,
    )  # fmt: skip
    return d_next, _select(still, ds_new, ds), _select(still, os_, carry.op), mis, still, log


def _period(model, params: FlightParams, mp: MissionParams, subject, grasp: Grasp, rigid,
            carry: MissionCarry, k):
    """Control step k (reference from the device), then ``control_every`` ticks."""
    ce = params.control_every
    d0 = carry.data
    s = observe(d0.qpos, d0.qvel, grasp.neutral)
    eye = jnp.eye(3, dtype=d0.qpos.dtype)
    zero = jnp.zeros(3, d0.qpos.dtype)
    ds = carry.dev
    ref = pose.PoseRef(p=ds.x_d, v=dv.reference_rate(mp.device, ds), R=eye, w=zero)
    thrust, f_w, f_e, info, n_sat, veh_att, prob = loop.control(params, s, ref, carry.f_prev)
    d_ctrl = d0.replace(ctrl=thrust.reshape(-1).astype(d0.ctrl.dtype))

    # All ce ticks in one loop (one trace of the tick); the first tick's physics step gives the
    # qacc used for the applied contact force, and its master side is the period's HapticLog.
    tick0 = k * ce

    def body(j, st):
        d, dev_s, op_s, mis_s, act, qacc0, hlog0 = st
        c = carry.replace(dev=dev_s, op=op_s, mis=mis_s, active=act)
        d, dev_s, op_s, mis_s, act, hlog = _tick(params, mp, subject, grasp, rigid, c, d, tick0 + j, model)
        first = j == 0
        hlog0 = jax.tree.map(lambda a, b: jnp.where(first, a, b), hlog, hlog0)
        return d, dev_s, op_s, mis_s, act, jnp.where(first, d.qacc, qacc0), hlog0

    hlog_shape = jax.eval_shape(lambda: _tick(params, mp, subject, grasp, rigid, carry, d_ctrl, tick0, model)[5])
    hlog_init = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), hlog_shape)
    d_end, dev_end, op_end, mis_end, act_end, qacc1, hlog = jax.lax.fori_loop(
        0, ce, body, (d_ctrl, carry.dev, carry.op, carry.mis, carry.active, d0.qacc, hlog_init))
    f_applied_w = jnp.sum(thrust, -1)[:, None] * s.R_v[:, :, 2]
    f_applied_b = f_applied_w @ s.R
    acc_obj = object_accel(qacc1)  # qacc MuJoCo computed at this state (frozen: stale, unused)
    d_contact = f_applied_b - loop.vehicle_load(params.vehicle.mass, s, acc_obj, grasp.r)
    chi = constraints.margins(f_applied_b, d_contact, grasp, params.vehicle, params.limits)

    e_p, _, _ = pose.pose_errors(s, ref)
    pos_err = so3.safe_norm(e_p, 1e-9)
    att_err = so3.rotation_angle(ref.R.T @ s.R)
    healthy = loop._finite((d_end.qpos, d_end.qvel)) & (pos_err < params.divergence_error)
    diverge = carry.active & ~healthy
    keep = ~diverge
    data = _select(keep, d_end, d0)
    dev_end = _select(keep, dev_end, carry.dev)
    op_end = _select(keep, op_end, carry.op)
    t_c = params.dt * ce
    mis_end = _select(keep, mis_end, carry.mis).replace(
        diverged=carry.mis.diverged | diverge,
        t_diverged=jnp.where(diverge, k * t_c, carry.mis.t_diverged),
    )
    ok = carry.active & healthy  # this period counts in the control-rate metrics
    fl = mx.update(carry.flight, ok, k, pos_err, att_err, chi, n_sat, jnp.max(thrust),
                   info.status != Status.CONVERGED)  # fmt: skip
    fl = fl.replace(diverged_step=jnp.where(diverge, k.astype(jnp.int32), carry.flight.diverged_step))
    new = MissionCarry(
        data=data, f_prev=jnp.where(ok, f_w, carry.f_prev), flight=fl, dev=dev_end, op=op_end,
        mis=mis_end, active=act_end & keep,
    )  # fmt: skip
    flog = StepLog(
        t=k * t_c, p=s.p, rpy=so3.rpy(s.R), v=s.v, p_d=ref.p, pos_err=pos_err, att_err=att_err,
        f_E=f_e, f_alloc=f_w, f_applied=f_applied_w, d_contact=d_contact,
        vehicle_rpy=jax.vmap(so3.rpy)(s.R_v), vehicle_att_err=veh_att, rotor_thrust=thrust, chi=chi,
        saturated=n_sat, alloc_status=info.status, alloc_f_prev=prob.f_prev, alloc_w=prob.w, alloc_u=prob.u,
    )  # fmt: skip
    return new, MissionLog(flight=flog, haptic=hlog)


# --------------------------------------------------------------------------- flight


def mission_start(model: mjx.Model, params: FlightParams, mp: MissionParams, sample: Sample,
                  subject: op.OperatorParams, key):
    """(plant model, true grasp, rigid cover, initial MissionCarry) of one sample.

    ``key``: the operator's PRNG key (raw ``jax.random.PRNGKey`` or typed).
    """
    m, grasp, c0 = loop.start(model, params, sample)
    dtype = c0.data.qpos.dtype
    ds = dv.device_init(mp.device, c0.data.qpos[0:3])
    ds = jax.tree.map(lambda x: x.astype(dtype), ds)
    dist0 = so3.safe_norm(c0.data.qpos[0:3] - mp.env.target, 1e-12)
    carry = MissionCarry(
        data=c0.data, f_prev=c0.f_prev, flight=c0.acc, dev=ds, op=op.operator_init(subject, key),
        mis=_acc_init(dtype, dist0), active=jnp.asarray(True),
    )  # fmt: skip
    return m, grasp, rigid_cover(mp, grasp), carry


def mission_advance(m, params: FlightParams, mp: MissionParams, subject, grasp, rigid,
                    carry: MissionCarry, ks, record: bool = True):
    """Fly control periods ``ks`` (K,): (MissionCarry, MissionLog with leading K, or None)."""

    @jax.checkpoint
    def body(c, k):
        c, log = _period(m, params, mp, subject, grasp, rigid, c, k)
        return c, (log if record else None)

    return jax.lax.scan(body, carry, ks)


def finalize(carry: MissionCarry, params: FlightParams, mp: MissionParams) -> MissionMetrics:
    a = carry.mis
    dt = params.dt
    dtype = a.t_f.dtype
    flown = a.ticks.astype(dtype) * dt
    flown_safe = jnp.maximum(flown, dt)
    timed_out = ~(a.completed | a.collided | a.diverged)
    outcome = jnp.where(a.completed, Outcome.COMPLETED,
                        jnp.where(a.collided, Outcome.COLLIDED,
                                  jnp.where(a.diverged, Outcome.DIVERGED, Outcome.INCOMPLETE)))  # fmt: skip
    T = mp.env.temperature
    return MissionMetrics(
        outcome=outcome.astype(jnp.int32), completed=a.completed, t_f_s=a.t_f, collided=a.collided,
        collision_time_s=a.t_collision, collision_point_m=a.collision_point,
        collision_com_m=a.collision_com, collision_part=a.collision_part,
        collision_obstacle=a.collision_obstacle, diverged=a.diverged, diverged_time_s=a.t_diverged,
        timed_out=timed_out, flown_time_s=flown, min_clearance_m=a.min_clearance,
        final_distance_m=a.dist, min_distance_m=a.min_dist, effort_sq_N2s=a.effort_sq,
        mean_hand_force_N=a.effort_abs / flown_safe, mean_feedback_force_N=a.feedback_abs / flown_safe,
        max_feedback_force_N=a.feedback_max, max_obstacle_force_N=a.obstacle_max,
        flight=mx.finalize(carry.flight, dt * params.control_every),
        soft_min_clearance_m=-T * a.lse_clearance,
        loss_clearance=a.clearance_penalty,
        smooth_completion=jax.nn.sigmoid((mp.env.completion_radius - a.dist) / mp.completion_softness),
        loss_distance=a.dist_int / (mp.periods * params.control_every * dt),
    )  # fmt: skip


def fly_mission(model: mjx.Model, params: FlightParams, mission_params: MissionParams,
                sample: Sample, subject: op.OperatorParams, key, record: bool = True):
    """Fly one teleoperated mission up to ``mission_params.periods`` control periods.

    Returns (MissionMetrics, MissionLog with a leading K axis, or None if not ``record``).
    """
    m, grasp, rigid, carry = mission_start(model, params, mission_params, sample, subject, key)
    ks = jnp.arange(mission_params.periods)
    carry, logs = mission_advance(m, params, mission_params, subject, grasp, rigid, carry, ks, record)
    return finalize(carry, params, mission_params), logs


# --------------------------------------------------------------------------- reports


def log_arrays(log: MissionLog) -> dict:
    """Flat dict of numpy arrays: the StepLog fields (for the Figs 6-8 code) plus the
    haptic ones prefixed ``h_``."""
    out = {k: np.asarray(v) for k, v in log.flight.__dict__.items()}
    out.update({f"h_{k}": np.asarray(v) for k, v in log.haptic.__dict__.items()})
    return out


def metrics_dict(m: MissionMetrics, cfg=None) -> dict:
    """Plain dict of one mission's metrics (names carry units); parts/obstacles named."""
    out = {}
    for k, v in m.__dict__.items():
        if k == "flight":
            out["flight"] = mx.to_dict(v)
            continue
        v = np.asarray(v)
        if v.ndim:
            out[k] = [None if np.isnan(x) else float(x) for x in v]
        elif v.dtype == bool:
            out[k] = bool(v)
        elif v.dtype.kind == "f":
            out[k] = None if np.isnan(v) else float(v)
        else:
            out[k] = int(v)
    out["outcome"] = Outcome(out["outcome"]).name
    if cfg is not None:
        parts, obstacles = part_names(cfg), obstacle_names(cfg)
        out["collision_part"] = parts[out["collision_part"]] if out["collision_part"] >= 0 else None
        out["collision_obstacle"] = (
            obstacles[out["collision_obstacle"]] if out["collision_obstacle"] >= 0 else None
        )
    return out


# --------------------------------------------------------------------------- batches


@pytree_dataclass
class Cohort:
    """A population draw, one row per subject (leading axis N).

    Attributes:
      sample: Sample, contact offsets (N, n, 2) m, uniform in a disc of
        ``contacts.offset_fraction`` x the object size.
      subject: OperatorParams (N, ...).
      key: (N, 2) raw PRNG keys of the operators' noise.
    """

    sample: Sample
    subject: op.OperatorParams
    key: jax.Array


def draw_cohort(cfg, mp: MissionParams, n_subjects: int, seed: int, dtype=None) -> Cohort:
    """N subjects, their contact offsets and noise keys, all from ``seed``."""
    from cooptele.model.geometry import sample_offsets

    dtype = dtype or mp.object_radii.dtype
    pop = cfg.operator.to_params(mp.env)
    k_subj, k_off, k_noise = jax.random.split(jax.random.PRNGKey(seed), 3)
    subject = jax.vmap(op.sample_subject, in_axes=(None, 0))(pop, jax.random.split(k_subj, n_subjects))
    max_off = cfg.contacts.offset_fraction * cfg.object.characteristic_size
    off = jax.vmap(lambda k: sample_offsets(k, cfg.vehicles.count, max_off))(
        jax.random.split(k_off, n_subjects)
    )
    cast = lambda t: jax.tree.map(lambda x: x.astype(dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x, t)  # noqa: E731
    return Cohort(sample=Sample(offsets=off.astype(dtype)), subject=cast(subject),
                  key=jax.random.split(k_noise, n_subjects))  # fmt: skip


def take(tree, idx):
    return jax.tree.map(lambda x: x[idx], tree)


def concat(*trees):
    return jax.tree.map(lambda *xs: jnp.concatenate(xs), *trees)


def stack_feedback(fbps) -> fb.FeedbackParams:
    return jax.tree.map(lambda *xs: jnp.stack(xs), *fbps)


class BatchRunner:
    """jit(vmap) of start/advance/finalize for batches with per-row feedback params.

    ``run`` flies in time segments of ``segment`` control periods and stops early
    once every row has ended (completed, collided or diverged).
    """

    def __init__(self, setup, mp: MissionParams, segment: int = 500):
        self.s, self.mp, self.segment = setup, mp, segment
        axes = mission_axes(mp, feedback=True)
        self._start = jax.jit(jax.vmap(mission_start, in_axes=(None, None, None, 0, 0, 0)))

        def adv(m, params, mpb, subject, grasp, rigid, carry, ks):
            return mission_advance(m, params, mpb, subject, grasp, rigid, carry, ks, record=False)[0]

        m_axes = None  # the plant model is per row (true grasp): batched below
        self._adv = jax.jit(jax.vmap(adv, in_axes=(0, None, axes, 0, 0, 0, 0, None)))
        self._fin = jax.jit(jax.vmap(finalize, in_axes=(0, None, axes)))
        del m_axes

    def run(self, cohort: Cohort, fbp: fb.FeedbackParams, progress=None) -> MissionMetrics:
        """``fbp``: FeedbackParams with a leading axis matching the cohort rows."""
        s, mp = self.s, self.mp
        mpb = mp.replace(feedback=fbp)
        m, grasp, rigid, carry = self._start(s.model, s.params, mp, cohort.sample, cohort.subject, cohort.key)
        for k0 in range(0, mp.periods, self.segment):
            k1 = min(k0 + self.segment, mp.periods)
            carry = self._adv(m, s.params, mpb, cohort.subject, grasp, rigid, carry, jnp.arange(k0, k1))
            if progress is not None:
                progress(k1)
            if not bool(jnp.any(carry.active)):
                if progress is not None:
                    progress(mp.periods)
                break
        return self._fin(carry, s.params, mpb)
