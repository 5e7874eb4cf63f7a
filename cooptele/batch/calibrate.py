"""Calibrating the surrogate-operator population to one arm of a study, by the method of
simulated moments on a space-filling design flown by the batch engine.

A candidate population is the scenario's ``operator`` section with the means of a few of
its spreads (and the route probabilities) replaced; each spread keeps its coefficient of
variation, and its truncation bounds widen to hold the new mean. A candidate may also set
the bandwidth of the slave's translational pose loop (the paper publishes no K_P, K_D,
and that loop, not the operator, sets how far the object lags the reference): a scale s
of the scenario's gains, K_P x s^2 and K_D x s on x, y, z, so the loop's natural
frequency scales by s and its damping ratio is kept. One sweep flies every candidate of a
design (the sweep's ``cases``: one operator section and gains each) over the
same subjects' draws (common random numbers: draw j is the same subject noise, contact
offsets and standard-normal deviates at every candidate) with the study arm's feedback.
Each candidate's Table I moments (failure rate, mean and standard deviation of t_f and
of the tracking performance over completed trials) are compared with the target's in
units of their standard errors: the target's at its own sample size (the paper's ten
subjects) and the simulation's at the design's, added in quadrature. The candidate of
least distance is the fit; every candidate within the chi-square 95 % quantile of the
moments' count is kept as the accepted set (rejection ABC with the design as prior).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from pydantic import ValidationError
from scipy import stats
from scipy.stats import qmc

from cooptele.batch.spec import INFORMATION_TERMS, Sweep, SweepSpec, feedback_off
from cooptele.config.load import ConfigError, format_errors, read_scenario, validate
from cooptele.reports.study import PAPER, study_rows

# What a candidate may change: name -> (what it sets, lower bound, upper bound). A
# ``operator.X`` entry sets the mean of the spread X; ``route.right`` the probability of
# the camera-side route (the other two share the rest in their configured ratio);
# ``gains.bandwidth`` the scale of the slave's translational pose loop (``scaled_gains``).
PARAMETERS = {
    "cruise_speed": ("operator.cruise_speed", 0.25, 0.9),
    "margin": ("operator.margin", 0.45, 1.4),
    "delay_ms": ("operator.delay_ms", 120.0, 350.0),
    "percept_noise": ("operator.percept_noise", 0.0, 0.03),
    "hidden_drift": ("operator.hidden_drift", 0.0, 0.15),
    "motor_noise": ("operator.motor_noise", 0.0, 1.5),
    "route_right": ("route.right", 0.2, 0.9),
    "slave_bandwidth": ("gains.bandwidth", 0.4, 1.2),
}
MOMENTS = ("failure", "t_f_mean", "t_f_std", "tracking_mean", "tracking_std")


@dataclass(frozen=True)
class Target:
    """One arm of a study: failure fraction, and mean and standard deviation of t_f (s) and
    of the tracking performance (m) over the completed trials, from ``subjects`` subjects."""

    failure: float
    t_f: tuple[float, float]
    tracking: tuple[float, float]
    subjects: int

    @classmethod
    def paper(cls, arm: str = "off") -> "Target":
        p = PAPER[arm]
        return cls(failure=p["failure"], t_f=tuple(p["t_f"]), tracking=tuple(p["tracking"]), subjects=10)

    def moments(self) -> dict[str, float]:
        return {"failure": self.failure, "t_f_mean": self.t_f[0], "t_f_std": self.t_f[1],
                "tracking_mean": self.tracking[0], "tracking_std": self.tracking[1]}

    def standard_errors(self) -> dict[str, float]:
        return standard_errors(self.moments(), self.subjects)


def standard_errors(m: dict[str, float], subjects: int) -> dict[str, float]:
    """Standard errors of the moments ``m`` at ``subjects`` subjects (normal theory for the
    mean and standard deviation over the completed ones; binomial for the failure rate,
    floored at half a subject so that an observed 0 still has an error)."""
    p = min(max(m["failure"], 0.5 / subjects), 1 - 0.5 / subjects)
    done = max(subjects * (1 - m["failure"]), 2.0)
    return {"failure": math.sqrt(p * (1 - p) / subjects),
            "t_f_mean": m["t_f_std"] / math.sqrt(done), "t_f_std": m["t_f_std"] / math.sqrt(2 * (done - 1)),
            "tracking_mean": m["tracking_std"] / math.sqrt(done),
            "tracking_std": m["tracking_std"] / math.sqrt(2 * (done - 1))}


def check_names(names) -> list[str]:
    """The calibrated parameter names, or one line naming an unknown one."""
    bad = [n for n in names if n not in PARAMETERS]
    if bad or not names:
        raise ConfigError(f"--parameters {','.join(bad) or '(none)'}: each must be one of {', '.join(PARAMETERS)}")
    return list(names)


def design(names, n: int, seed: int, bounds: dict[str, tuple[float, float]] | None = None) -> np.ndarray:
    """``n`` candidates (n, len(names)): a scrambled Sobol design over the parameters'
    bounds (``bounds`` overrides some, e.g. a refinement box around an earlier fit)."""
    lo = np.array([(bounds or {}).get(k, PARAMETERS[k][1:])[0] for k in names])
    hi = np.array([(bounds or {}).get(k, PARAMETERS[k][1:])[1] for k in names])
    u = qmc.Sobol(len(names), scramble=True, seed=seed).random(n)
    return lo + u * (hi - lo)


def refine_bounds(names, best: np.ndarray, fraction: float = 0.25) -> dict[str, tuple[float, float]]:
    """A box of ``fraction`` of each parameter's range around ``best``, inside the range."""
    out = {}
    for k, v in zip(names, best):
        lo, hi = PARAMETERS[k][1:]
        half = 0.5 * fraction * (hi - lo)
        a, b = max(lo, v - half), min(hi, v + half)
        out[k] = (a, b)
    return out


def candidate(operator: dict, names, values) -> dict:
    """The ``operator`` section (a mapping, as in the YAML) with the candidate's values of
    the operator's parameters (the others are left to :func:`case`)."""
    op = {k: dict(v) if isinstance(v, dict) else v for k, v in operator.items()}
    for name, value in zip(names, values):
        what = PARAMETERS[name][0]
        value = float(value)
        if not what.startswith(("operator.", "route.")):
            continue
        if what == "route.right":
            r = dict(op["routes"])
            rest = r["over"] + r["left"]
            share = 1.0 - value
            r["over"], r["left"] = (share * r["over"] / rest, share * r["left"] / rest) if rest > 0 else (share / 2,) * 2
            r["right"] = value
            op["routes"] = r
            continue
        key = what.split(".", 1)[1]
        d = dict(op[key])
        cv = d["std"] / d["mean"] if d["mean"] else 0.0
        d["std"] = abs(cv * value) if d["mean"] else d["std"]
        d["low"], d["high"] = min(d["low"], value), max(d["high"], value)
        d["mean"] = value
        op[key] = d
    return op


def scaled_gains(gains: dict, bandwidth: float) -> dict[str, list[float]]:
    """``gains.kp`` and ``gains.kd`` with the translational loop's bandwidth scaled by
    ``bandwidth`` (K_P x s^2, K_D x s on x, y, z; the rotational entries kept)."""
    s = float(bandwidth)
    kp, kd = list(map(float, gains["kp"])), list(map(float, gains["kd"]))
    return {"gains.kp": [k * s * s for k in kp[:3]] + kp[3:], "gains.kd": [k * s for k in kd[:3]] + kd[3:]}


def case(section: dict, names, values) -> dict[str, Any]:
    """One grid point of a calibration sweep (config path -> value): the candidate's
    operator section and, when the slave's bandwidth is calibrated, its gains. ``section``
    is the scenario with defaults filled in (:func:`scenario_section`)."""
    out: dict[str, Any] = {"operator": candidate(section["operator"], names, values)}
    for name, value in zip(names, values):
        if PARAMETERS[name][0] == "gains.bandwidth":
            out.update(scaled_gains(section["gains"], value))
    return out


def scenario_section(config: str | Path, overrides: dict[str, Any] | None = None) -> dict:
    """The scenario, defaults filled in, as plain YAML-like data."""
    return validate(read_scenario(Path(config)), overrides).model_dump(mode="json")


def calibration_sweep(config: str | Path, names, values: np.ndarray, subjects: int, *, seed: int = 0,
                      chunk: int = 256, lanes: int = 16, time_limit: float | None = None,
                      overrides: dict[str, Any] | None = None, off=INFORMATION_TERMS,
                      feedback: bool = False) -> Sweep:
    """A mission sweep of every candidate (grid point i = row i of ``values``), each flown
    by ``subjects`` surrogate operators drawn from it, in the study's feedback-off arm (the
    terms ``off`` of (21) off) or, with ``feedback``, in the scenario's own feedback."""
    path = Path(config)
    base_raw = read_scenario(path)
    base = validate(base_raw, overrides)
    section = base.model_dump(mode="json")
    cases = [case(section, names, v) for v in np.atleast_2d(values)]
    over = dict(overrides or {})
    if not feedback:
        over.update({f"feedback.{term}.enabled": False for term in feedback_off(tuple(off))})
    body = {"base": str(path.resolve()), "overrides": over, "samples": subjects, "seed": seed, "chunk": chunk,
            "lanes": lanes, "name": "calibration", "mode": "mission", "time_limit": time_limit,
            "cases": cases, "random": {"contacts.offsets": {"disc": base.contacts.offset_fraction}}}
    try:
        spec = SweepSpec.model_validate(body)
    except ValidationError as err:
        raise ConfigError(format_errors(err)) from None
    return Sweep(spec, base_raw, None)


def moments_of(rows: list[dict]) -> dict[str, float]:
    """Table I's moments of one arm's rows (``study_rows``); invalid starts left out, a
    standard deviation of fewer than two completed trials is NaN."""
    r = [x for x in rows if x["outcome"] != "INVALID_START"]
    done = [x for x in r if x["completed"]]
    tf = np.array([x["t_f_s"] for x in done])
    tp = np.array([x["tracking_performance_m"] for x in done])

    def sd(v):
        return float(v.std(ddof=1)) if len(v) > 1 else math.nan

    return {"failure": sum(x["collided"] for x in r) / max(len(r), 1),
            "t_f_mean": float(tf.mean()) if len(tf) else math.nan, "t_f_std": sd(tf),
            "tracking_mean": float(tp.mean()) if len(tp) else math.nan, "tracking_std": sd(tp),
            "subjects": len(r), "completed": len(done)}


def point_moments(results: pd.DataFrame) -> list[dict[str, float]]:
    """Moments per grid point of a calibration sweep's results."""
    out = []
    for p in sorted(results["point"].unique()):
        rows = study_rows(results[results["point"] == p].assign(point=1))  # rows labelled "off"
        out.append(moments_of(rows))
    return out


def distance(sim: dict[str, float], target: Target) -> float:
    """Sum over the moments of ((simulated - target) / standard error)^2, the target's
    error at its sample size and the simulation's at its own in quadrature; a moment the
    simulation cannot form (too few completed trials) counts as infinitely far."""
    t, se_t = target.moments(), target.standard_errors()
    se_s = standard_errors({k: sim[k] if np.isfinite(sim[k]) else t[k] for k in MOMENTS}, max(sim["subjects"], 1))
    total = 0.0
    for k in MOMENTS:
        if not np.isfinite(sim[k]):
            return math.inf
        total += (sim[k] - t[k]) ** 2 / (se_t[k] ** 2 + se_s[k] ** 2)
    return total


def accept_threshold(level: float = 0.95) -> float:
    """The chi-square quantile of ``level`` for the moments' count (the accepted set's bound)."""
    return float(stats.chi2.ppf(level, len(MOMENTS)))


__all__ = ["MOMENTS", "PARAMETERS", "Target", "accept_threshold", "calibration_sweep", "candidate", "case",
           "check_names", "design", "distance", "moments_of", "point_moments", "refine_bounds",
           "scaled_gains", "scenario_section", "standard_errors"]
