"""The tables the commands print, readable on an 80-column terminal.

A sweep's summary is transposed (one row per quantity, one column per grid point, split
into several tables when the points do not fit side by side), so no header is cut and
no number is elided whatever the grid; a grid value too long for a cell is listed below
the table. Every function returns rich renderables; the caller prints them.
"""

from __future__ import annotations

import json
import math
import textwrap

import pandas as pd
from rich import box
from rich.console import Group
from rich.table import Table
from rich.text import Text

WIDTH = 80  # the terminal the tables are laid out for
_LABEL = 26  # characters of the quantity column
_CELL = 10  # characters of a grid point's column (a longer cell folds onto a second line)
_SHORT = 10  # a grid value longer than this goes into the legend under the table

# (summary column, label) per sweep mode, in the order printed
REFERENCE_ROWS = (
    ("failure_rate", "failed [95 % CI]"),
    ("max_position_error_m.mean", "max |x~| m, mean"),
    ("max_position_error_m.q95", "max |x~| m, q95"),
    ("tracking_performance_m.mean", "tracking m, mean"),
    ("max_attitude_error_deg.mean", "max attitude err deg, mean"),
    ("max_rotor_thrust_N.mean", "max rotor thrust N, mean"),
)
MISSION_ROWS = (
    ("failure_rate", "failed [95 % CI]"),
    ("completed_rate", "completed"),
    ("collided_rate", "collided"),
    ("t_f_s.mean", "t_f s, mean"),
    ("flight.tracking_performance_m.mean", "tracking m, mean"),
    ("flight.max_position_error_m.mean", "max |x~| m, mean"),
    ("min_clearance_m.mean", "min clearance m, mean"),
)


def _num(x) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def _pct(x) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.0f} %"


def grid_value(v) -> str:
    """A grid value as a short label: numbers as they are, ``{scale: s}`` as ``x s``, a
    feedback block as the terms it switches on, anything else as compact JSON."""
    if isinstance(v, str):
        try:
            v = json.loads(v)
        except json.JSONDecodeError:
            return v
    if isinstance(v, (int, float)):
        return f"{v:.4g}"
    if isinstance(v, dict) and set(v) == {"scale"}:
        return f"x {v['scale']:g}"
    if isinstance(v, dict) and v and all(isinstance(b, dict) and "enabled" in b for b in v.values()):
        on = [k for k, b in v.items() if b["enabled"]]
        return "all on" if len(on) == len(v) else ("all off" if not on else "+".join(on))
    return json.dumps(v, separators=(",", ":"))


def _rate_cell(row) -> str:
    lo, hi = row.get("failure_rate.lo"), row.get("failure_rate.hi")
    if lo is None or (isinstance(lo, float) and math.isnan(lo)):
        return _pct(row.get("failure_rate"))
    return f"{_pct(row['failure_rate'])} [{100 * lo:.0f},{100 * hi:.0f}]"


def sweep_tables(summary: pd.DataFrame, title: str, mode: str = "reference", width: int = WIDTH) -> Group:
    """The summary of a sweep (``summary.csv``): quantities down, grid points across."""
    axes = [c for c in summary.columns if c.startswith("grid.")]
    rows = [(c, lab) for c, lab in (MISSION_ROWS if mode == "mission" else REFERENCE_ROWS) if c in summary.columns]
    per = max(1, (width - _LABEL - 2) // (_CELL + 2))  # padding: one space each side
    records = summary.to_dict("records")
    parts, legend = [], []
    for start in range(0, len(records), per):
        block = records[start:start + per]
        t = Table(title=title if start == 0 else None, box=box.SIMPLE_HEAD, show_edge=False,
                  padding=(0, 1), title_justify="left")
        t.add_column("grid point", min_width=_LABEL, max_width=_LABEL, overflow="fold")
        for r in block:
            t.add_column(str(int(r["point"])), justify="right", min_width=_CELL, max_width=_CELL, overflow="fold")
        for a in axes:
            cells = []
            for r in block:
                label = grid_value(r[a])
                if len(label) > _SHORT:
                    legend.append(f"point {int(r['point'])}: {a[5:]} = {label}")
                    label = "(below)"
                cells.append(label)
            t.add_row(a[5:], *cells)
        t.add_row("samples", *[str(int(r["samples"])) for r in block])
        for c, lab in rows:
            if c == "failure_rate":
                t.add_row(lab, *[_rate_cell(r) for r in block])
            elif c.endswith("_rate"):
                t.add_row(lab, *[_pct(r[c]) for r in block])
            else:
                t.add_row(lab, *[_num(r[c]) for r in block])
        parts.append(t)
    for line in legend:
        parts.append(Text("\n".join(textwrap.wrap(line, width, subsequent_indent="    "))))
    return Group(*parts)


def metric_table(title: str, items: list[tuple[str, object]]) -> Table:
    """Two columns, name and value: what ``fly`` and ``mission`` print."""
    t = Table(title=title, box=box.SIMPLE_HEAD, show_edge=False, title_justify="left")
    t.add_column("metric", overflow="fold")
    t.add_column("value", justify="right", overflow="fold")
    for k, v in items:
        t.add_row(k, _num(v))
    return t


def study_table(summary: dict, title: str) -> Table:
    """Ours beside the paper's Table I, both arms (``table.json``'s ``ours``); failure: a collision."""
    t = Table(title=title, box=box.SIMPLE_HEAD, show_edge=False, title_justify="left")
    t.add_column("")
    for col in ("paper on", "ours on", "paper off", "ours off"):
        t.add_column(col, justify="right", overflow="fold")

    def rate(a):
        lo, hi = a["failure_ci95"]
        if a["failure_rate"] is None:
            return "–"
        return f"{100 * a['failure_rate']:.0f} % [{100 * lo:.0f},{100 * hi:.0f}]"

    def st(a, k, nd):
        x = a[k]
        return "–" if x["n"] == 0 else f"{x['mean']:.{nd}f} ({x['std'] or 0:.{nd}f})"

    on, off = summary["on"], summary["off"]
    t.add_row("failure", "10 %", rate(on), "20 %", rate(off))
    t.add_row("t_f s", "26.88 (5.21)", st(on, "t_f_s", 2), "27.82 (3.92)", st(off, "t_f_s", 2))
    t.add_row("tracking m", "0.134 (0.038)", st(on, "tracking_performance_m", 3), "0.172 (0.038)",
              st(off, "tracking_performance_m", 3))
    t.add_row("completed", "9/10", f"{on['completed']}/{on['subjects']}", "8/10", f"{off['completed']}/{off['subjects']}")
    return t


def report_hint(out) -> str:
    """The closing pointer of every command that writes a run folder."""
    return f"report: cooptele report {out}"
