"""Per grid point: mean, std, quantiles of each metric and failure rates."""

from __future__ import annotations

import pandas as pd

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
METRICS = ("max_position_error_m", "tracking_performance_m", "rms_position_error_m",
           "max_attitude_error_deg", "max_rotor_thrust_N", "saturation_fraction")
# mode: mission (rows of sim.mission.MissionMetrics; control-rate metrics under "flight.")
MISSION_METRICS = ("t_f_s", "flight.tracking_performance_m", "flight.max_position_error_m",
                   "flight.max_attitude_error_deg", "flight.max_rotor_thrust_N", "min_clearance_m",
                   "mean_hand_force_N", "effort_sq_N2s", "mean_feedback_force_N")
MISSION_RATES = ("completed", "collided", "diverged", "timed_out")


def summarize(sweep, res: pd.DataFrame) -> pd.DataFrame:
    rows = []
    mission = sweep.spec.mode == "mission"
    viol = [c for c in res.columns if c.startswith(("violation_fraction.", "flight.violation_fraction."))]
    for point, grp in res.groupby("point", sort=True):
        row = {"point": int(point), "samples": len(grp)}
        for axis in sweep.axes:
            row[f"grid.{axis}"] = grp[f"grid.{axis}"].iloc[0]
        row["failure_rate"] = float(grp["failed"].mean())
        for r in MISSION_RATES if mission else ():
            row[f"{r}_rate"] = float(grp[r].mean())
        ok = grp[~grp["failed"]]  # mission: the completed missions (as the paper's t_f and tracking)
        for m in (MISSION_METRICS if mission else METRICS) + tuple(viol):
            x = ok[m]
            row[f"{m}.mean"] = float(x.mean()) if len(x) else float("nan")
            row[f"{m}.std"] = float(x.std(ddof=1)) if len(x) > 1 else float("nan")
            for q in QUANTILES:
                row[f"{m}.q{int(q * 100):02d}"] = float(x.quantile(q)) if len(x) else float("nan")
        for c in viol:
            row[f"{c}.any_rate"] = float((grp[c] > 0).mean())
        rows.append(row)
    return pd.DataFrame(rows)
