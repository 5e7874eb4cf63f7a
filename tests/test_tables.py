"""What the commands print fits an 80-column terminal: no line longer, no header cut."""

import io
import json

import numpy as np
import pandas as pd
from rich.console import Console

from cooptele.reports import tables


def _render(renderable, width=80) -> str:
    c = Console(width=width, record=True, file=io.StringIO(), color_system=None)
    c.print(renderable, crop=False)
    return c.export_text()


def _summary(points: int, mode: str, grid: dict) -> pd.DataFrame:
    rng = np.random.default_rng(0)
    rows = []
    for p in range(points):
        r = {"point": p, "samples": 128, "failure_rate": p / points, "failure_rate.lo": 0.0,
             "failure_rate.hi": min(1.0, (p + 1) / points)}
        for axis, values in grid.items():
            r[f"grid.{axis}"] = values[p % len(values)]
        for c, _ in tables.MISSION_ROWS if mode == "mission" else tables.REFERENCE_ROWS:
            r.setdefault(c, float(rng.uniform(0, 1) * 10.0 ** rng.integers(-6, 4)))
        rows.append(r)
    return pd.DataFrame(rows)


def _check(text: str, *must):
    lines = text.splitlines()
    assert max(len(x) for x in lines) <= 80, "\n".join(x for x in lines if len(x) > 80)
    assert "…" not in text, text
    for m in must:
        assert m in text, (m, text)


def test_a_sweep_summary_fits_80_columns_with_every_label_and_value():
    summ = _summary(9, "reference", {"gains.kp": [json.dumps({"scale": s}) for s in (0.5, 1.0, 2.0)],
                                     "gains.kd": [json.dumps({"scale": s}) for s in (0.5, 1.0, 2.0)]})
    text = _render(tables.sweep_tables(summ, "kp_kd: 1152 samples in 123.4 s"))
    labels = [lab for _, lab in tables.REFERENCE_ROWS]
    _check(text, "kp_kd: 1152 samples in 123.4 s", "gains.kp", "gains.kd", "x 0.5", *labels)
    for p in range(9):  # every grid point has its column
        assert any(line.split() and line.split()[0] == "grid" and str(p) in line.split() for line in text.splitlines())
    for v in summ["max_position_error_m.mean"]:  # every number in full
        assert f"{v:.4g}" in text, v


def test_a_mission_sweep_names_its_feedback_blocks_and_lists_long_grid_values_below():
    on = json.dumps({"centring": {"enabled": True}, "obstacle": {"enabled": True}, "tracking": {"enabled": True}})
    off = json.dumps({"centring": {"enabled": False}, "obstacle": {"enabled": False}, "tracking": {"enabled": False}})
    long = json.dumps({"waypoints": [[0, 0, 0], [0.6, -4.0, 0], [-4.2, -4.0, 0], [-7, 0, 0]]})
    summ = _summary(2, "mission", {"feedback": [on, off], "reference": [long]})
    text = _render(tables.sweep_tables(summ, "mission_feedback", "mission"))
    _check(text, "all on", "all off", "(below)", "point 0: reference =", "completed", "t_f s, mean")


def test_the_flight_and_study_tables_fit_80_columns():
    items = [("outcome", "INFEASIBLE_ALLOCATION"), ("max_position_error_m", 0.123456789), ("violated cone", "12.345%")]
    _check(_render(tables.metric_table("paper: 32.0 s flown in 1234.5 s wall", items)), "INFEASIBLE_ALLOCATION",
           "max_position_error_m", "0.1235")
    stat = {"mean": 26.123, "std": 5.5, "n": 9}
    arm = {"failure_rate": 0.1, "failure_ci95": [0.018, 0.404], "completed": 9, "subjects": 10, "t_f_s": stat,
           "tracking_performance_m": {"mean": 0.1345, "std": 0.0381, "n": 9}}
    text = _render(tables.study_table({"on": arm, "off": arm}, "10000 subjects x (feedback on, off) in 1234 s wall"))
    _check(text, "paper on", "ours on", "paper off", "ours off", "failure", "10 % [2,40]",
           "26.12 (5.50)", "0.134 (0.038)")


def test_every_command_that_writes_a_run_points_to_the_report():
    from pathlib import Path

    cli = Path(__file__).resolve().parents[1] / "cooptele" / "cli"
    for name in ("fly", "mission", "study", "sweep"):
        assert "report_hint(out)" in (cli / f"{name}.py").read_text(), name
    assert tables.report_hint("runs/x") == "report: cooptele report runs/x"
