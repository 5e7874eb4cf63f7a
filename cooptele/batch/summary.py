"""Per grid point: mean, std, quantiles of each metric and failure rates."""

from __future__ import annotations

import pandas as pd

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
METRICS = ("max_position_error_m", "tracking_performance_m", "rms_position_error_m",
           "max_attitude_error_deg", "max_rotor_thrust_N", "saturation_fraction")


def summarize(sweep, res: pd.DataFrame) -> pd.DataFrame:
    rows = []
    viol = [c for c in res.columns if c.startswith("violation_fraction.")]
    for point, grp in res.groupby("point", sort=True):
        row = {"point": int(point), "samples": len(grp)}
        for axis in sweep.axes:
            row[f"grid.{axis}"] = grp[f"grid.{axis}"].iloc[0]
        row["failure_rate"] = float(grp["failed"].mean())
        ok = grp[~grp["failed"]]
        for m in METRICS + tuple(viol):
            x = ok[m]
            row[f"{m}.mean"] = float(x.mean()) if len(x) else float("nan")
            row[f"{m}.std"] = float(x.std(ddof=1)) if len(x) > 1 else float("nan")
            for q in QUANTILES:
                row[f"{m}.q{int(q * 100):02d}"] = float(x.quantile(q)) if len(x) else float("nan")
        for c in viol:
            row[f"{c}.any_rate"] = float((grp[c] > 0).mean())
        rows.append(row)
    return pd.DataFrame(rows)
