"""The with/without-feedback study beside the paper's Table I: rows from a mission sweep,
Wilson and bootstrap intervals, paired differences, the Markdown table."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from cooptele.batch.summary import wilson

# The paper's Table I (10 subjects, HIL): failure fraction; mean (std) over successful trials.
PAPER = {
    "on": {"failure": 0.10, "t_f": (26.88, 5.21), "tracking": (0.134, 0.038)},
    "off": {"failure": 0.20, "t_f": (27.82, 3.92), "tracking": (0.172, 0.038)},
}


# --------------------------------------------------------------------------- statistics


def bootstrap_mean(x, n_boot: int = 4000, seed: int = 0) -> tuple[float, float]:
    """95 % percentile-bootstrap interval of the mean."""
    x = np.asarray(x, float)
    if len(x) < 2:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, len(x), (n_boot, len(x)))].mean(1)
    return tuple(float(v) for v in np.percentile(means, [2.5, 97.5]))


def summarise(rows: list[dict]) -> dict:
    """Per arm: counts, failure (collision) rate with Wilson CI, t_f and tracking over
    completed trials (mean, std, bootstrap CI of the mean); paired on-off differences.
    Invalid starts (a team starting inside its clearance margin) are counted apart and
    left out of every rate."""
    out = {}
    for arm in ("on", "off"):
        everyone = [x for x in rows if x["feedback"] == arm]
        r = [x for x in everyone if x["outcome"] != "INVALID_START"]
        n = len(r)
        col = sum(x["collided"] for x in r)
        comp = [x for x in r if x["completed"]]
        tf = np.array([x["t_f_s"] for x in comp])
        tp = np.array([x["tracking_performance_m"] for x in comp])

        def stat(v):
            if len(v) == 0:
                return {"mean": None, "std": None, "ci95": [None, None], "n": 0}
            return {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if len(v) > 1 else None,
                    "ci95": list(bootstrap_mean(v)), "n": int(len(v))}  # fmt: skip

        out[arm] = {
            "subjects": n,
            "invalid_start": len(everyone) - n,
            "completed": len(comp),
            "collided": int(col),
            "diverged": int(sum(x["diverged"] for x in r)),
            "timed_out": int(sum(x["timed_out"] for x in r)),
            "failure_rate": col / n if n else None,
            "failure_ci95": list(wilson(col, n)),
            "not_completed_rate": (n - len(comp)) / n if n else None,
            "not_completed_ci95": list(wilson(n - len(comp), n)),
            "t_f_s": stat(tf),
            "tracking_performance_m": stat(tp),
            "mean_hand_force_N": stat(np.array([x["mean_hand_force_N"] for x in comp])),
            "min_clearance_m": stat(np.array([x["min_clearance_m"] for x in r])),
        }
    on = {x["subject"]: x for x in rows if x["feedback"] == "on"}
    off = {x["subject"]: x for x in rows if x["feedback"] == "off"}
    both = [s for s in on if s in off and on[s]["completed"] and off[s]["completed"]]
    paired = {"n": len(both)}
    for key in ("t_f_s", "tracking_performance_m"):
        d = np.array([on[s][key] - off[s][key] for s in both])
        paired[key] = {"mean": float(d.mean()) if len(d) else None, "ci95": list(bootstrap_mean(d)) if len(d) > 1 else [None, None]}
    out["paired_on_minus_off"] = paired
    out["at_paper_size"] = paper_size_intervals(rows)
    return out


def paper_size_intervals(rows: list[dict], subjects: int = 10, n_boot: int = 4000, seed: int = 0) -> dict:
    """What a study of ``subjects`` subjects (the paper's ten, each flying both arms) would
    report, drawn from the simulated population: 95 % ranges of Table I's statistics over
    ``n_boot`` such studies (the same subjects resampled for both arms, as the paper's did
    both). A study whose arm has fewer than two completed trials has no std (left out)."""
    rng = np.random.default_rng(seed)
    ids = sorted({x["subject"] for x in rows if x["outcome"] != "INVALID_START"})
    by = {(x["subject"], x["feedback"]): x for x in rows}
    ids = [i for i in ids if (i, "on") in by and (i, "off") in by]
    if len(ids) < 2:
        return {}
    out = {}
    for arm in ("on", "off"):
        arr = {k: np.array([float(by[(i, arm)][k]) for i in ids]) for k in ("collided", "completed", "t_f_s",
                                                                           "tracking_performance_m")}
        stats = {"failure": [], "t_f_mean": [], "t_f_std": [], "tracking_mean": [], "tracking_std": []}
        for _ in range(n_boot):
            pick = rng.integers(0, len(ids), subjects)
            done = arr["completed"][pick] > 0.5
            stats["failure"].append(arr["collided"][pick].mean())
            if done.sum() >= 2:
                for key, col in (("t_f", "t_f_s"), ("tracking", "tracking_performance_m")):
                    v = arr[col][pick][done]
                    stats[f"{key}_mean"].append(v.mean())
                    stats[f"{key}_std"].append(v.std(ddof=1))
        out[arm] = {k: [float(x) for x in np.percentile(v, [2.5, 97.5])] if v else [None, None]
                    for k, v in stats.items()}
    out["subjects"], out["studies"] = subjects, n_boot
    return out


def _fmt(v, nd=3):
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{nd}f}"


def table_markdown(summary: dict, command: str, info: dict) -> str:
    lines = [
        "# Haptic feedback study (surrogate operators) beside the paper's Table I",
        "",
        f"Command: `{command}`",
        "",
        ", ".join(f"{k}: {v}" for k, v in info.items()),
        "",
        "| quantity | paper, feedback on | ours, feedback on | paper, feedback off | ours, feedback off |",
        "| --- | --- | --- | --- | --- |",
    ]

    def ours_rate(a, key, ci):
        return f"{100 * a[key]:.1f} % [{100 * a[ci][0]:.1f}, {100 * a[ci][1]:.1f}]"

    def ours_stat(a, key, nd):
        s = a[key]
        if s["n"] == 0:
            return "– (no completed trial)"
        return f"{_fmt(s['mean'], nd)} ({_fmt(s['std'], nd)}), CI95 of mean [{_fmt(s['ci95'][0], nd)}, {_fmt(s['ci95'][1], nd)}], n = {s['n']}"

    on, off = summary["on"], summary["off"]
    lines.append(f"| failure (collision) | 10 % (1/10) | {ours_rate(on, 'failure_rate', 'failure_ci95')} "
                 f"| 20 % (2/10) | {ours_rate(off, 'failure_rate', 'failure_ci95')} |")  # fmt: skip
    lines.append(f"| not completed (any reason) | – | {ours_rate(on, 'not_completed_rate', 'not_completed_ci95')} "
                 f"| – | {ours_rate(off, 'not_completed_rate', 'not_completed_ci95')} |")  # fmt: skip
    lines.append(f"| t_f, s, mean (std) | 26.88 (5.21) | {ours_stat(on, 't_f_s', 2)} | 27.82 (3.92) | {ours_stat(off, 't_f_s', 2)} |")
    lines.append(f"| tracking (1/t_f)∫‖x̃‖dt, m | 0.134 (0.038) | {ours_stat(on, 'tracking_performance_m', 4)} "
                 f"| 0.172 (0.038) | {ours_stat(off, 'tracking_performance_m', 4)} |")  # fmt: skip
    lines.append(f"| mean hand force, N | – | {ours_stat(on, 'mean_hand_force_N', 2)} | – | {ours_stat(off, 'mean_hand_force_N', 2)} |")
    lines.append(f"| min clearance, m | – | {ours_stat(on, 'min_clearance_m', 3)} | – | {ours_stat(off, 'min_clearance_m', 3)} |")
    lines.append("")
    for arm in ("on", "off"):
        a = summary[arm]
        lines.append(f"feedback {arm}: {a['subjects']} subjects, {a['completed']} completed, {a['collided']} collided, "
                     f"{a['diverged']} diverged, {a['timed_out']} still flying at the time limit, {a['invalid_start']} invalid starts (not counted).")  # fmt: skip
    p = summary["paired_on_minus_off"]
    lines.append("")
    lines.append(f"Paired (same subject completed both arms, n = {p['n']}), on − off: "
                 f"t_f {_fmt(p['t_f_s']['mean'], 2)} s CI95 [{_fmt(p['t_f_s']['ci95'][0], 2)}, {_fmt(p['t_f_s']['ci95'][1], 2)}]; "
                 f"tracking {_fmt(p['tracking_performance_m']['mean'], 4)} m CI95 [{_fmt(p['tracking_performance_m']['ci95'][0], 4)}, "
                 f"{_fmt(p['tracking_performance_m']['ci95'][1], 4)}].")  # fmt: skip
    small = summary.get("at_paper_size") or {}
    if small:
        lines += ["", f"What a study of {small['subjects']} subjects drawn from this population would report "
                  f"(95 % ranges over {small['studies']} such studies, both arms by the same subjects):", "",
                  "| quantity | paper, on | 10-subject range, on | paper, off | 10-subject range, off |",
                  "| --- | --- | --- | --- | --- |"]
        def paper(arm, key):
            p = PAPER[arm]
            return p["failure"] if key == "failure" else p[key.rsplit("_", 1)[0]][key.endswith("_std")]

        for key in ("failure", "t_f_mean", "t_f_std", "tracking_mean", "tracking_std"):
            p_on, p_off = (f"{paper(arm, key):g}" for arm in ("on", "off"))
            nd = 2 if key.startswith(("t_f", "failure")) else 4
            rng_on, rng_off = (small[arm][key] for arm in ("on", "off"))
            lines.append(f"| {key} | {p_on} | [{_fmt(rng_on[0], nd)}, {_fmt(rng_on[1], nd)}] "
                         f"| {p_off} | [{_fmt(rng_off[0], nd)}, {_fmt(rng_off[1], nd)}] |")
    lines.append("")
    lines.append("Failure-rate intervals: Wilson score; mean intervals: percentile bootstrap (4000 resamples). "
                 "t_f and tracking are over completed trials, as in the paper.")  # fmt: skip
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- commands


def study_rows(results: pd.DataFrame) -> list[dict]:
    """One row per (subject, arm) from a study sweep's ``results.parquet``: grid point 0 is
    the scenario's own feedback ("on"), point 1 the feedback-off arm ("off": the information forces off by default); the draw index is
    the subject, so both arms of a subject share its operator, noise and contact offsets."""
    rows = []
    for d in results.to_dict("records"):
        rows.append({
            "subject": int(d["draw"]), "feedback": "on" if int(d["point"]) == 0 else "off",
            "outcome": d["outcome"], "completed": bool(d["completed"]), "collided": bool(d["collided"]),
            "diverged": bool(d["diverged"]), "timed_out": bool(d["timed_out"]), "t_f_s": float(d["t_f_s"]),
            "collision_time_s": float(d["collision_time_s"]),
            "tracking_performance_m": float(d["flight.tracking_performance_m"]),
            "max_position_error_m": float(d["flight.max_position_error_m"]),
            "min_clearance_m": float(d["min_clearance_m"]), "mean_hand_force_N": float(d["mean_hand_force_N"]),
            "mean_feedback_force_N": float(d["mean_feedback_force_N"]), "route": d["operator.route"],
            "delay_s": float(d["operator.delay_s"]), "cruise_speed_mps": float(d["operator.cruise_speed_mps"]),
        })  # fmt: skip
    return rows
