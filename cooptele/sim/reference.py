"""Scripted object reference: a polyline with rounded corners, flown with a
minimum-jerk time law (10 t^3 - 15 t^4 + 6 t^5), orientation zero.

Stands in for the haptic operator when no master is in the loop. Sampled
in NumPy once per config at the control rate: arrays of shape (K, 3).
"""

from __future__ import annotations

import numpy as np

from cooptele.struct import pytree_dataclass


@pytree_dataclass
class Reference:
    """p, v, a: (K, 3) world, at control steps k = 0..K-1 (t = k * T_c)."""

    p: np.ndarray
    v: np.ndarray
    a: np.ndarray


def _rounded_path(waypoints: np.ndarray, radius: float, ds: float = 0.005) -> np.ndarray:
    """Dense points along the polyline with circular-arc corners (tangent continuous)."""
    pts = [waypoints[0]]
    for i in range(1, len(waypoints) - 1):
        a, b, c = waypoints[i - 1], waypoints[i], waypoints[i + 1]
        u1 = (b - a) / np.linalg.norm(b - a)
        u2 = (c - b) / np.linalg.norm(c - b)
        ang = np.arccos(np.clip(u1 @ u2, -1.0, 1.0))
        if ang < 1e-6:
            pts.append(b)
            continue
        cut = min(radius * np.tan(ang / 2), 0.45 * np.linalg.norm(b - a), 0.45 * np.linalg.norm(c - b))
        rad = cut / np.tan(ang / 2)
        p1, p2 = b - cut * u1, b + cut * u2
        normal = u2 - u1
        inward = normal - (normal @ u1) * u1  # toward the inside of the turn, normal to u1
        center = p1 + rad * inward / np.linalg.norm(inward)
        v1, v2 = p1 - center, p2 - center
        m = max(int(np.ceil(rad * ang / ds)), 2)
        for s in np.linspace(0.0, 1.0, m):
            v = np.sin((1 - s) * ang) * v1 + np.sin(s * ang) * v2
            pts.append(center + v / np.sin(ang))
    pts.append(waypoints[-1])
    # resample uniformly in arc length
    pts = np.asarray(pts)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    pts = pts[keep]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    n = max(int(np.ceil(s[-1] / ds)), 2)
    su = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(su, s, pts[:, k]) for k in range(3)], -1), su


def detour(waypoints, corner_radius: float, duration: float, t_control: float, steps: int) -> Reference:
    """Reference along the rounded polyline, reaching its end at ``duration`` s and holding."""
    path, s = _rounded_path(np.asarray(waypoints, float), corner_radius)
    length = s[-1]
    t = np.arange(steps) * t_control
    tau = np.clip(t / duration, 0.0, 1.0)
    sig = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    dsig = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration * (t < duration)
    ddsig = (60 * tau - 180 * tau**2 + 120 * tau**3) / duration**2 * (t < duration)
    st = sig * length
    p = np.stack([np.interp(st, s, path[:, k]) for k in range(3)], -1)
    # path tangent and curvature by finite differences of the arc-length parametrisation
    dp = np.gradient(path, s, axis=0)
    ddp = np.gradient(dp, s, axis=0)
    tan = np.stack([np.interp(st, s, dp[:, k]) for k in range(3)], -1)
    cur = np.stack([np.interp(st, s, ddp[:, k]) for k in range(3)], -1)
    sd, sdd = dsig * length, ddsig * length
    v = tan * sd[:, None]
    a = tan * sdd[:, None] + cur * (sd**2)[:, None]
    return Reference(p=p, v=v, a=a)


def hover(position, steps: int) -> Reference:
    p = np.tile(np.asarray(position, float), (steps, 1))
    return Reference(p=p, v=np.zeros_like(p), a=np.zeros_like(p))


def from_config(cfg, steps: int) -> Reference:
    t_c = cfg.rates.physics_dt * cfg.rates.control_every
    r = cfg.reference
    if r.kind == "hover":
        return hover(cfg.initial.position, steps)
    wp = np.asarray(r.waypoints, float)
    wp = wp - wp[0] + np.asarray(cfg.initial.position)  # the path starts where the object does
    return detour(wp, r.corner_radius, r.duration, t_c, steps)
