"""Validation: the validation set flown whole (full-length flights or missions) with the
initial and the current gains on common random numbers, and the paired improvement with
bootstrap intervals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd

from cooptele.batch.engine import _metric_columns
from cooptele.sim.metrics import Outcome
from cooptele.tune import objective as obj

# What the report shows, validation column -> (label, unit); mission columns are added in mission mode.
REPORTED = {
    "tracking_performance_m": ("tracking (1/t_f) int |x~| dt", "m"),
    "max_position_error_m": ("max |x~|", "m"),
    "max_attitude_error_deg": ("max attitude error", "deg"),
    "violation_steps": ("summed violation fractions of (9)-(12)", "1"),
    "saturation_fraction": ("fraction of steps with a clipped rotor", "1"),
    "max_rotor_thrust_N": ("max rotor thrust", "N"),
    "failed": ("failed (diverged, infeasible, collided, timed out)", "1"),
    "score": ("the objective's weighted hard metrics", "1"),
}
MISSION_REPORTED = {
    "completed": ("completed", "1"),
    "t_f_s": ("time to complete (completed missions)", "s"),
    "min_clearance_m": ("min clearance", "m"),
}


def frame(problem, label: str, step: int, js: np.ndarray, out, draws) -> pd.DataFrame:
    """One row per validation sample: its draw, every metric, the smooth terms, the score."""
    metrics, smooth = out
    cols = {"label": [label] * len(js), "step": np.full(len(js), step), "sample": np.asarray(js)}
    off = np.asarray(draws.sample.offsets)[: len(js)]
    for i in range(off.shape[1]):
        cols[f"offset{i}_t_m"] = off[:, i, 0]
        cols[f"offset{i}_z_m"] = off[:, i, 1]
    _metric_columns(cols, metrics, "")
    for name, v in dataclasses.asdict(smooth).items():
        cols[f"smooth.{name}"] = np.asarray(v)
    f = pd.DataFrame(cols)
    pre = "flight." if problem.mission else ""
    viol = [c for c in f.columns if c.startswith(f"{pre}violation_fraction.")]
    f["violation_steps"] = f[viol].sum(axis=1)
    rotor_max = float(np.asarray(problem.setup.params.vehicle.rotor_max))
    f["thrust_peak_ratio"] = np.asarray(f[f"{pre}max_rotor_thrust_N"], float) / rotor_max
    outcome = np.asarray(metrics.outcome)
    f["outcome"] = [Outcome(int(o)).name for o in outcome]
    if problem.mission:
        margin = float(np.asarray(problem.world.mp.clearance_margin))
        f["clearance_shortfall_m"] = np.maximum(0.0, margin - np.asarray(f["min_clearance_m"], float))
        f["failed"] = ~np.asarray(metrics.completed) & ~np.asarray(metrics.invalid_start)
        for c in ("tracking_performance_m", "max_position_error_m", "max_attitude_error_deg",
                  "saturation_fraction", "max_rotor_thrust_N"):
            f[c] = f[f"flight.{c}"]
    else:
        f["failed"] = outcome != Outcome.COMPLETED
    f["failed"] = f["failed"].astype(float)
    f["score"] = obj.hard_score(f, problem.tune.spec.objective)
    return f


def bootstrap(x: np.ndarray, y: np.ndarray, n: int = 2000, seed: int = 0, level: float = 0.95) -> dict:
    """Paired comparison of y against x (same samples): mean difference y - x and the ratio
    mean(x) / mean(y) (the reduction factor), each with a percentile bootstrap interval."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) == 0:
        return {"n": 0}
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(x), (n, len(x)))
    d = (y - x)[idx].mean(axis=1)
    mx_, my = x[idx].mean(axis=1), y[idx].mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = mx_ / my
    a = (1 - level) / 2
    q = lambda v: [float(np.nanquantile(v, a)), float(np.nanquantile(v, 1 - a))]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = float(x.mean() / y.mean()) if y.mean() != 0 else float("inf")
    return {"n": len(x), "initial": float(x.mean()), "value": float(y.mean()),
            "difference": float((y - x).mean()), "difference_ci": q(d), "reduction": ratio,
            "reduction_ci": q(r) if np.all(np.isfinite(r)) else [float("nan"), float("nan")]}


def compare(frames: dict[str, pd.DataFrame], mission: bool, seed: int = 0) -> dict:
    """{label: {metric: bootstrap of the label against "initial"}} over the samples both flew."""
    base = frames["initial"].set_index("sample")
    cols = dict(REPORTED, **(MISSION_REPORTED if mission else {}))
    out = {}
    for label, f in frames.items():
        f = f.set_index("sample").loc[base.index]
        row = {}
        for c in cols:
            if c not in f:
                continue
            x, y = np.asarray(base[c], float), np.asarray(f[c], float)
            row[c] = bootstrap(x, y, seed=seed)
        out[label] = row
    return out
