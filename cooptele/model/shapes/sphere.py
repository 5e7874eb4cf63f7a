"""A sphere: size (radius,)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from cooptele.model.shapes import Shape, register


def surface(size, azimuth, height):
    c, s = jnp.cos(azimuth), jnp.sin(azimuth)
    rad = size[0]
    rho = jnp.sqrt(jnp.maximum(rad**2 - height**2, 1e-12))
    p = jnp.stack([rho * c, rho * s, height])
    return p, p / rad


# one compiled program, not an eager op each (every sweep and mission builds a cover)
@jax.jit
def cover_surface(radius: jax.Array) -> tuple[jax.Array, jax.Array]:
    """A sphere of ``radius`` covered exactly by itself: centres (1, 3), radii (1,)."""
    r = jnp.asarray(radius, dtype=float)
    return jnp.zeros((1, 3), r.dtype), r[None]


register(Shape(
    name="sphere", n_size=1, size_doc="(radius,)", surface=surface,
    half_height=lambda size: size[0], characteristic_size=lambda size: 2 * size[0],
    inertia=lambda m, size: jnp.full(3, 0.4 * m * size[0] ** 2), geom=lambda size: ("sphere", f"{size[0]}"),
    cover=lambda size: cover_surface(size[0]),
))
