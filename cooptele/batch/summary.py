"""Per grid point: mean, std, quantiles of each metric, and the verdicts' rates with intervals."""

from __future__ import annotations

import math

import pandas as pd

from cooptele.sim.metrics import Outcome

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
METRICS = ("max_position_error_m", "tracking_performance_m", "rms_position_error_m",
           "max_attitude_error_deg", "max_rotor_thrust_N", "saturation_fraction")
# mode: mission (rows of sim.mission.MissionMetrics; control-rate metrics under "flight.")
MISSION_METRICS = ("t_f_s", "flight.tracking_performance_m", "flight.max_position_error_m",
                   "flight.max_attitude_error_deg", "flight.max_rotor_thrust_N", "min_clearance_m",
                   "mean_hand_force_N", "effort_sq_N2s", "mean_feedback_force_N")
MISSION_RATES = ("completed", "collided", "diverged", "timed_out")


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion k/n."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, mid - half), min(1.0, mid + half))


def summarize(sweep, res: pd.DataFrame) -> pd.DataFrame:
    """One row per grid point. Verdicts (``outcome``): ``rate.NAME`` with its Wilson interval
    ``rate.NAME.lo/hi``, over the valid starts (an INVALID_START is reported apart, as
    ``invalid_start_rate`` over all samples); ``failure_rate`` likewise over the valid starts."""
    rows = []
    mission = sweep.spec.mode == "mission"
    viol = [c for c in res.columns if c.startswith(("violation_fraction.", "flight.violation_fraction."))]
    for point, grp in res.groupby("point", sort=True):
        row = {"point": int(point), "samples": len(grp)}
        for axis in sweep.axes:
            row[f"grid.{axis}"] = grp[f"grid.{axis}"].iloc[0]
        valid = grp[grp["outcome"] != Outcome.INVALID_START.name]
        n = len(valid)
        row["invalid_start_rate"] = float(1 - n / len(grp))
        row["failure_rate"] = float(valid["failed"].mean()) if n else float("nan")
        row["failure_rate.lo"], row["failure_rate.hi"] = wilson(int(valid["failed"].sum()), n)
        for verdict in Outcome:
            if verdict is Outcome.INVALID_START:
                continue
            k = int((valid["outcome"] == verdict.name).sum())
            row[f"rate.{verdict.name}"] = k / n if n else float("nan")
            row[f"rate.{verdict.name}.lo"], row[f"rate.{verdict.name}.hi"] = wilson(k, n)
        for r in MISSION_RATES if mission else ():
            row[f"{r}_rate"] = float(valid[r].mean()) if n else float("nan")
        ok = valid[~valid["failed"]]  # mission: the completed missions (as the paper's t_f and tracking)
        for m in (MISSION_METRICS if mission else METRICS) + tuple(viol):
            x = ok[m]
            row[f"{m}.mean"] = float(x.mean()) if len(x) else float("nan")
            row[f"{m}.std"] = float(x.std(ddof=1)) if len(x) > 1 else float("nan")
            for q in QUANTILES:
                row[f"{m}.q{int(q * 100):02d}"] = float(x.quantile(q)) if len(x) else float("nan")
        for c in viol:
            row[f"{c}.any_rate"] = float((valid[c] > 0).mean()) if n else float("nan")
        rows.append(row)
    return pd.DataFrame(rows)
