"""Figures of the teleoperated mission: the master side like the paper's Fig. 9, the
3-D path with the obstacle, and the study's outcome plots.

``log`` is the flat dict of :func:`cooptele.sim.mission.log_arrays` (control-rate
samples; haptic quantities ``h_*`` at the first 1 kHz tick of each period), ``metrics``
the mission's ``metrics.json`` dict (its verdict in the titles, a collision or divergence
marked in time). Each figure function writes its PNG and returns the (closed) figure.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

if "inline" not in matplotlib.get_backend():  # a notebook keeps its inline figures
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cooptele.fileio import save_figure  # noqa: E402
from cooptele.reports import style  # noqa: E402


def _active(log):
    """Samples up to the end of the mission (completion or failure)."""
    a = np.asarray(log["h_active"]).astype(bool)
    n = int(a.sum()) if a.any() else len(a)
    return slice(0, max(n, 1))


def _xyz(ax, t, v, title, ylabel):
    for k, lab in enumerate("xyz"):
        ax.plot(t, v[:, k], lw=1.0, label=lab)
    ax.set(title=title, ylabel=ylabel)


def _finish(ax, t, ev, unit, *twins):
    """The event marked, the y span floored, one legend outside the axes."""
    style.mark_event(ax, ev, style.finite_end(t))
    style.floor_span(ax, unit)
    style.legend_outside(ax, *twins)


def fig9(log, path: Path, feedback_on: bool = True, metrics: dict | None = None, name: str = "mission"):
    """(a) f_m, (b) x_m, (c) f_e, (d) x~, (e) f_o, (f) d, d_res and v toward the obstacle."""
    sl = _active(log)
    t = log["t"][sl]
    ev = style.event(metrics)
    fig, ax = style.subplots(3, 2, figsize=(13, 8.5), sharex=True)
    tag = "" if feedback_on else " (feedback off: not applied)"
    _xyz(ax[0, 0], t, log["h_f_m"][sl], "(a) centring force f_m" + tag, "N")
    _finish(ax[0, 0], t, ev, "N")
    _xyz(ax[0, 1], t, 1e3 * log["h_x_m"][sl], "(b) haptic probe position x_m", "mm")
    _finish(ax[0, 1], t, ev, "mm")
    _xyz(ax[1, 0], t, log["h_f_e"][sl], "(c) tracking force f_e" + tag, "N")
    _finish(ax[1, 0], t, ev, "N")
    err = log["p_d"][sl] - log["p"][sl]
    _xyz(ax[1, 1], t, err, "(d) position error x~ = x_d - x", "m")
    ax[1, 1].plot(t, log["pos_err"][sl], "k", lw=0.8, label="|x~|")
    _finish(ax[1, 1], t, ev, "m")
    _xyz(ax[2, 0], t, log["h_f_o"][sl], "(e) repulsive force f_o" + tag, "N")
    _finish(ax[2, 0], t, ev, "N")
    a = ax[2, 1]
    a.plot(t, log["h_d"][sl], label="d")
    a.plot(t, log["h_d_res"][sl], label="d_res")
    a.set(title="(f) clearance, reserve distance, approach speed", ylabel="m")
    a.set_ylim(min(-0.1, float(np.min(log["h_d_res"][sl])) - 0.05), max(1.0, float(np.percentile(log["h_d"][sl], 95))))
    a2 = a.twinx()
    a2.plot(t, log["h_v_o"][sl], "C2", lw=0.8, label="v (toward obstacle)")
    a2.set_ylabel("m/s")
    style.floor_span(a2, "m/s")
    _finish(a, t, ev, "m", a2)
    for x in ax[-1]:
        x.set_xlabel("t [s]")
    style.title(fig, f"{name}: master side (Fig. 9)", ev)
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return fig


def fig_operator(log, path: Path, metrics: dict | None = None, name: str = "mission"):
    """Operator force, device force, camera visibility and the operator's position estimate."""
    sl = _active(log)
    t = log["t"][sl]
    ev = style.event(metrics)
    fig, ax = style.subplots(3, 1, figsize=(10, 7.5), sharex=True)
    _xyz(ax[0], t, log["h_f_h"][sl], "operator hand force f_h", "N")
    _finish(ax[0], t, ev, "N")
    _xyz(ax[1], t, log["h_f_c"][sl], "device control force f_c (weighted, saturated)", "N")
    _finish(ax[1], t, ev, "N")
    est = log["h_p_hat"][sl] - log["p"][sl]
    _xyz(ax[2], t, est, "operator's position-estimate error p_hat - x", "m")
    vis = np.asarray(log["h_visible"][sl]).astype(bool)
    ax[2].fill_between(t, 0, 1, where=~vis, color="0.85", transform=ax[2].get_xaxis_transform(),
                       label="team hidden")  # fmt: skip
    _finish(ax[2], t, ev, "m")
    ax[-1].set_xlabel("t [s]")
    style.title(fig, f"{name}: operator", ev)
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return fig


def fig_path3d(log, cfg, path: Path, metrics: dict | None = None):
    """xy and xz views of the object path with the boxes, start, target and any collision."""
    sl = _active(log)
    p, pd = log["p"][sl], log["p_d"][sl]
    ev = style.event(metrics)
    env = cfg.environment
    fig, ax = style.subplots(1, 2, figsize=(13, 4.6))
    for a, (i, j, lab) in zip(ax, ((0, 1, "xy"), (0, 2, "xz"))):
        for k, b in enumerate(env.boxes):
            c, s = b.center, b.size
            a.add_patch(plt.Rectangle((c[i] - s[i] / 2, c[j] - s[j] / 2), s[i], s[j], color="0.8",
                                      label="obstacle" if k == 0 else None))
        if j == 2:
            a.axhline(env.ground_z, color="sienna", lw=1.5, label="ground")
        a.plot(pd[:, i], pd[:, j], "--", label="desired x_d")
        a.plot(p[:, i], p[:, j], label="actual")
        a.add_patch(plt.Circle((env.target[i], env.target[j]), env.completion_radius, fill=False, color="g",
                               label="target"))
        a.plot(*[env.start[i], env.start[j]], "ko", ms=4, label="start")
        if metrics and metrics.get("collided"):
            q = metrics["collision_point_m"]
            a.plot(q[i], q[j], "x", color=style.EVENT_COLOR, ms=10, mew=2, label=ev.label if ev else "collision")
        a.set(xlabel=f"{'xyz'[i]} [m]", ylabel=f"{'xyz'[j]} [m]", aspect="equal", title=f"object CoM path, {lab}")
        style.legend_outside(a)
    style.title(fig, f"{cfg.name}: path views", ev)
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return fig


def write_mission(log, cfg, out: Path, metrics: dict | None = None, feedback_on: bool = True) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "fig9_master_side.png", out / "operator.png", out / "path_views.png"]
    fig9(log, paths[0], feedback_on, metrics, cfg.name)
    fig_operator(log, paths[1], metrics, cfg.name)
    fig_path3d(log, cfg, paths[2], metrics)
    return paths


def study_figure(rows: list[dict], path: Path):
    """Histograms of t_f and tracking performance (completed trials), and outcome bars."""
    fig, ax = style.subplots(1, 3, figsize=(15, 4))
    for arm, color in (("on", "C0"), ("off", "C1")):
        r = [x for x in rows if x["feedback"] == arm]
        tf = [x["t_f_s"] for x in r if x["completed"]]
        tp = [x["tracking_performance_m"] for x in r if x["completed"]]
        if tf:
            ax[0].hist(tf, bins=30, alpha=0.5, color=color, label=f"feedback {arm}")
            ax[1].hist(tp, bins=30, alpha=0.5, color=color, label=f"feedback {arm}")
    names = ["COMPLETED", "COLLIDED", "DIVERGED", "INFEASIBLE_ALLOCATION", "TIMED_OUT"]
    w = 0.38
    for j, (arm, color) in enumerate((("on", "C0"), ("off", "C1"))):
        r = [x for x in rows if x["feedback"] == arm]
        frac = [sum(x["outcome"] == n for x in r) / max(len(r), 1) for n in names]
        ax[2].bar(np.arange(len(names)) + (j - 0.5) * w, frac, w, color=color, label=f"feedback {arm}")
    ax[2].set_xticks(np.arange(len(names)), [n.lower().replace("_", "\n") for n in names])
    ax[0].set(xlabel="t_f [s]", ylabel="subjects", title="time to complete")
    ax[1].set(xlabel="(1/t_f) ∫|x~| dt [m]", title="tracking performance")
    ax[2].set(ylabel="fraction", title="outcome")
    for a in ax:
        style.legend_outside(a)
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return fig
