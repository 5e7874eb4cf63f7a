"""A box: size (x, y, z) full lengths; a contact lies on the face its azimuth meets."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from cooptele.model.shapes import Shape, register, v


def surface(size, azimuth, height):
    c, s = jnp.cos(azimuth), jnp.sin(azimuth)
    a, b = size[0] / 2, size[1] / 2
    tx = a / jnp.maximum(jnp.abs(c), 1e-9)
    ty = b / jnp.maximum(jnp.abs(s), 1e-9)
    on_x = tx <= ty
    t = jnp.where(on_x, tx, ty)
    n = jnp.where(on_x, jnp.stack([jnp.sign(c), 0.0, 0.0]), jnp.stack([0.0, jnp.sign(s), 0.0]))
    return jnp.stack([t * c, t * s, height]), n


def inertia(m, size):
    a, b, c = size
    return jnp.array([m * (b * b + c * c), m * (a * a + c * c), m * (a * a + b * b)]) / 12


# one compiled program, not an eager op each (every sweep and mission builds a cover)
@functools.partial(jax.jit, static_argnames=("n",))
def cover_surface(half: jax.Array, n: int = 2) -> tuple[jax.Array, jax.Array]:
    """Cover of a box's surface (half extents ``half`` (3,), centred at the origin).

    Each face is cut into ``n x n`` rectangles, each covered by the sphere through its
    corners centred at its middle. Returns centres (6 n^2, 3) and radii (6 n^2,), m.
    """
    h = jnp.asarray(half, dtype=float)
    u = -1.0 + (2.0 * jnp.arange(n) + 1.0) / n  # patch centres in [-1, 1]
    centres, radii = [], []
    for k in range(3):
        i, j = [a for a in range(3) if a != k]
        U, V = jnp.meshgrid(u, u, indexing="ij")
        for side in (-1.0, 1.0):
            c = jnp.zeros((n * n, 3), h.dtype)
            c = c.at[:, i].set((U * h[i]).reshape(-1))
            c = c.at[:, j].set((V * h[j]).reshape(-1))
            c = c.at[:, k].set(side * h[k])
            centres.append(c)
            r = jnp.sqrt((h[i] / n) ** 2 + (h[j] / n) ** 2)
            radii.append(jnp.full((n * n,), r))
    return jnp.concatenate(centres, axis=0), jnp.concatenate(radii, axis=0)


register(Shape(
    name="box", n_size=3, size_doc="(x, y, z) full lengths", surface=surface,
    half_height=lambda size: size[2] / 2, characteristic_size=lambda size: max(size),
    inertia=inertia, geom=lambda size: ("box", v(jnp.asarray(size) / 2)),
    cover=lambda size: cover_surface(jnp.asarray(size) / 2), planar_offsets=True,
))
