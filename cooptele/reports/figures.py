"""Figures like the paper's Figs. 6-8 from one flight's time series (a dict of arrays).

``metrics`` (optional) is the run's ``metrics.json`` dict, a flight's or a mission's:
its verdict goes in each figure's title, and a collision or divergence is a labelled
vertical line on every time axis (:mod:`cooptele.reports.style`). Each figure function
writes its PNG and returns the (closed) matplotlib figure.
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

from cooptele.allocation.constraints import NAMES, UNITS  # noqa: E402
from cooptele.model.geometry import grasp_from_config  # noqa: E402

AXES = "xyz"


def team_radius(cfg) -> float:
    """m, circumscribed radius of the team about the object CoM (the paper's r)."""
    r = np.asarray(grasp_from_config(cfg, offsets=np.zeros((cfg.vehicles.count, 2))).r)
    return float(np.max(np.linalg.norm(r, axis=1)) + cfg.vehicles.arm_length + cfg.vehicles.rotor_radius)


def _time_panel(ax, t, ev, unit):
    """Finish a time-series panel: the event marked, the y span floored, the legend outside."""
    style.mark_event(ax, ev, style.finite_end(t))
    style.floor_span(ax, unit)
    style.legend_outside(ax)


def fig6(log, cfg, path: Path, metrics: dict | None = None):
    """(a) the object CoM path in the xy plane with the obstacles; (b) |x~|/r; (c) the attitude error."""
    t = log["t"]
    ev = style.event(metrics)
    fig, ax = plt.subplot_mosaic([["a", "b"], ["a", "c"]], figsize=(12, 5), layout="constrained",
                                 width_ratios=[1.0, 1.1])
    a = ax["a"]
    for k, b in enumerate(cfg.environment.boxes):
        c, s = b.center, b.size
        a.add_patch(plt.Rectangle((c[0] - s[0] / 2, c[1] - s[1] / 2), s[0], s[1], color="0.8",
                                  label="obstacle" if k == 0 else None))
    a.plot(log["p_d"][:, 0], log["p_d"][:, 1], "--", label="desired")
    a.plot(log["p"][:, 0], log["p"][:, 1], label="actual")
    if ev is not None and ev.t is not None:
        i = min(int(np.searchsorted(t, ev.t)), len(t) - 1)
        a.plot(log["p"][i, 0], log["p"][i, 1], "x", color=style.EVENT_COLOR, ms=10, mew=2, label=ev.label)
    a.set(xlabel="x [m]", ylabel="y [m]", title="(a) object CoM path, xy plane", aspect="equal")
    style.legend_outside(a)
    r = team_radius(cfg)
    b = ax["b"]
    b.plot(t, log["pos_err"] / r, label=f"|x̃|/r (r = {r:.2f} m)")
    b.set(ylabel="|x̃|/r", title="(b) normalised position error")
    _time_panel(b, t, ev, "1")
    c = ax["c"]
    c.sharex(b)
    c.plot(t, np.rad2deg(log["att_err"]), "C1", label="attitude error")
    c.set(xlabel="t [s]", ylabel="deg", title="(c) object attitude error (angle of R_d^T R)")
    _time_panel(c, t, ev, "deg")
    b.tick_params(labelbottom=False)
    style.title(fig, f"{cfg.name}: path and tracking errors", ev)
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return fig


def fig7(log, path: Path, metrics: dict | None = None, name: str = ""):
    """(a) force and (b) torque of the pose controller f_E; (c)... each vehicle's allocated force."""
    t = log["t"]
    ev = style.event(metrics)
    n = log["f_alloc"].shape[1]
    fig, ax = style.subplots(2 + n, 1, figsize=(9, 2.0 * (2 + n) + 0.6), sharex=True)
    for k, lab in enumerate(AXES):
        ax[0].plot(t, log["f_E"][:, k], label=f"F_{lab}")
        ax[1].plot(t, log["f_E"][:, 3 + k], label=f"τ_{lab}")
    ax[0].set(ylabel="N", title="(a) pose controller force f_E[0:3] (object frame)")
    ax[1].set(ylabel="N m", title="(b) pose controller torque f_E[3:6] (object frame)")
    _time_panel(ax[0], t, ev, "N")
    _time_panel(ax[1], t, ev, "N m")
    for i in range(n):
        a = ax[2 + i]
        for k, lab in enumerate(AXES):
            a.plot(t, log["f_alloc"][:, i, k], label=f"f_{lab}")
        a.set(ylabel="N", title=f"({chr(99 + i)}) allocated force, vehicle {i} (world)")
        _time_panel(a, t, ev, "N")
    ax[-1].set_xlabel("t [s]")
    style.title(fig, f"{name + ': ' if name else ''}wrench and allocation", ev)
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return fig


def fig8(log, cfg, path: Path, metrics: dict | None = None):
    """Per vehicle (one row, one colour): its attitude and its four motor thrusts (one
    line style per rotor) against the rotor limits."""
    t = log["t"]
    ev = style.event(metrics)
    n = log["vehicle_rpy"].shape[1]
    lo, hi = cfg.vehicles.rotor_thrust
    fig, ax = style.subplots(n, 2, figsize=(13, 2.3 * n + 0.6), sharex=True, squeeze=False)
    for i in range(n):
        col = style.vehicle_color(i)
        a = ax[i, 0]
        for k, lab in enumerate(("roll", "pitch", "yaw")):
            a.plot(t, np.rad2deg(log["vehicle_rpy"][:, i, k]), color=col, ls=style.ROTOR_STYLES[k],
                   label=f"vehicle {i} {lab}")
        a.set(ylabel="deg", title=f"vehicle {i} attitude")
        _time_panel(a, t, ev, "deg")
        a = ax[i, 1]
        for k in range(4):
            a.plot(t, log["rotor_thrust"][:, i, k], color=col, ls=style.ROTOR_STYLES[k], lw=1.1,
                   label=f"vehicle {i} rotor {k + 1}")
        a.set(ylabel="N", title=f"vehicle {i} motor thrusts (limits {lo:g}, {hi:g} N: dotted grey)")
        style.mark_event(a, ev, style.finite_end(t))
        style.floor_span(a, "N")
        view = a.get_ylim()  # the thrusts' span: the limits are drawn only where it reaches them
        for x in (lo, hi):
            a.axhline(x, color="0.4", lw=0.9, ls=(0, (1, 2)))
        a.set_ylim(view)
        style.legend_outside(a)
    ax[-1, 0].set_xlabel("t [s]")
    ax[-1, 1].set_xlabel("t [s]")
    style.title(fig, f"{cfg.name}: vehicle attitudes and motor thrusts", ev)
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return fig


def fig_margins(log, path: Path, metrics: dict | None = None, name: str = ""):
    """The eight margins chi of (13) per vehicle (one colour per vehicle, as in Fig. 8)."""
    t = log["t"]
    ev = style.event(metrics)
    chi = log["chi"]
    fig, ax = style.subplots(4, 2, figsize=(12, 9), sharex=True)
    for j, a in enumerate(ax.T.ravel()):
        for i in range(chi.shape[1]):
            a.plot(t, chi[:, i, j], lw=0.9, color=style.vehicle_color(i), label=f"vehicle {i}")
        a.axhline(0.0, color="k", lw=0.7, ls="--", label="χ = 0 (bound)")
        a.set(title=f"χ {NAMES[j]} (≤ 0 holds)", ylabel=UNITS[j])
        style.mark_event(a, ev, style.finite_end(t))
        style.floor_span(a, UNITS[j])
    h, lab = ax[0, 0].get_legend_handles_labels()
    fig.legend(h, lab, loc="outside right upper", fontsize=8)
    ax[-1, 0].set_xlabel("t [s]")
    ax[-1, 1].set_xlabel("t [s]")
    style.title(fig, f"{name + ': ' if name else ''}constraint margins", ev)
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return fig


def write_all(log, cfg, out: Path, metrics: dict | None = None) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "fig6_path_errors.png", out / "fig7_wrench_allocation.png",
             out / "fig8_attitude_motors.png", out / "constraint_margins.png"]
    fig6(log, cfg, paths[0], metrics)
    fig7(log, paths[1], metrics, cfg.name)
    fig8(log, cfg, paths[2], metrics)
    fig_margins(log, paths[3], metrics, cfg.name)
    return paths
