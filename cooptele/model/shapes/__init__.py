"""Object shapes: one module per shape, registered in :data:`SHAPES`.

A shape says how many numbers ``object.size`` takes, where a contact lies on its surface,
its half height, characteristic size, uniform-solid inertia, MuJoCo geom and a sphere
cover of its surface (for obstacle clearance). A new shape is one module here that
calls :func:`register`, imported below (or by the user before loading a config).
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class Shape:
    """One object shape; ``size`` is the config's ``object.size`` tuple (m).

    Attributes:
      name: the config's ``object.shape``.
      n_size: how many numbers ``size`` takes; ``size_doc`` says what they are.
      surface: (size, azimuth rad, height m) -> (point (3,), outward normal (3,)), jnp,
        object frame (CoM at the origin, z the symmetry axis).
      half_height: size -> m, the top of the object above the CoM.
      characteristic_size: size -> m, the largest extent (the reference of contact offsets).
      inertia: (mass kg, size) -> (3,) kg m^2, principal moments of the uniform solid.
      geom: size -> (MuJoCo geom type, its size attribute).
      cover: size -> (centres (P, 3), radii (P,)) spheres covering the surface.
      planar_offsets: an offset moves the contact within a flat face (exact translation);
        otherwise it is mapped through the surface parametrisation.
    """

    name: str
    n_size: int
    size_doc: str
    surface: Callable
    half_height: Callable
    characteristic_size: Callable
    inertia: Callable
    geom: Callable
    cover: Callable
    planar_offsets: bool = False


SHAPES: dict[str, Shape] = {}


def register(shape: Shape) -> Shape:
    """Add ``shape`` to :data:`SHAPES` under its name (a later one replaces it)."""
    SHAPES[shape.name] = shape
    return shape


def get(name: str) -> Shape:
    if name not in SHAPES:
        raise ValueError(f"unknown object shape {name!r}; known: {', '.join(sorted(SHAPES))}")
    return SHAPES[name]


def v(a) -> str:
    """MJCF number list."""
    return " ".join(f"{float(x):.10g}" for x in jnp.ravel(jnp.asarray(a)))


from cooptele.model.shapes import box, cylinder, sphere  # noqa: E402,F401  (register the built-in shapes)
