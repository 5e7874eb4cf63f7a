"""Flight metrics, accumulated in the scan carry (so batches need no time series).

Hard metrics are what a report reads; ``loss_*`` terms are smooth versions
of the same quantities for the gradient tuner, and :class:`Smooth` (:func:`smooth`) holds
the smooth surrogates the tuner's objectives read (:mod:`cooptele.tune.objective`).
"""

from __future__ import annotations

import enum

import jax
import jax.numpy as jnp
import numpy as np

from cooptele.allocation.constraints import COUNT, NAMES, UNITS
from cooptele.struct import pytree_dataclass

VIOLATION_TOL = 1e-3  # N or N m: a margin chi above this counts as violated
SUSTAINED_INFEASIBLE_S = 0.5  # s of consecutive INFEASIBLE allocations that make a verdict
POWER = 8  # exponent of the power means that stand in for a max over time (smooth, <= the max)
# Scale of one unit of each constraint unit in the softplus of the margins: a margin chi is
# read as chi / scale, so 1 N of thrust or contact force and 0.1 N m of contact torque
# weigh the same (the torques are forces on the 4 cm disc and 25 cm tool: ~0.1 m levers).
UNIT_SCALE = {"N": 1.0, "N m": 0.1}
ROTOR_SCALE = 0.1  # N, width of the softplus of a rotor's distance past its thrust limits


class Outcome(enum.IntEnum):
    """How a sample ended: one verdict per sample (``Metrics.outcome``, ``MissionMetrics.outcome``).

    TIMED_OUT: a mission still flying at its time limit. COMPLETED: the mission reached its
    target, or the scripted flight flew its reference to the end. COLLIDED: a team part
    touched an obstacle. DIVERGED: the position error left ``flight.divergence_error`` or
    the state went non-finite. INVALID_START: the team started within
    ``environment.start_clearance`` of an obstacle (not counted as a failure).
    INFEASIBLE_ALLOCATION: the wrench was out of the allocator's reach for at least
    ``SUSTAINED_INFEASIBLE_S`` in a row, and the sample did not complete.
    """

    TIMED_OUT = 0
    COMPLETED = 1
    COLLIDED = 2
    DIVERGED = 3
    INVALID_START = 4
    INFEASIBLE_ALLOCATION = 5


@pytree_dataclass
class Accumulator:
    steps: jax.Array  # control steps flown while healthy
    sum_pos_err: jax.Array  # sum |x_tilde| (m)
    sum_pos_err_sq: jax.Array  # sum |x_tilde|^2 (m^2)
    max_pos_err: jax.Array
    max_att_err: jax.Array  # rad
    violations: jax.Array  # (C,) control steps where any vehicle violates chi_j (C constraints of the table)
    worst_margin: jax.Array  # (C,) max over time and vehicles of chi_j
    sum_violation_sq: jax.Array  # sum over steps of sum relu(chi)^2, smooth penalty
    saturated_rotors: jax.Array  # rotor-steps clipped at a thrust limit
    saturated_steps: jax.Array
    max_rotor_thrust: jax.Array
    alloc_not_converged: jax.Array
    infeasible_run: jax.Array  # control steps in a row (so far) with an INFEASIBLE allocation
    max_infeasible_run: jax.Array
    diverged_step: jax.Array  # -1 while healthy
    # smooth surrogates for the tuner (:class:`Smooth`)
    sum_pos_err_pow: jax.Array  # sum |x_tilde|^POWER (m^POWER)
    sum_att_err_pow: jax.Array  # sum angle^POWER (rad^POWER)
    sum_softplus_margin: jax.Array  # sum over steps, vehicles, constraints of softplus(chi / scale)
    sum_rotor_softplus: jax.Array  # sum over steps, rotors of softplus past [rotor_min, rotor_max] / ROTOR_SCALE
    sum_force_rate_sq: jax.Array  # sum |f_k - f_{k-1}|^2 over vehicles (N^2), the allocation's variation
    sum_thrust_pow: jax.Array  # sum (max rotor thrust / rotor_max)^POWER


def init(dtype) -> Accumulator:
    z = jnp.zeros((), dtype)
    i = jnp.zeros((), jnp.int32)
    return Accumulator(
        steps=i, sum_pos_err=z, sum_pos_err_sq=z, max_pos_err=z, max_att_err=z,
        violations=jnp.zeros((COUNT,), jnp.int32), worst_margin=jnp.full((COUNT,), -jnp.inf, dtype),
        sum_violation_sq=z, saturated_rotors=i, saturated_steps=i, max_rotor_thrust=z,
        alloc_not_converged=i, infeasible_run=i, max_infeasible_run=i, diverged_step=jnp.asarray(-1, jnp.int32),
        sum_pos_err_pow=z, sum_att_err_pow=z, sum_softplus_margin=z, sum_rotor_softplus=z, sum_force_rate_sq=z,
        sum_thrust_pow=z,
    )


def margin_scales(dtype):
    """(C,) the scale of each constraint's margin (its unit's :data:`UNIT_SCALE`), order NAMES."""
    return jnp.asarray([UNIT_SCALE[u] for u in UNITS], dtype)


def update(acc: Accumulator, ok, k, pos_err, att_err, chi, n_sat, rotor_max, alloc_bad, infeasible,
           diverge, thrust, rotor_limits, force_rate_sq) -> Accumulator:
    """Fold control step k in where ``ok`` (the sample flies and is healthy); ``infeasible``:
    the allocation was INFEASIBLE; ``diverge`` marks the step at which it diverged;
    ``thrust`` (n, 4) the rotor commands, ``rotor_limits`` their (min, max) N,
    ``force_rate_sq`` |f_k - f_{k-1}|^2 summed over vehicles (N^2)."""
    okf = ok.astype(pos_err.dtype)
    oki = ok.astype(jnp.int32)
    viol = jnp.any(chi > VIOLATION_TOL, axis=0)
    run = jnp.where(ok, jnp.where(infeasible, acc.infeasible_run + 1, 0), acc.infeasible_run)
    new = Accumulator(
        steps=acc.steps + oki,
        sum_pos_err=acc.sum_pos_err + okf * pos_err,
        sum_pos_err_sq=acc.sum_pos_err_sq + okf * pos_err**2,
        max_pos_err=jnp.where(ok, jnp.maximum(acc.max_pos_err, pos_err), acc.max_pos_err),
        max_att_err=jnp.where(ok, jnp.maximum(acc.max_att_err, att_err), acc.max_att_err),
        violations=acc.violations + oki * viol.astype(jnp.int32),
        worst_margin=jnp.where(ok, jnp.maximum(acc.worst_margin, jnp.max(chi, axis=0)), acc.worst_margin),
        sum_violation_sq=acc.sum_violation_sq + okf * jnp.sum(jax.nn.relu(chi) ** 2),
        saturated_rotors=acc.saturated_rotors + oki * n_sat.astype(jnp.int32),
        saturated_steps=acc.saturated_steps + oki * (n_sat > 0).astype(jnp.int32),
        max_rotor_thrust=jnp.where(ok, jnp.maximum(acc.max_rotor_thrust, rotor_max), acc.max_rotor_thrust),
        alloc_not_converged=acc.alloc_not_converged + oki * alloc_bad.astype(jnp.int32),
        infeasible_run=run,
        max_infeasible_run=jnp.maximum(acc.max_infeasible_run, run),
        diverged_step=jnp.where((acc.diverged_step < 0) & diverge, k.astype(jnp.int32), acc.diverged_step),
        sum_pos_err_pow=acc.sum_pos_err_pow + okf * pos_err**POWER,
        sum_att_err_pow=acc.sum_att_err_pow + okf * att_err**POWER,
        sum_softplus_margin=acc.sum_softplus_margin
        + okf * jnp.sum(jax.nn.softplus(chi / margin_scales(chi.dtype))),
        sum_rotor_softplus=acc.sum_rotor_softplus + okf * jnp.sum(
            jax.nn.softplus((thrust - rotor_limits[1]) / ROTOR_SCALE)
            + jax.nn.softplus((rotor_limits[0] - thrust) / ROTOR_SCALE)),
        sum_force_rate_sq=acc.sum_force_rate_sq + okf * force_rate_sq,
        sum_thrust_pow=acc.sum_thrust_pow + okf * (rotor_max / rotor_limits[1]) ** POWER,
    )
    return new


@pytree_dataclass
class Metrics:
    """Scalar metrics of one flight (batched: a leading axis on every leaf)."""

    max_position_error_m: jax.Array
    tracking_performance_m: jax.Array  # (1/t_f) int |x_tilde| dt
    rms_position_error_m: jax.Array
    max_attitude_error_deg: jax.Array
    violation_fraction: jax.Array  # (C,), order constraints.NAMES
    worst_margin: jax.Array  # (C,), N or N m (constraints.UNITS); > 0 means violated somewhere
    saturation_count: jax.Array  # rotor commands clipped
    saturation_fraction: jax.Array  # control steps with any clip
    max_rotor_thrust_N: jax.Array
    allocation_not_converged: jax.Array  # control steps
    max_infeasible_run_s: jax.Array  # longest run of INFEASIBLE allocations, s
    outcome: jax.Array  # int, Outcome: DIVERGED, INFEASIBLE_ALLOCATION or COMPLETED
    diverged: jax.Array  # bool
    diverged_time_s: jax.Array  # nan if healthy
    flown_time_s: jax.Array
    loss_tracking: jax.Array  # mean |x_tilde|^2, m^2, smooth
    loss_violation: jax.Array  # mean sum relu(chi)^2, smooth


def finalize(acc: Accumulator, t_control: float) -> Metrics:
    steps = jnp.maximum(acc.steps, 1).astype(acc.sum_pos_err.dtype)
    diverged = acc.diverged_step >= 0
    return Metrics(
        max_position_error_m=acc.max_pos_err,
        tracking_performance_m=acc.sum_pos_err / steps,
        rms_position_error_m=jnp.sqrt(acc.sum_pos_err_sq / steps),
        max_attitude_error_deg=jnp.rad2deg(acc.max_att_err),
        violation_fraction=acc.violations / steps,
        worst_margin=acc.worst_margin,
        saturation_count=acc.saturated_rotors,
        saturation_fraction=acc.saturated_steps / steps,
        max_rotor_thrust_N=acc.max_rotor_thrust,
        allocation_not_converged=acc.alloc_not_converged,
        max_infeasible_run_s=acc.max_infeasible_run * t_control,
        outcome=jnp.where(diverged, Outcome.DIVERGED,
                          jnp.where(acc.max_infeasible_run * t_control >= SUSTAINED_INFEASIBLE_S,
                                    Outcome.INFEASIBLE_ALLOCATION, Outcome.COMPLETED)).astype(jnp.int32),
        diverged=diverged,
        diverged_time_s=jnp.where(diverged, acc.diverged_step * t_control, jnp.nan),
        flown_time_s=acc.steps * t_control,
        loss_tracking=acc.sum_pos_err_sq / steps,
        loss_violation=acc.sum_violation_sq / steps,
    )


@pytree_dataclass
class Smooth:
    """Smooth surrogates of the flight's hard metrics, per control step flown (the tuner's terms).

    Attributes:
      tracking_m: (1/t_f) int |x~| dt, as ``Metrics.tracking_performance_m``.
      tracking_sq_m2: mean |x~|^2.
      max_position_m: (mean |x~|^POWER)^(1/POWER), a smooth stand-in for the max, <= it.
      max_attitude_rad: the same of the object's attitude error.
      violation: mean over steps of sum over vehicles and constraints of softplus(chi / scale)
        (dimensionless; ~ log 2 per margin at chi = 0, -> chi / scale for a violated one,
        -> 0 but never flat for a satisfied one).
      saturation: mean over steps of sum over rotors of softplus(distance past the rotor limits / ROTOR_SCALE).
      force_rate_N2: mean |f_k - f_{k-1}|^2 summed over vehicles.
      thrust_peak: (mean (max rotor thrust / rotor_max)^POWER)^(1/POWER).
    """

    tracking_m: jax.Array
    tracking_sq_m2: jax.Array
    max_position_m: jax.Array
    max_attitude_rad: jax.Array
    violation: jax.Array
    saturation: jax.Array
    force_rate_N2: jax.Array
    thrust_peak: jax.Array


def _power_mean(s, steps):
    # the POWER-th root of a mean; guarded at 0 so that its gradient stays finite
    return (s / steps + 1e-30) ** (1.0 / POWER)


def smooth(acc: Accumulator) -> Smooth:
    """The smooth surrogates of the steps folded into ``acc``."""
    steps = jnp.maximum(acc.steps, 1).astype(acc.sum_pos_err.dtype)
    return Smooth(
        tracking_m=acc.sum_pos_err / steps, tracking_sq_m2=acc.sum_pos_err_sq / steps,
        max_position_m=_power_mean(acc.sum_pos_err_pow, steps), max_attitude_rad=_power_mean(acc.sum_att_err_pow, steps),
        violation=acc.sum_softplus_margin / steps, saturation=acc.sum_rotor_softplus / steps,
        force_rate_N2=acc.sum_force_rate_sq / steps, thrust_peak=_power_mean(acc.sum_thrust_pow, steps),
    )  # fmt: skip


def to_dict(m: Metrics) -> dict:
    """Plain, named-with-units dict of a single flight's metrics (for metrics.json)."""
    out = {}
    for k, v in m.__dict__.items():
        v = np.asarray(v)
        if k in ("violation_fraction", "worst_margin"):
            out[k] = {n: {"value": float(x), "unit": "fraction" if k == "violation_fraction" else u}
                      for n, u, x in zip(NAMES, UNITS, v)}
        elif k == "outcome":
            out[k] = Outcome(int(v)).name
        elif v.dtype == bool:
            out[k] = bool(v)
        else:
            out[k] = float(v) if v.dtype.kind == "f" else int(v)
    if np.isnan(out.get("diverged_time_s", 0.0)):
        out["diverged_time_s"] = None
    return out
