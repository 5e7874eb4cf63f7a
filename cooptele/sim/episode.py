"""One episode of the team, for ONE sample: a control period, repeated in one ``lax.scan``.

Every use flies this loop: the scripted flight (:mod:`cooptele.sim.loop`), the
teleoperated mission (:mod:`cooptele.sim.mission`), batch sweeps (``jax.vmap`` of
either) and the tuner (``jax.grad`` through it). What differs is plugged in:

* the **reference source** gives the pose reference x_d at each control step and may
  act at every physics tick (the haptic master and its operator do; a scripted path
  does not). It is a pytree with three pure methods::

      ready(state) -> bool                                 # may the sample start (a valid start)?
      reference(state, xs) -> PoseRef                      # at the control step
      tick(state, data, truth, tick, active) -> (state, still, log)   # every physics step
      end_period(before, after, keep, diverge, k) -> state  # once per period

  ``still`` is False once the source ends the sample (completed, collided); the
  plant then stays frozen. ``log`` is what the first tick of a period records.
* the **plant** (:mod:`cooptele.sim.plant`): ``init``, ``sense``, ``command``,
  ``tick`` and ``truth`` of the MJX team as the sample really is (true grasp, object,
  rotors), with the actuator, joint and sensing effects between it and the controllers.

A period (``control_every`` physics steps, 10 ms): sense (the estimate), control (8) ->
(16) -> (17)-(20) -> mixer (:mod:`cooptele.control.chain`), hold the rotor set points
over the ticks, then the margins chi (13) on what the rotors produced, the errors on
the true state, the divergence test and the metrics (accumulated in the carry, so
batches need no time series). A diverged sample is frozen and flagged, never NaN: the
batch goes on.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp

from cooptele import so3
from cooptele._engine import mjx
from cooptele.allocation import constraints
from cooptele.allocation.problem import Status
from cooptele.control import chain
from cooptele.model.geometry import Grasp
from cooptele.model.params import FlightParams
from cooptele.model.state import object_accel
from cooptele.sim import metrics as mx
from cooptele.sim import plant
from cooptele.struct import pytree_dataclass


@pytree_dataclass
class Episode:
    """What stays fixed over one sample's episode.

    Attributes:
      model: the MJX model of the sample's true team (:func:`plant.plant_model`).
      params: FlightParams (traced gains, limits, the nominal team the controllers know).
      truth: the sample's plant.Truth (its true grasp, object and rotors).
      source: the reference source (a pytree; see the module docstring).
    """

    model: mjx.Model
    params: FlightParams
    truth: plant.Truth
    source: Any

    @property
    def grasp(self) -> Grasp:
        """The sample's true grasp."""
        return self.truth.grasp


@pytree_dataclass
class Carry:
    """Named scan carry of one control period.

    Attributes:
      plant: the plant's state (MJX data, rotors, ESC line, estimator).
      f_prev: (n, 3) N world, the last allocation f_{k-1}.
      acc: control-rate metrics (:class:`cooptele.sim.metrics.Accumulator`).
      source: the reference source's state.
      active: () bool, still flying (not diverged, not ended by the source).
    """

    plant: plant.PlantState
    f_prev: jax.Array
    acc: mx.Accumulator
    source: Any
    active: jax.Array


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
    rotor_thrust: jax.Array  # (n, 4) N, produced at the period's first tick
    chi: jax.Array  # (n, 8) margins of (13)
    saturated: jax.Array  # rotors clipped this step
    alloc_status: jax.Array
    # the allocation problem (16) of this step (object frame), so that it can be re-solved
    # offline (tests compare the solver on these against a reference conic solver)
    alloc_f_prev: jax.Array  # (n, 3) f_{k-1}
    alloc_w: jax.Array  # (n, 3) predicted vehicle load
    alloc_u: jax.Array  # (n, 3) unit directions of the linearised lower thrust bound


SERIES_FIELDS = tuple(f.name for f in dataclasses.fields(StepLog))  # what a sweep can keep over time


def select(keep_new, new, old):
    """``jnp.where(keep_new, new, old)`` leaf by leaf (PRNG keys always advance)."""

    def sel(a, b):
        if jax.dtypes.issubdtype(a.dtype, jax.dtypes.prng_key):
            return a
        return jnp.where(keep_new, a, b)

    return jax.tree.map(sel, new, old)


def _finite(tree):
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]))


def begin(model: mjx.Model, params: FlightParams, sample: plant.Sample, make_source):
    """(Episode, initial Carry) of one sample.

    ``make_source(grasp, data) -> (source, source_state)`` builds the reference source
    once the true grasp and the plant's initial state are known."""
    tr = plant.draw_truth(params, sample)
    m = plant.plant_model(model, params, tr)
    ps = plant.init(m, params, tr)
    source, src_state = make_source(tr.grasp, ps.data)
    carry = Carry(plant=ps, f_prev=chain.hover_allocation(params, plant.truth(ps, tr.grasp)),
                  acc=mx.init(ps.data.qpos.dtype), source=src_state, active=jnp.asarray(source.ready(src_state)))
    return Episode(model=m, params=params, truth=tr, source=source), carry


def period(ep: Episode, carry: Carry, k, xs):
    """Control step k, then ``control_every`` physics ticks under zero-order hold.

    Returns (Carry, (StepLog, the source's log of the period's first tick))."""
    params, src, tr = ep.params, ep.source, ep.truth
    grasp = tr.grasp
    ce = params.control_every
    p0, seen = plant.sense(params, tr, carry.plant, k)
    s = plant.truth(p0, grasp)
    ref = src.reference(carry.source, xs)
    cmd = chain.control(params, seen, ref, carry.f_prev)
    tick0 = k * ce

    def tick(j, st):
        ps, ss, active, qacc0, thrust0, log0 = st
        ss, still, log = src.tick(ss, ps.data, plant.truth(ps, grasp), tick0 + j, active)
        p_new = plant.tick(ep.model, params, tr, ps)
        first = j == 0
        log0 = jax.tree.map(lambda a, b: jnp.where(first, a, b), log, log0)
        return (plant.freeze(still, p_new, ps), ss, still, jnp.where(first, p_new.data.qacc, qacc0),
                jnp.where(first, plant.produced_thrust(params, tr, p_new), thrust0), log0)

    p_cmd = plant.command(p0, cmd.thrust)
    log_shape = jax.eval_shape(lambda: src.tick(carry.source, p_cmd.data, s, tick0, carry.active)[2])
    log_init = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), log_shape)
    # All ticks in one loop (one trace of the physics step); the first tick's qacc gives the
    # contact force that was applied.
    p_end, src_end, act_end, qacc1, produced, tick_log = jax.lax.fori_loop(
        0, ce, tick, (p_cmd, carry.source, carry.active, p0.data.qacc, cmd.thrust, log_init))

    # Margins on what was applied: the thrust the rotors produced at the first sub-step and
    # the contact force from the object acceleration MuJoCo computed there (its qacc), on
    # the true state and grasp.
    f_applied_w = jnp.sum(produced, -1)[:, None] * s.R_v[:, :, 2]
    f_applied_b = f_applied_w @ s.R
    d_contact = f_applied_b - chain.vehicle_load(params.vehicle.mass, s, object_accel(qacc1), grasp.r)
    chi = constraints.margins(f_applied_b, d_contact, grasp, params.vehicle, params.limits)

    e_p = ref.p - s.p
    pos_err = so3.safe_norm(e_p, 1e-9)  # finite gradient at zero error
    att_err = so3.rotation_angle(ref.R.T @ s.R)
    d_end = p_end.data
    healthy = _finite((d_end.qpos, d_end.qvel)) & (pos_err < params.divergence_error)
    diverge = carry.active & ~healthy
    keep = ~diverge  # a diverged sample's state stays at the last healthy step
    ok = carry.active & healthy  # this period counts in the control-rate metrics
    acc = mx.update(carry.acc, ok, k, pos_err, att_err, chi, cmd.saturated, jnp.max(cmd.thrust),
                    cmd.info.status != Status.CONVERGED, cmd.info.status == Status.INFEASIBLE, diverge,
                    cmd.thrust, (params.vehicle.rotor_min, params.vehicle.rotor_max),
                    jnp.sum((cmd.f_world - carry.f_prev) ** 2))
    new = Carry(plant=select(keep, p_end, p0), f_prev=jnp.where(ok, cmd.f_world, carry.f_prev), acc=acc,
                source=src.end_period(carry.source, src_end, keep, diverge, k), active=act_end & keep)
    log = StepLog(
        t=k * params.dt * ce, p=s.p, rpy=so3.rpy(s.R), v=s.v, p_d=ref.p, pos_err=pos_err, att_err=att_err,
        f_E=cmd.f_E, f_alloc=cmd.f_world, f_applied=f_applied_w, d_contact=d_contact,
        vehicle_rpy=jax.vmap(so3.rpy)(s.R_v), vehicle_att_err=cmd.vehicle_att_err, rotor_thrust=produced,
        chi=chi, saturated=cmd.saturated, alloc_status=cmd.info.status, alloc_f_prev=cmd.problem.f_prev,
        alloc_w=cmd.problem.w, alloc_u=cmd.problem.u,
    )  # fmt: skip
    return new, (log, tick_log)


def advance(ep: Episode, carry: Carry, ks, xs=None, record: bool = True):
    """Periods ``ks`` (K,) with source inputs ``xs`` (leading axis K, or None), one
    ``lax.scan`` with ``jax.checkpoint`` per period (reverse mode stores one carry per
    period). Returns (Carry, (StepLog, tick log) with a leading K axis, or None)."""

    @jax.checkpoint
    def body(c, kx):
        c, log = period(ep, c, *kx)
        return c, (log if record else None)

    return jax.lax.scan(body, carry, (ks, xs))


def metrics(carry: Carry, params: FlightParams) -> mx.Metrics:
    """The control-rate metrics of the periods flown."""
    return mx.finalize(carry.acc, params.dt * params.control_every)
