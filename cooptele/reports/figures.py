"""Figures like the paper's Figs. 6-8 from one flight's time series (a dict of arrays)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cooptele.fileio import save_figure  # noqa: E402

from cooptele.allocation.constraints import NAMES, UNITS  # noqa: E402
from cooptele.model.geometry import grasp_from_config  # noqa: E402

BOX = dict(center=(-2.0, 0.0, 0.0), size=(3.0, 6.0, 3.0))  # the paper's Sec. IV obstacle


def team_radius(cfg) -> float:
    """m, circumscribed radius of the team about the object CoM (the paper's r)."""
    r = np.asarray(grasp_from_config(cfg, offsets=np.zeros((cfg.vehicles.count, 2))).r)
    return float(np.max(np.linalg.norm(r, axis=1)) + cfg.vehicles.arm_length + cfg.vehicles.rotor_radius)


def fig6(log, cfg, path: Path):
    t = log["t"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    c, s = BOX["center"], BOX["size"]
    a.add_patch(plt.Rectangle((c[0] - s[0] / 2, c[1] - s[1] / 2), s[0], s[1], color="0.8", label="obstacle"))
    a.plot(log["p_d"][:, 0], log["p_d"][:, 1], "--", label="desired")
    a.plot(log["p"][:, 0], log["p"][:, 1], label="actual")
    a.set(xlabel="x [m]", ylabel="y [m]", title="(a) object CoM path, xy plane", aspect="equal")
    a.legend(loc="best")
    r = team_radius(cfg)
    b.plot(t, log["pos_err"] / r, label=f"|x̃|/r (r = {r:.2f} m)")
    b.set(xlabel="t [s]", ylabel="normalised position error", title="(b) tracking errors")
    b2 = b.twinx()
    b2.plot(t, np.rad2deg(log["att_err"]), "C1", label="attitude error")
    b2.set_ylabel("attitude error [deg]")
    h1, l1 = b.get_legend_handles_labels()
    h2, l2 = b2.get_legend_handles_labels()
    b.legend(h1 + h2, l1 + l2, loc="upper left", fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def fig7(log, path: Path):
    t = log["t"]
    n = log["f_alloc"].shape[1]
    fig, ax = plt.subplots(2 + n, 1, figsize=(8, 2.1 * (2 + n)), sharex=True)
    for k, lab in enumerate("xyz"):
        ax[0].plot(t, log["f_E"][:, k], label=f"F_{lab}")
        ax[1].plot(t, log["f_E"][:, 3 + k], label=f"τ_{lab}")
    ax[0].set(ylabel="N", title="(a) pose controller force f_E[0:3] (object frame)")
    ax[1].set(ylabel="N m", title="(b) pose controller torque f_E[3:6]")
    for i in range(n):
        for k, lab in enumerate("xyz"):
            ax[2 + i].plot(t, log["f_alloc"][:, i, k], label=f"f_{lab}")
        ax[2 + i].set(ylabel="N", title=f"({chr(99 + i)}) allocated force, vehicle {i} (world)")
    for a in ax:
        a.legend(loc="upper right", ncol=3, fontsize=8)
    ax[-1].set_xlabel("t [s]")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def fig8(log, cfg, path: Path):
    t = log["t"]
    n = log["vehicle_rpy"].shape[1]
    fig, ax = plt.subplots(n, 2, figsize=(11, 2.4 * n), sharex=True, squeeze=False)
    for i in range(n):
        for k, lab in enumerate(("roll", "pitch", "yaw")):
            ax[i, 0].plot(t, np.rad2deg(log["vehicle_rpy"][:, i, k]), label=lab)
        ax[i, 0].set(ylabel="deg", title=f"vehicle {i} attitude")
        for k in range(4):
            ax[i, 1].plot(t, log["rotor_thrust"][:, i, k], label=f"T{k + 1}")
        lo, hi = cfg.vehicles.rotor_thrust
        ax[i, 1].axhline(hi, color="k", lw=0.6, ls=":")
        ax[i, 1].set(ylabel="N", title=f"vehicle {i} motor thrusts (limit {hi:g} N)")
        ax[i, 0].legend(loc="upper right", ncol=3, fontsize=8)
        ax[i, 1].legend(loc="upper right", ncol=4, fontsize=8)
    ax[-1, 0].set_xlabel("t [s]")
    ax[-1, 1].set_xlabel("t [s]")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def fig_margins(log, path: Path):
    t = log["t"]
    chi = log["chi"]
    fig, ax = plt.subplots(4, 2, figsize=(11, 9), sharex=True)
    for j, a in enumerate(ax.T.ravel()):
        for i in range(chi.shape[1]):
            a.plot(t, chi[:, i, j], lw=0.9, label=f"vehicle {i}")
        a.axhline(0.0, color="r", lw=0.7)
        a.set(title=f"χ {NAMES[j]} (≤ 0 holds)", ylabel=UNITS[j])
    ax[0, 0].legend(fontsize=8)
    ax[-1, 0].set_xlabel("t [s]")
    ax[-1, 1].set_xlabel("t [s]")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def write_all(log, cfg, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "fig6_path_errors.png", out / "fig7_wrench_allocation.png",
             out / "fig8_attitude_motors.png", out / "constraint_margins.png"]
    fig6(log, cfg, paths[0])
    fig7(log, paths[1])
    fig8(log, cfg, paths[2])
    fig_margins(log, paths[3])
    return paths
