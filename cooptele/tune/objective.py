"""The tuner's objective: terms over one window of each Monte Carlo sample, weighted, then
aggregated over the samples (mean or a risk measure).

Each term is declared once in :data:`TERMS`: its smooth surrogate (what the gradient
reads, from :class:`WindowStats`) and its hard metric (what the validation flights report,
from one row of ``validation.parquet``). docs/modeling.md, "The gain tuner", says why each
surrogate is the one it is.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from cooptele.allocation.constraints import NAMES
from cooptele.sim import metrics as mx
from cooptele.struct import pytree_dataclass


@pytree_dataclass
class WindowStats:
    """What one sample's window leaves for the objective (batched: a leading axis).

    Attributes:
      smooth: :class:`cooptele.sim.metrics.Smooth` of the window's control steps.
      completion: () mission: 1 - sigmoid((r_c - distance to target at the window's end) / softness).
      distance: () m, mission: mean distance of the object to the target over the window.
      clearance: () m^2 s, mission: int relu(margin - soft clearance)^2 dt over the window.
      unflown: () the fraction of the window's control steps the sample did not fly because it
        had diverged or collided (a completed mission is not counted).
    """

    smooth: mx.Smooth
    completion: jax.Array
    distance: jax.Array
    clearance: jax.Array
    unflown: jax.Array


@dataclasses.dataclass(frozen=True)
class Term:
    unit: str
    doc: str
    smooth: Callable  # WindowStats (batched) -> (B,)
    hard: Callable  # validation frame (pandas) -> (N,) numpy
    mission: bool = False  # only in mode: mission


def _col(frame, name):
    """A flight metric's column, scripted (``name``) or mission (``flight.name``)."""
    return np.asarray(frame[name] if name in frame else frame[f"flight.{name}"], float)


def _violations(frame):
    cols = [f"violation_fraction.{n}" for n in NAMES]
    if cols[0] not in frame:
        cols = [f"flight.{c}" for c in cols]
    return np.asarray(frame[cols], float).sum(axis=1)


TERMS: dict[str, Term] = {
    "tracking": Term("m", "(1/t_f) int |x~| dt, the paper's tracking performance",
                     lambda w: w.smooth.tracking_m, lambda f: _col(f, "tracking_performance_m")),
    "tracking_sq": Term("m^2", "mean |x~|^2", lambda w: w.smooth.tracking_sq_m2,
                        lambda f: _col(f, "rms_position_error_m") ** 2),
    "max_position": Term("m", "power mean (p = 8) of |x~| over time; validation: the max",
                         lambda w: w.smooth.max_position_m, lambda f: _col(f, "max_position_error_m")),
    "max_attitude": Term("rad", "power mean (p = 8) of the object's attitude error; validation: the max",
                         lambda w: w.smooth.max_attitude_rad, lambda f: np.radians(_col(f, "max_attitude_error_deg"))),
    "violation": Term("1", "mean over steps of sum softplus(chi / scale) of the 8 margins of (13); "
                      "validation: the summed fractions of control steps each constraint is violated",
                      lambda w: w.smooth.violation, _violations),
    "saturation": Term("1", "mean over steps of sum softplus over the rotors past their limits; "
                       "validation: the fraction of steps with a clipped rotor",
                       lambda w: w.smooth.saturation, lambda f: _col(f, "saturation_fraction")),
    "force_rate": Term("N^2", "mean |f_k - f_{k-1}|^2 of the allocation (effort: resists gain inflation)",
                       lambda w: w.smooth.force_rate_N2, lambda f: _col(f, "smooth.force_rate_N2")),
    "thrust_peak": Term("1", "power mean (p = 8) of the largest rotor thrust / its limit; validation: the max",
                        lambda w: w.smooth.thrust_peak, lambda f: np.asarray(f["thrust_peak_ratio"], float)),
    # Without it a diverged sample, frozen and flying no step, would add 0 to every term of
    # the window: a black-box search would find gains that diverge early. Piecewise
    # constant in the gains (no gradient); the gradient's guard is the smooth terms.
    "unflown": Term("1", "fraction of the window not flown (diverged or collided); validation: failed",
                    lambda w: w.unflown, lambda f: np.asarray(f["failed"], float)),
    "completion": Term("1", "1 - smooth completion at the window's end; validation: not completed",
                       lambda w: w.completion, lambda f: 1.0 - np.asarray(f["completed"], float), mission=True),
    "distance": Term("m", "mean distance to the target over the window; validation: the final distance",
                     lambda w: w.distance, lambda f: np.asarray(f["final_distance_m"], float), mission=True),
    "clearance": Term("m^2 s", "int relu(margin - soft clearance)^2 dt; validation: (margin - min clearance)_+",
                      lambda w: w.clearance, lambda f: np.asarray(f["clearance_shortfall_m"], float), mission=True),
}
MISSION_TERMS = frozenset(n for n, t in TERMS.items() if t.mission)
TERM_NAMES = tuple(TERMS)


def per_sample(stats: WindowStats, weights) -> tuple[jax.Array, dict]:
    """(J (B,), {term: (B,)}): every term of the registry and their weighted sum
    (``weights`` (T,) in :data:`TERM_NAMES` order; a traced argument, so tune files that
    differ only in weights share one compiled program)."""
    values = {n: t.smooth(stats) for n, t in TERMS.items()}
    j = sum(weights[i] * values[n] for i, n in enumerate(TERM_NAMES))
    return j, values


def weight_vector(terms: dict, dtype) -> jnp.ndarray:
    return jnp.asarray([float(terms.get(n, 0.0)) for n in TERM_NAMES], dtype)


def _worst(j, m):
    return jnp.mean(jax.lax.top_k(j, m)[0])


AGGREGATES: dict[str, Callable] = {
    "mean": lambda j, spec: jnp.mean(j),
    # CVaR at level a: the mean of the worst ceil((1 - a) B) samples (Rockafellar-Uryasev on an empirical set)
    "cvar": lambda j, spec: _worst(j, max(1, math.ceil((1 - spec.level) * j.shape[0] - 1e-9))),
    "worst_k": lambda j, spec: _worst(j, min(spec.k, j.shape[0])),
}


def aggregate(j, spec) -> jax.Array:
    return AGGREGATES[spec.kind](j, spec)


def aggregate_np(j: np.ndarray, spec) -> float:
    """The same aggregate of numbers (validation, black-box bookkeeping)."""
    j = np.sort(np.asarray(j, float))[::-1]
    if spec.kind == "mean":
        return float(j.mean())
    m = max(1, math.ceil((1 - spec.level) * len(j) - 1e-9)) if spec.kind == "cvar" else min(spec.k, len(j))
    return float(j[:m].mean())


def hard_score(frame, spec) -> np.ndarray:
    """(N,) the objective's weighted hard metrics of each validation sample."""
    return sum(w * TERMS[n].hard(frame) for n, w in spec.terms.items() if w)
