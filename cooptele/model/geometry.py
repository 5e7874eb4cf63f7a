"""Grasp geometry: contact points on the object surface, contact frames, the
vehicles' positions (4) and the grasp matrix (3).

Everything is in the object frame B_o. A contact is placed by its surface
coordinates (azimuth about the object z axis, height above the CoM); the
tool runs from the contact along the outward normal n_i for ``tool_length``
to the spherical joint, which is the vehicle's CoM. A true contact differs
from the nominal one by an offset (tangential arc length, vertical) on the
surface; the tool is rigid, so the vehicle moves with it.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from cooptele import so3
from cooptele.model import shapes
from cooptele.errors import ConfigError
from cooptele.struct import pytree_dataclass


@pytree_dataclass
class Grasp:
    """Geometry of the n tools, object frame B_o. Shapes with n vehicles.

    Attributes:
      contact: (n, 3) m, contact points O_c^i.
      frame: (n, 3, 3) contact frames C_i, columns (o_i, t_i, n_i), n_i outward.
      r: (n, 3) m, vehicle CoM / spherical joint r_i of (3)-(4).
      r_b: (n, 3) m, joint minus contact point (the lever of the disc torque).
      neutral: (n, 3, 3) vehicle attitude at zero joint rotation; its z column is
        the spherical-joint cone axis of (9).
    """

    contact: jax.Array
    frame: jax.Array
    r: jax.Array
    r_b: jax.Array
    neutral: jax.Array

    @property
    def cone_axis(self):
        return self.neutral[:, :, 2]


def surface_point(shape: str, size, azimuth, height):
    """Point and outward normal on the object surface at (azimuth rad, height m)."""
    return shapes.get(shape).surface(size, azimuth, height)


def contact_frame(normal):
    """(o, t, n) columns: t horizontal (direction of increasing azimuth), o = t x n."""
    up = jnp.array([0.0, 0.0, 1.0])
    t = jnp.cross(up, normal)
    tn = jnp.linalg.norm(t)
    t = jnp.where(tn > 1e-6, t / jnp.maximum(tn, 1e-12), jnp.array([0.0, 1.0, 0.0]))
    o = jnp.cross(t, normal)
    return jnp.stack([o, t, normal], axis=-1)


def _one_contact(shape, size, azimuth, height, offset):
    """Shift (azimuth, height) by an on-surface offset (arc m, vertical m).

    On a flat face (a box's) the shift is an exact translation in the face plane;
    elsewhere it maps through the surface parametrisation (exact along a cylinder's
    arc, first order in the offset on a sphere).
    """
    if shapes.get(shape).planar_offsets:
        p, n = surface_point(shape, size, azimuth, height)
        t = contact_frame(n)[:, 1]
        return p + offset[0] * t + offset[1] * jnp.array([0.0, 0.0, 1.0]), n
    def point(a, h):
        return surface_point(shape, size, a, h)[0]

    _, dp_da = jax.jvp(lambda a: point(a, height), (azimuth,), (jnp.ones_like(azimuth),))
    _, dp_dh = jax.jvp(lambda h: point(azimuth, h), (height,), (jnp.ones_like(height),))
    da = offset[0] / jnp.maximum(jnp.linalg.norm(dp_da), 1e-9)
    dh = offset[1] / jnp.maximum(jnp.linalg.norm(dp_dh), 1e-9)
    return surface_point(shape, size, azimuth + da, height + dh)


def make_grasp(shape: str, size, azimuths, heights, tool_length, offsets=None) -> Grasp:
    """Grasp for contacts at (azimuths (n,) rad, heights (n,) m), shifted by offsets (n, 2) m.

    The vehicles' neutral attitude is fixed to the tool as built for the
    nominal contact: a shifted contact turns the tool and the neutral with it.
    """
    azimuths = jnp.asarray(azimuths)
    heights = jnp.asarray(heights)
    size = jnp.asarray(size)
    zero = jnp.zeros((azimuths.shape[0], 2), azimuths.dtype)
    offsets = zero if offsets is None else jnp.asarray(offsets)
    one = lambda a, h, d: _one_contact(shape, size, a, h, d)  # noqa: E731
    _, n_nom = jax.vmap(one)(azimuths, heights, zero)
    p, n = jax.vmap(one)(azimuths, heights, offsets)
    f_nom = jax.vmap(contact_frame)(n_nom)
    f_true = jax.vmap(contact_frame)(n)
    r_b = tool_length * n
    neutral = jnp.einsum("nij,nkj->nik", f_true, f_nom)  # R_tool_true R_tool_nom^T
    return Grasp(contact=p, frame=f_true, r=p + r_b, r_b=r_b, neutral=neutral)


def grasp_matrix(r):
    """G of (3) in the object frame: (6, 3n); wrench = G f for thrusts f (3n,) in B_o."""
    n = r.shape[0]
    top = jnp.tile(jnp.eye(3, dtype=r.dtype), (1, n))
    bottom = jnp.concatenate([so3.skew(r[i]) for i in range(n)], axis=1)
    return jnp.concatenate([top, bottom], axis=0)


# ----------------------------------------------------------------------------- from config


def layout(cfg):
    """Nominal (azimuths rad (n,), heights m (n,)) of a validated ScenarioConfig."""
    n = cfg.vehicles.count
    c = cfg.contacts
    if c.azimuths_deg is None:
        az = [math.radians(c.azimuth0_deg) + 2 * math.pi * i / n for i in range(n)]
    else:
        az = [math.radians(a) for a in c.azimuths_deg]
    h = list(c.heights) if isinstance(c.heights, tuple) else [c.heights] * n
    return np.asarray(az), np.asarray(h, dtype=float)


def grasp_from_config(cfg, offsets=None) -> Grasp:
    """Nominal grasp (offsets None) or the true one for per-contact offsets (n, 2) m."""
    az, h = layout(cfg)
    if offsets is None and cfg.contacts.offsets is not None:
        offsets = np.asarray(cfg.contacts.offsets)
    return make_grasp(cfg.object.shape, cfg.object.size, az, h, cfg.contacts.tool_length, offsets)


def sample_offsets(key, n: int, max_offset):
    """Offsets (n, 2) m drawn uniformly in a disc of radius ``max_offset`` on the surface."""
    k1, k2 = jax.random.split(key)
    rho = max_offset * jnp.sqrt(jax.random.uniform(k1, (n,)))
    ang = jax.random.uniform(k2, (n,), minval=0.0, maxval=2 * jnp.pi)
    return jnp.stack([rho * jnp.cos(ang), rho * jnp.sin(ang)], -1)


def half_height(cfg) -> float:
    return shapes.get(cfg.object.shape).half_height(cfg.object.size)


def _joint_gap(cfg, tool_length) -> float:
    """Smallest distance between two vehicles' joints with the nominal contacts and this tool length."""
    az, h = layout(cfg)
    o = cfg.object
    r = np.asarray(make_grasp(o.shape, o.size, az, h, tool_length).r)
    return float((np.linalg.norm(r[:, None] - r[None], axis=-1) + np.eye(len(r)) * 1e9).min())


def check_grasp(cfg) -> None:
    """Refuse a layout that cannot be flown: contacts off the surface, rank(G) < 6,
    vehicles whose rotor discs overlap (saying which tool length would do). Raises
    ConfigError naming the key."""
    az, h = layout(cfg)
    hh = half_height(cfg)
    limit = 0.95 * hh
    if np.any(np.abs(h) > limit):
        raise ConfigError(
            f"contacts.heights: each must lie within ±{limit:.3g} m of the CoM on this {cfg.object.shape} (got {h.tolist()})"
        )
    g = grasp_from_config(cfg, offsets=np.zeros((cfg.vehicles.count, 2)))
    r = np.asarray(g.r)
    # rank of the grasp matrix of the joints relative to their centroid, scaled to unit size:
    # a property of the layout, not of its size
    d = r - r.mean(0)
    sv = np.linalg.svd(np.asarray(grasp_matrix(d / max(np.abs(d).max(), 1e-12))), compute_uv=False)
    if sv[-1] < 1e-6 * sv[0]:
        rank = int(np.sum(sv > 1e-6 * sv[0]))
        raise ConfigError(
            f"contacts: grasp matrix (3) has rank {rank} < 6 (the spherical joints are collinear); "
            "spread contacts.azimuths_deg or contacts.heights"
        )
    reach = cfg.vehicles.arm_length + cfg.vehicles.rotor_radius
    gap = _joint_gap(cfg, cfg.contacts.tool_length)
    if gap < 2 * reach:
        hint = "spread the contacts (contacts.azimuths_deg, contacts.heights) or use a larger object"
        longest = 5.0  # the schema's bound on contacts.tool_length
        if _joint_gap(cfg, longest) >= 2 * reach:
            lo, hi = cfg.contacts.tool_length, longest
            for _ in range(40):  # the gap grows with the tool length: bisection
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if _joint_gap(cfg, mid) >= 2 * reach else (mid, hi)
            hint = (f"with {cfg.vehicles.count} vehicles on this object use contacts.tool_length >= {hi:.3f} m, "
                    f"or {hint}")
        raise ConfigError(
            f"contacts: two vehicles' rotor discs overlap (joints {gap:.3f} m apart < 2 x "
            f"(arm_length + rotor_radius) = {2 * reach:.3f} m); {hint}"
        )
