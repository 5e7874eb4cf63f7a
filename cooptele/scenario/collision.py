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
    """

    ground_z: jax.Array
    box_center: jax.Array
    box_half: jax.Array
    target: jax.Array
    start: jax.Array
    completion_radius: jax.Array
    camera: jax.Array
    temperature: jax.Array


def paper_environment(**overrides) -> Environment:
    """Sec. IV scenario: box 3x6x3 m at (-2,0,0), ground z=-1, start 0, target (-7,0,0).

    The numbers live once, in ``cooptele.config.master_schema.EnvironmentConfig``;
    keywords override fields."""
    from cooptele.config.master_schema import EnvironmentConfig

    return EnvironmentConfig().to_params().replace(**{k: jnp.asarray(v, dtype=float) for k, v in overrides.items()})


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


def sphere_cover_sphere(radius: jax.Array) -> tuple[jax.Array, jax.Array]:
    """A sphere of ``radius`` covered exactly by itself: centres (1, 3), radii (1,)."""
    r = jnp.asarray(radius, dtype=float)
    return jnp.zeros((1, 3), r.dtype), r[None]


def _max_corner_distance(centre: jax.Array, corners: jax.Array) -> jax.Array:
    """Largest distance () from ``centre`` (3,) to ``corners`` (4, 3)."""
    return jnp.max(safe_norm(corners - centre))


def sphere_cover_cylinder(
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


def sphere_cover_box(half: jax.Array, n: int = 2) -> tuple[jax.Array, jax.Array]:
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
