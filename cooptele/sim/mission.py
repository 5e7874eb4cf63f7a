"""The teleoperated mission of Sec. IV for ONE sample: operator -> haptic device ->
reference -> team, with haptic feedback, obstacle clearance and mission outcome.

The mission is the episode of :mod:`cooptele.sim.episode` with the
:class:`OperatorSource` as its reference source: at every physics tick (1 kHz, the
paper's haptic loop) the operator acts on the haptic device and the feedback (21)-(26)
is computed on the true state of that tick; every control period the device's
integrated, scaled probe position is the team's pose reference x_d, with v_d = k x_m
and zero orientation.

A sample ends (its whole state frozen with ``jnp.where``; the batch goes on) when
any team sphere touches an obstacle (``d <= 0``: FAILED, with time, part, obstacle and
place), when the object CoM comes within ``completion_radius`` of the target
(COMPLETED, ``t_f``), or when it diverges (as in the scripted flight). What is still
flying at the time limit (``periods`` control periods) is TIMED_OUT; a team that starts
within ``environment.start_clearance`` of an obstacle is an INVALID_START and does not fly.

Feedback on/off is the traced weights of :class:`FeedbackParams`, so one ``vmap``
holds both arms of a study. Written for one sample: batch with
``jax.vmap(fly_mission, in_axes=(None, None, mission_axes(...), 0, 0, 0))``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from cooptele import so3
from cooptele._engine import mjx
from cooptele.control import pose
from cooptele.master import device as dv
from cooptele.master import feedback as fb
from cooptele.master import operator as op
from cooptele.model.geometry import Grasp
from cooptele.model.params import CHANNEL_BUFFER, FlightParams, PlantParams
from cooptele.model.state import TeamState, observe
from cooptele.scenario import collision as co
from cooptele.sim import delay, episode
from cooptele.sim import metrics as mx
from cooptele.sim.episode import Carry, Episode, StepLog, select
from cooptele.sim.metrics import Outcome
from cooptele.sim.plant import Sample
from cooptele.sim.team_cover import (  # noqa: F401  (part of the mission's API)
    ROTOR_HUB_Z, TOOL_ROD_RADIUS, TOOL_SPHERES, obstacle_names, object_cover, part_names, rigid_cover, team_spheres,
    vehicle_cover,
)
from cooptele.struct import pytree_dataclass, static_field

LINK_STREAM = 7  # fold_in tag of the channel's key (from the operator's)


def truth_of(data, grasp: Grasp) -> TeamState:
    """The true team state of the plant's MJX state ``data``."""
    return observe(data.qpos, data.qvel, grasp.neutral)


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


def mission_params(cfg, time_limit: float | None = None, dtype=None) -> MissionParams:
    """MissionParams of a validated config; ``time_limit`` s defaults to ``flight.duration``."""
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


def information_off(fbp: fb.FeedbackParams) -> fb.FeedbackParams:
    """The study's feedback-off arm: the obstacle (24)-(25) and tracking (26) forces off,
    the device's centring spring (22) kept (docs/modeling.md, "The study's arms")."""
    z = jnp.zeros_like(fbp.w_obstacle)
    return fbp.replace(w_obstacle=z, w_tracking=z)


def mission_axes(mp: MissionParams, feedback: bool = True):
    """``in_axes`` for ``mp`` with only its feedback params batched (or nothing)."""
    return MissionParams(
        device=None, feedback=0 if feedback else None, env=None, object_centres=None,
        object_radii=None, hubs=None, hub_radii=None, clearance_margin=None,
        completion_softness=None, periods=mp.periods,
    )  # fmt: skip


# --------------------------------------------------------------------------- state


@pytree_dataclass
class MissionAcc:
    """Mission outcome and 1 kHz integrals, accumulated in the carry.

    Attributes:
      ticks: ()  int, haptic ticks flown while active.
      invalid_start: ()  bool, the team started within ``env.start_clearance`` of an obstacle.
      start_clearance: ()  m, the team's clearance at t = 0.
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
    invalid_start: jax.Array
    start_clearance: jax.Array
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


def _acc_init(dtype, dist0, d0, env) -> MissionAcc:
    z = jnp.zeros((), dtype)
    nan = jnp.full((), jnp.nan, dtype)
    f, m1 = jnp.asarray(False), jnp.asarray(-1, jnp.int32)
    return MissionAcc(
        ticks=jnp.zeros((), jnp.int32), invalid_start=d0 < env.start_clearance, start_clearance=d0,
        completed=f, collided=f, diverged=f, t_f=nan,
        t_collision=nan, collision_point=jnp.full((3,), jnp.nan, dtype),
        collision_com=jnp.full((3,), jnp.nan, dtype), collision_part=m1, collision_obstacle=m1,
        t_diverged=nan, min_clearance=jnp.full((), jnp.inf, dtype),
        lse_clearance=jnp.full((), -1e6, dtype), clearance_penalty=z, effort_sq=z, effort_abs=z,
        feedback_abs=z, feedback_max=z, obstacle_max=z, dist_int=z, min_dist=dist0, dist=dist0,
    )  # fmt: skip


@pytree_dataclass
class MissionState:
    """The operator source's state, carried by the episode.

    Attributes:
      dev: DeviceState of the haptic device (7).
      op: OperatorState of the surrogate operator.
      mis: MissionAcc, the mission's outcome and 1 kHz integrals.
      fwd: master -> slave Channel of the reference (x_d, v_d).
      bwd: slave -> master Channel of what the feedback needs (:func:`_slave_packet`).
      x_ref: (6,) the reference (x_d, v_d) the slave holds.
    """

    dev: dv.DeviceState
    op: op.OperatorState
    mis: MissionAcc
    fwd: delay.Channel
    bwd: delay.Channel
    x_ref: jax.Array


def _slave_packet(c, s: TeamState):
    """What the slave sends back each tick (11,): clearance d, its normal n_o (3,), the
    approach speed v_o, the object's position (3,) and velocity (3,)."""
    return jnp.concatenate([c.d[None], c.n_o, c.v[None], s.p, s.v])


def _master_packet(dev, ds):
    """What the master sends each tick (6,): the reference x_d and v_d."""
    return jnp.concatenate([ds.x_d, dv.reference_rate(dev, ds)])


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
    invalid_start: jax.Array  # bool: started within env.start_clearance of an obstacle; did not fly
    start_clearance_m: jax.Array  # clearance of the team at t = 0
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


# --------------------------------------------------------------------------- the source


@pytree_dataclass
class OperatorSource:
    """The reference source of the teleoperated mission (see :mod:`cooptele.sim.episode`):
    a surrogate operator on the haptic device; x_d is the device's integrated, scaled probe
    position, v_d = k x_m, orientation zero.

    Every physics tick (1 kHz, the paper's haptic loop), on the true state of that tick:
    the team's sphere cover is posed, the camera renders it, the operator acts on the
    probe, the clearance to the box and the ground is taken; the slave sends clearance and
    object motion over the backward channel, the feedback (21)-(26) is computed on what
    the master received, the device (7) is stepped and its reference goes over the forward
    channel (delay, jitter, loss: :func:`cooptele.sim.delay.channel_step`). A sphere
    touching an obstacle ends the sample (COLLIDED), the object CoM within
    ``completion_radius`` of the target too (COMPLETED).

    Attributes:
      mp: MissionParams.
      subject: OperatorParams of this sample's operator.
      grasp: the true Grasp (the team cover's vehicle joints).
      rigid_c, rigid_r: object-frame sphere cover of the object and tool rods (true grasp).
      link: PlantParams (its channel fields: switch, delays in ticks, loss).
      link_key: the channel's PRNG key (raw or typed, as the operator's).
      dt: static, the physics (haptic) step, s.
      control_every: static, physics steps per control period.
    """

    mp: MissionParams
    subject: op.OperatorParams
    grasp: Grasp
    rigid_c: jax.Array
    rigid_r: jax.Array
    link: PlantParams
    link_key: jax.Array
    dt: float = static_field()
    control_every: int = static_field()

    def ready(self, state: MissionState):
        return ~state.mis.invalid_start

    def reference(self, state: MissionState, xs):
        dtype = state.x_ref.dtype
        return pose.PoseRef(p=state.x_ref[:3], v=state.x_ref[3:], R=jnp.eye(3, dtype=dtype), w=jnp.zeros(3, dtype))

    def tick(self, state: MissionState, data, s: TeamState, tick, active):
        """One tick on the true state ``s``: (state', still flying, HapticLog)."""
        mp, subject, dt = self.mp, self.subject, self.dt
        env, dev = mp.env, mp.device
        centres, radii, vels, joints = team_spheres(mp, self.grasp, self.rigid_c, self.rigid_r, s)
        obs = op.camera_view(env, s.p, joints)
        c = co.clearance(centres, radii, vels, env)
        dist = so3.safe_norm(s.p - env.target, 1e-12)
        hit = active & (c.d <= 0.0)
        done = active & ~hit & (dist < env.completion_radius)
        still = active & ~hit & ~done
        # The ring buffers (the percept delay, both channels) are written in place only
        # while the sample flies; the rest of a finished sample's master side is held below.
        ds = state.dev
        os_, f_h = op.operator_step(subject, state.op, obs, dv.probe_of(ds), dt, tick, write=still)
        v_d = dv.reference_rate(dev, ds)
        ln = self.link
        on = ln.on_channel > 0.5
        ch_d, ch_j = ln.channel_delay.astype(jnp.int32), ln.channel_jitter.astype(jnp.int32)
        k_b, k_f = jax.random.split(jax.random.fold_in(self.link_key, tick))
        bwd, got = delay.channel_step(state.bwd, _slave_packet(c, s), tick, ch_d, ch_j,
                                      ln.channel_loss, k_b, on, write=still)  # fmt: skip
        terms = fb.feedback_force(mp.feedback, ds.x_m, ds.v_m, got[0], got[1:4], got[4], ds.x_d, v_d,
                                  got[5:8], got[8:11], dev.force_limit)  # fmt: skip
        ds_new = dv.device_step(dev, ds, f_h, terms.f_c, dt)
        fwd, x_ref = delay.channel_step(state.fwd, _master_packet(dev, ds_new), tick, ch_d, ch_j,
                                        ln.channel_loss, k_f, on, write=still)  # fmt: skip

        a = state.mis
        t = tick.astype(radii.dtype) * dt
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
            feedback_max=jnp.where(still, jnp.maximum(a.feedback_max, so3.safe_norm(terms.f_c, 1e-12)),
                                   a.feedback_max),
            obstacle_max=jnp.where(
                still, jnp.maximum(a.obstacle_max, mp.feedback.w_obstacle * so3.safe_norm(terms.f_o, 1e-12)),
                a.obstacle_max),
            dist_int=a.dist_int + stf * dt * dist,
            min_dist=jnp.where(active, jnp.minimum(a.min_dist, dist), a.min_dist),
            dist=jnp.where(active, dist, a.dist),
        )  # fmt: skip
        log = HapticLog(
            x_m=ds.x_m, v_m=ds.v_m, x_d=ds.x_d, v_d=v_d, f_h=f_h, f_m=terms.f_m, f_o=terms.f_o,
            f_e=terms.f_e, f_c=terms.f_c, d=c.d, d_res=terms.d_res, v_o=c.v, part=c.index,
            obstacle=c.obstacle, visible=obs.visible, p_hat=os_.p_hat, active=active,
        )  # fmt: skip
        held_op = select(still, os_.replace(delay=None), state.op.replace(delay=None)).replace(delay=os_.delay)
        new = MissionState(dev=select(still, ds_new, ds), op=held_op, mis=mis, fwd=fwd, bwd=bwd,
                           x_ref=jnp.where(still, x_ref, state.x_ref))  # fmt: skip
        return new, still, log

    def end_period(self, before: MissionState, after: MissionState, keep, diverge, k):
        """A diverged sample keeps its master side at the last healthy period and is flagged.

        Its ring buffers stay as they are: it never flies again, so nothing reads them, and
        a select of whole buffers every period would cost more than the rest of the state."""
        kept = _with_rings(select(keep, _with_rings(after, None), _with_rings(before, None)), after)
        t_c = k * self.dt * self.control_every
        mis = kept.mis.replace(diverged=before.mis.diverged | diverge,
                               t_diverged=jnp.where(diverge, t_c, before.mis.t_diverged))
        return kept.replace(mis=mis)


def _with_rings(state: MissionState, rings_of: MissionState | None) -> MissionState:
    """``state`` with the ring buffers (percept delay line, both channels' slots) of
    ``rings_of`` (None: without them)."""
    r = rings_of
    return state.replace(
        op=state.op.replace(delay=None if r is None else r.op.delay),
        fwd=state.fwd.replace(buf=None, sent=None, arrive=None) if r is None else
        state.fwd.replace(buf=r.fwd.buf, sent=r.fwd.sent, arrive=r.fwd.arrive),
        bwd=state.bwd.replace(buf=None, sent=None, arrive=None) if r is None else
        state.bwd.replace(buf=r.bwd.buf, sent=r.bwd.sent, arrive=r.bwd.arrive),
    )  # fmt: skip


# --------------------------------------------------------------------------- flight


def mission_start(model: mjx.Model, params: FlightParams, mp: MissionParams, sample: Sample,
                  subject: op.OperatorParams, key):
    """(Episode, initial Carry) of one sample's mission.

    ``key``: the operator's PRNG key (raw ``jax.random.PRNGKey`` or typed).
    """

    def make_source(grasp, data):
        dtype = data.qpos.dtype
        ds = jax.tree.map(lambda x: x.astype(dtype), dv.device_init(mp.device, data.qpos[0:3]))
        dist0 = so3.safe_norm(data.qpos[0:3] - mp.env.target, 1e-12)
        rc, rr = rigid_cover(mp, grasp)
        centres, radii, vels, _ = team_spheres(mp, grasp, rc, rr, truth_of(data, grasp))
        s0 = truth_of(data, grasp)
        c0 = co.clearance(centres, radii, vels, mp.env)
        link_key = jax.random.fold_in(key, LINK_STREAM)
        source = OperatorSource(mp=mp, subject=subject, grasp=grasp, rigid_c=rc, rigid_r=rr, link=params.plant,
                                link_key=link_key, dt=params.dt, control_every=params.control_every)
        m0 = _master_packet(mp.device, ds)
        return source, MissionState(
            dev=ds, op=op.operator_init(subject, key), mis=_acc_init(dtype, dist0, c0.d, mp.env),
            fwd=delay.channel_init(m0, CHANNEL_BUFFER), bwd=delay.channel_init(_slave_packet(c0, s0), CHANNEL_BUFFER),
            x_ref=m0)  # fmt: skip

    return episode.begin(model, params, sample, make_source)


def mission_advance(ep: Episode, carry: Carry, ks, record: bool = True):
    """Fly control periods ``ks`` (K,): (Carry, MissionLog with leading K, or None)."""
    carry, logs = episode.advance(ep, carry, ks, None, record)
    return carry, (MissionLog(flight=logs[0], haptic=logs[1]) if record else None)


def finalize(carry: Carry, params: FlightParams, mp: MissionParams) -> MissionMetrics:
    a = carry.source.mis
    dt = params.dt
    dtype = a.t_f.dtype
    flown = a.ticks.astype(dtype) * dt
    flown_safe = jnp.maximum(flown, dt)
    timed_out = ~(a.completed | a.collided | a.diverged | a.invalid_start)
    sustained = carry.acc.max_infeasible_run * params.dt * params.control_every >= mx.SUSTAINED_INFEASIBLE_S
    outcome = jnp.select(
        [a.invalid_start, a.completed, a.collided, a.diverged, sustained],
        [Outcome.INVALID_START, Outcome.COMPLETED, Outcome.COLLIDED, Outcome.DIVERGED, Outcome.INFEASIBLE_ALLOCATION],
        Outcome.TIMED_OUT)
    T = mp.env.temperature
    return MissionMetrics(
        outcome=outcome.astype(jnp.int32), completed=a.completed, t_f_s=a.t_f, collided=a.collided,
        collision_time_s=a.t_collision, collision_point_m=a.collision_point,
        collision_com_m=a.collision_com, collision_part=a.collision_part,
        collision_obstacle=a.collision_obstacle, diverged=a.diverged, diverged_time_s=a.t_diverged,
        timed_out=timed_out, invalid_start=a.invalid_start, start_clearance_m=a.start_clearance,
        flown_time_s=flown, min_clearance_m=a.min_clearance,
        final_distance_m=a.dist, min_distance_m=a.min_dist, effort_sq_N2s=a.effort_sq,
        mean_hand_force_N=a.effort_abs / flown_safe, mean_feedback_force_N=a.feedback_abs / flown_safe,
        max_feedback_force_N=a.feedback_max, max_obstacle_force_N=a.obstacle_max,
        flight=episode.metrics(carry, params),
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
    ep, carry = mission_start(model, params, mission_params, sample, subject, key)
    carry, logs = mission_advance(ep, carry, jnp.arange(mission_params.periods), record)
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
