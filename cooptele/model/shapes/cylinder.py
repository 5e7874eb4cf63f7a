"""A cylinder: size (radius, height), axis along the object's z."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from cooptele.model.shapes import Shape, register


def surface(size, azimuth, height):
    c, s = jnp.cos(azimuth), jnp.sin(azimuth)
    rad = size[0]
    return jnp.stack([rad * c, rad * s, height]), jnp.stack([c, s, 0.0 * c])


def inertia(m, size):
    r, h = size
    return jnp.array([m * (3 * r * r + h * h) / 12, m * (3 * r * r + h * h) / 12, m * r * r / 2])


def _max_corner_distance(centre, corners):
    """Largest distance () from ``centre`` (3,) to ``corners`` (4, 3)."""
    return jnp.max(jnp.sqrt(jnp.sum((corners - centre) ** 2, axis=-1)))


# one compiled program, not an eager op each (every sweep and mission builds a cover)
@functools.partial(jax.jit, static_argnames=("n_theta", "n_z", "n_r"))
def cover_surface(
    radius: jax.Array, height: jax.Array, n_theta: int = 8, n_z: int = 3, n_r: int = 1
) -> tuple[jax.Array, jax.Array]:
    """Cover of a cylinder's surface (axis = body z, centred at the origin).

    The lateral surface is cut into ``n_theta x n_z`` patches and each cap into
    ``n_r x n_theta`` annular sectors; each patch gets a sphere centred on the surface
    at its mid-parameter with the radius reaching its farthest corner (so every
    surface point is covered). Returns centres (N, 3) and radii (N,), m,
    ``N = n_theta (n_z + 2 n_r)``.
    """
    R = jnp.asarray(radius, dtype=float)
    H = jnp.asarray(height, dtype=float)
    dth = 2.0 * jnp.pi / n_theta
    th = (jnp.arange(n_theta) + 0.5) * dth  # (n_theta,)

    def on_circle(r, t, z):
        return jnp.stack([r * jnp.cos(t), r * jnp.sin(t), z], axis=-1)

    # Lateral patches.
    dz = H / n_z
    zc = -0.5 * H + (jnp.arange(n_z) + 0.5) * dz
    T, Z = jnp.meshgrid(th, zc, indexing="ij")
    lat_c = on_circle(R, T, Z).reshape(-1, 3)
    lat_corners = jnp.stack(
        [
            on_circle(R, T + sa * 0.5 * dth, Z + sz * 0.5 * dz).reshape(-1, 3)
            for sa in (-1.0, 1.0)
            for sz in (-1.0, 1.0)
        ],
        axis=1,
    )  # (n, 4, 3)
    lat_r = jax.vmap(_max_corner_distance)(lat_c, lat_corners)

    # Cap sectors (top and bottom).
    dr = R / n_r
    rc = (jnp.arange(n_r) + 0.5) * dr
    Rr, Tt = jnp.meshgrid(rc, th, indexing="ij")
    caps_c, caps_r = [], []
    for zcap in (0.5 * H, -0.5 * H):
        c = on_circle(Rr, Tt, jnp.full_like(Rr, zcap)).reshape(-1, 3)
        corners = jnp.stack(
            [
                on_circle(Rr + sr * 0.5 * dr, Tt + sa * 0.5 * dth, jnp.full_like(Rr, zcap)).reshape(
                    -1, 3
                )
                for sr in (-1.0, 1.0)
                for sa in (-1.0, 1.0)
            ],
            axis=1,
        )
        caps_c.append(c)
        caps_r.append(jax.vmap(_max_corner_distance)(c, corners))
    centres = jnp.concatenate([lat_c] + caps_c, axis=0)
    radii = jnp.concatenate([lat_r] + caps_r, axis=0)
    return centres, radii


register(Shape(
    name="cylinder", n_size=2, size_doc="(radius, height)", surface=surface,
    half_height=lambda size: size[1] / 2, characteristic_size=lambda size: max(2 * size[0], size[1]),
    inertia=inertia, geom=lambda size: ("cylinder", f"{size[0]} {size[1] / 2}"),
    cover=lambda size: cover_surface(size[0], size[1]),
))

