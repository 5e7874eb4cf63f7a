"""Team-versus-obstacle clearance: sphere covers, exact obstacle SDFs, line of sight.

The team (object, tools, rotor discs) is covered by spheres; the environment holds the
ground plane ``z = ground_z`` and axis-aligned boxes (Sec. IV: a 3 x 6 x 3 m box centred at
(-2, 0, 0), ground 1 m below the start). The clearance is the minimum over parts and
obstacles of ``sdf_obstacle(centre) - radius`` (exact for a sphere against a convex
obstacle while outside; a signed penetration measure inside). It feeds (24)-(25)
(``d``, ``n_o``, ``v``) and the collision metrics (hard ``d`` and a soft-min ``d_soft``).

Shapes: ``P`` parts (spheres), ``B`` boxes, ``O = 1 + B`` obstacles (index 0 = ground,
``1 + b`` = box ``b``). Units: m, m/s. Everything is for one sample; vmap from outside.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from cooptele.struct import pytree_dataclass


def safe_norm(x: jax.Array, axis: int = -1) -> jax.Array:
    """Euclidean norm with a finite (zero) gradient at ``x = 0``."""
    sq = jnp.sum(x * x, axis=axis)
    pos = sq > 0.0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


@pytree_dataclass
class Environment:
    """Obstacles and mission geometry (world frame, z up).

    Attributes:
      ground_z: ()  height of the ground plane, m.
      box_center: (B, 3)  centres of the axis-aligned boxes, m.
      box_half: (B, 3)  half extents of the boxes, m.
      target: (3,)  mission target for the object CoM, m.
      start: (3,)  initial object CoM, m.
      completion_radius: ()  mission complete when ``|p_o - target| <`` this, m.
      camera: (3,)  position of the operator's single fixed camera, m.
      temperature: ()  soft-min temperature of ``d_soft``, m.
      start_clearance: ()  a team starting closer than this to an obstacle is an invalid start, m.
    """

    ground_z: jax.Array
    box_center: jax.Array
    box_half: jax.Array
    target: jax.Array
    start: jax.Array
    completion_radius: jax.Array
    camera: jax.Array
    temperature: jax.Array
    start_clearance: jax.Array


@pytree_dataclass
class Clearance:
    """Nearest team-obstacle pair and its smooth counterpart.

    Attributes:
      d: ()  signed clearance, min over parts and obstacles, m (<= 0: collision).
      n_o: (3,)  unit vector pointing away from the obstacle at the nearest pair.
      v: ()  velocity of the nearest part toward the obstacle, ``-v_p . n_o`` (positive
        when approaching), m/s.
      index: ()  int, index of the nearest part.
      obstacle: ()  int, index of the nearest obstacle (0 = ground, 1 + b = box b).
      d_pairs: (P, O)  clearance of every part to every obstacle, m.
      d_soft: ()  soft-min of ``d_pairs``: ``-T logsumexp(-d_pairs/T)`` (<= d), m.
      n_soft: (3,)  softmax(-d_pairs/T)-weighted mean of the normals, normalised.
      v_soft: ()  softmax-weighted mean approach speed, m/s.
    """

    d: jax.Array
    n_o: jax.Array
    v: jax.Array
    index: jax.Array
    obstacle: jax.Array
    d_pairs: jax.Array
    d_soft: jax.Array
    n_soft: jax.Array
    v_soft: jax.Array


# --------------------------------------------------------------------------- obstacles


def box_sdf(p: jax.Array, center: jax.Array, half: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Exact signed distance of point ``p`` (3,) to an axis-aligned box, and its unit normal.

    ``q = |p - c| - h``; ``sdf = |max(q, 0)| + min(max_i q_i, 0)``. The normal (3,) is
    the SDF gradient: toward ``p`` from the nearest box point outside, the nearest
    face's outward normal inside (or on the surface).
    """
    rel = p - center
    s = jnp.where(rel >= 0.0, 1.0, -1.0)
    q = jnp.abs(rel) - half
    q_pos = jnp.maximum(q, 0.0)
    out_norm = safe_norm(q_pos)
    q_max = jnp.max(q)
    d = out_norm + jnp.minimum(q_max, 0.0)
    outside = q_max > 0.0
    n_out = s * q_pos / jnp.where(outside, out_norm, 1.0)
    n_in = s * jax.nn.one_hot(jnp.argmax(q), 3, dtype=p.dtype)
    return d, jnp.where(outside, n_out, n_in)


def ground_sdf(p: jax.Array, ground_z: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Signed height ``p_z - ground_z`` () of ``p`` (3,) above the ground, and normal +z."""
    return p[2] - ground_z, jnp.array([0.0, 0.0, 1.0], dtype=p.dtype)


def point_obstacle_sdf(p: jax.Array, env: Environment) -> tuple[jax.Array, jax.Array]:
    """SDFs (O,) and unit normals (O, 3) of point ``p`` (3,) to every obstacle."""
    d_g, n_g = ground_sdf(p, env.ground_z)
    d_b, n_b = jax.vmap(box_sdf, in_axes=(None, 0, 0))(p, env.box_center, env.box_half)
    return jnp.concatenate([d_g[None], d_b]), jnp.concatenate([n_g[None], n_b], axis=0)


def clearance(
    centers: jax.Array, radii: jax.Array, velocities: jax.Array, env: Environment
) -> Clearance:
    """Clearance of a sphere-covered team to the environment.

    Args:
      centers: (P, 3) sphere centres, world, m.
      radii: (P,) sphere radii, m.
      velocities: (P, 3) velocities of the sphere centres, m/s.
      env: obstacles (ground + boxes) and the soft-min temperature.
    """
    sdf, normals = jax.vmap(point_obstacle_sdf, in_axes=(0, None))(centers, env)  # (P,O),(P,O,3)
    d_pairs = sdf - radii[:, None]
    approach = -jnp.einsum("pk,pok->po", velocities, normals)  # (P, O)
    n_obs = d_pairs.shape[1]
    flat = jnp.argmin(d_pairs)
    index, obstacle = flat // n_obs, flat % n_obs
    tau = env.temperature
    logits = -d_pairs / tau
    w = jax.nn.softmax(logits.reshape(-1)).reshape(d_pairs.shape)
    n_mix = jnp.einsum("po,pok->k", w, normals)
    return Clearance(
        d=d_pairs[index, obstacle],
        n_o=normals[index, obstacle],
        v=approach[index, obstacle],
        index=index,
        obstacle=obstacle,
        d_pairs=d_pairs,
        d_soft=-tau * jax.nn.logsumexp(logits),
        n_soft=n_mix / jnp.maximum(safe_norm(n_mix), 1e-12),
        v_soft=jnp.sum(w * approach),
    )


def collided(c: Clearance) -> jax.Array:
    """Collision flag () bool: ``d <= 0``."""
    return c.d <= 0.0


def segment_hits_box(
    a: jax.Array, b: jax.Array, center: jax.Array, half: jax.Array
) -> jax.Array:
    """Whether the segment ``a -> b`` ((3,) each) meets the closed box (slab test); () bool."""
    lo, hi = center - half, center + half
    delta = b - a
    par = jnp.abs(delta) < 1e-12
    safe = jnp.where(par, 1.0, delta)
    t1, t2 = (lo - a) / safe, (hi - a) / safe
    inside_slab = (a >= lo) & (a <= hi)
    t_lo = jnp.where(par, jnp.where(inside_slab, -jnp.inf, jnp.inf), jnp.minimum(t1, t2))
    t_hi = jnp.where(par, jnp.where(inside_slab, jnp.inf, -jnp.inf), jnp.maximum(t1, t2))
    t_enter = jnp.maximum(jnp.max(t_lo), 0.0)
    t_exit = jnp.minimum(jnp.min(t_hi), 1.0)
    return t_enter <= t_exit


def line_of_sight(eye: jax.Array, points: jax.Array, env: Environment) -> jax.Array:
    """Visibility (K,) bool of each point (K, 3) from ``eye`` (3,): no box cuts the sight line."""

    def visible(p):
        hits = jax.vmap(segment_hits_box, in_axes=(None, None, 0, 0))(
            eye, p, env.box_center, env.box_half
        )
        return ~jnp.any(hits)

    return jax.vmap(visible)(points)


# --------------------------------------------------------------------------- sphere covers


def segment_spheres(
    a: jax.Array, b: jax.Array, radius: jax.Array, n: int = 4
) -> tuple[jax.Array, jax.Array]:
    """Chain of ``n`` spheres covering a rod of ``radius`` from ``a`` to ``b`` ((3,) each).

    Centres at the midpoints of ``n`` equal sub-segments, radii
    ``sqrt(radius^2 + (L/2n)^2)`` so each sub-cylinder is enclosed. Returns (n, 3), (n,).
    """
    a = jnp.asarray(a, dtype=float)
    b = jnp.asarray(b, dtype=float)
    s = (jnp.arange(n) + 0.5) / n
    centres = a + s[:, None] * (b - a)
    half_len = safe_norm(b - a) / (2.0 * n)
    r = jnp.sqrt(jnp.asarray(radius, dtype=float) ** 2 + half_len**2)
    return centres, jnp.full((n,), r)


def rotor_spheres(rotor_centres: jax.Array, prop_radius: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Each rotor disc as a sphere of the propeller radius at its hub: (R, 3), (R,)."""
    c = jnp.asarray(rotor_centres, dtype=float)
    return c, jnp.full((c.shape[0],), jnp.asarray(prop_radius, dtype=c.dtype))


def rigid_points(
    p: jax.Array, R: jax.Array, v: jax.Array, omega: jax.Array, body_points: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """World positions and velocities (P, 3) of body-fixed points (P, 3).

    p: (3,) body origin, R: (3, 3) body-to-world rotation, v: (3,) origin velocity,
    omega: (3,) angular velocity in the world frame.
    """
    arm = body_points @ R.T
    return p + arm, v + jnp.cross(omega, arm)
