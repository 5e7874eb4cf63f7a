"""Clearance: exact box/ground SDFs on hand cases, nearest pair, soft-min, covers, sight lines."""

import jax
import jax.numpy as jnp
import numpy as np
import pydantic
import pytest

from cooptele.config import defaults
from cooptele.config.master_schema import EnvironmentConfig
from cooptele.model.shapes import box, cylinder, sphere
from cooptele.scenario import collision as co

# the paper's literal box: x in [-3.5, -0.5], y in [-3, 3], z in [-1.5, 1.5]; ground -1
ENV = defaults.paper_environment(box_center=[[-2.0, 0.0, 0.0]])
C, H = ENV.box_center[0], ENV.box_half[0]


@pytest.mark.parametrize(
    "p, d, n",
    [
        ((0.0, 0.0, 0.0), 0.5, (1, 0, 0)),  # outside, facing the +x face (the start)
        ((-2.0, 3.5, 0.0), 0.5, (0, 1, 0)),  # outside, +y face
        ((-0.5, 0.0, 0.0), 0.0, (1, 0, 0)),  # on the face
        ((-1.0, 0.0, 0.5), -0.5, (1, 0, 0)),  # inside, nearest face +x
        ((-2.0, -2.8, 0.0), -0.2, (0, -1, 0)),  # inside, nearest face -y
        ((0.0, 0.0, 2.5), np.hypot(0.5, 1.0), (0.5 / np.hypot(0.5, 1.0), 0, 1 / np.hypot(0.5, 1.0))),
        ((0.5, 4.0, 2.5), np.sqrt(3.0), (1 / np.sqrt(3.0),) * 3),  # corner region
        ((-4.5, -4.0, -2.5), np.sqrt(3.0), (-1 / np.sqrt(3.0),) * 3),  # opposite corner
        ((-0.5, 3.0, 1.5), 0.0, (1, 0, 0)),  # exactly on a corner
    ],
)
def test_box_sdf_hand_cases(p, d, n):
    dd, nn = co.box_sdf(jnp.array(p, dtype=float), C, H)
    assert float(dd) == pytest.approx(d, abs=1e-12)
    np.testing.assert_allclose(nn, n, atol=1e-12)


def test_box_sdf_is_exact_and_normal_is_its_gradient():
    pts = jax.random.uniform(jax.random.PRNGKey(0), (400, 3), minval=-7.0, maxval=4.0)
    d, n = jax.vmap(co.box_sdf, in_axes=(0, None, None))(pts, C, H)
    lo, hi = C - H, C + H
    outside = np.any((pts < lo) | (pts > hi), axis=1)
    brute_out = np.linalg.norm(pts - np.clip(pts, lo, hi), axis=1)
    brute_in = -np.min(np.minimum(pts - lo, hi - pts), axis=1)
    np.testing.assert_allclose(d, np.where(outside, brute_out, brute_in), atol=1e-12)
    g = jax.vmap(jax.grad(lambda p: co.box_sdf(p, C, H)[0]))(pts)
    np.testing.assert_allclose(g, n, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)


def test_ground():
    d, n = co.ground_sdf(jnp.array([3.0, 1.0, 0.0]), ENV.ground_z)
    assert float(d) == 1.0
    np.testing.assert_allclose(n, [0, 0, 1])


def test_clearance_nearest_pair_velocity_sign_and_soft_min():
    centers = jnp.array([[0.0, 0.0, 0.0], [2.0, 0.0, -0.5], [1.0, 5.0, 3.0]])
    radii = jnp.array([0.3, 0.2, 0.1])
    vel = jnp.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 0.5], [0.0, 0.0, 0.0]])
    c = co.clearance(centers, radii, vel, ENV)
    # Part 0 to the box: 0.5 - 0.3 = 0.2; part 1 to the ground: 0.5 - 0.2 = 0.3.
    assert float(c.d) == pytest.approx(0.2)
    assert int(c.index) == 0 and int(c.obstacle) == 1
    np.testing.assert_allclose(c.n_o, [1, 0, 0])
    assert float(c.v) == pytest.approx(1.0)  # moving -x, toward the box: approaching > 0
    assert float(c.d_pairs[1, 0]) == pytest.approx(0.3)
    assert float(c.d_soft) <= float(c.d)
    assert not bool(co.collided(c))
    # Part 1 rises away from the ground: negative approach speed on that pair.
    c1 = co.clearance(centers[1:2], radii[1:2], vel[1:2], ENV)
    assert int(c1.obstacle) == 0 and float(c1.v) == pytest.approx(-0.5)
    sharp = co.clearance(centers, radii, vel, ENV.replace(temperature=jnp.asarray(1e-4)))
    assert float(sharp.d_soft) == pytest.approx(0.2, abs=1e-3)
    np.testing.assert_allclose(sharp.n_soft, [1, 0, 0], atol=1e-6)
    assert float(sharp.v_soft) == pytest.approx(1.0, abs=1e-6)


def test_collided_inside_and_touching():
    # A sphere centred 0.25 m from the +x face: clear, touching (d = 0 counts), penetrating.
    for r, hit in [(0.24, False), (0.25, True), (0.26, True)]:
        c = co.clearance(jnp.array([[-0.25, 0.0, 0.0]]), jnp.array([r]), jnp.zeros((1, 3)), ENV)
        assert bool(co.collided(c)) == hit, r


def test_soft_clearance_is_differentiable():
    def f(p):
        return co.clearance(p[None], jnp.array([0.4]), jnp.zeros((1, 3)), ENV).d_soft

    g = jax.grad(f)(jnp.array([0.3, 0.2, 0.1]))
    assert np.all(np.isfinite(g)) and float(g[0]) > 0.0  # moving away from the box helps


def _covered(points, centres, radii, tol=1e-9):
    dist = np.linalg.norm(points[:, None, :] - centres[None], axis=-1)
    return np.all(np.any(dist <= radii[None] + tol, axis=1))


def test_cylinder_cover_covers_its_surface():
    R, Hh = 0.12, 0.30
    c, r = cylinder.cover_surface(R, Hh, n_theta=8, n_z=3, n_r=2)
    assert c.shape == (8 * (3 + 4), 3) and r.shape == (8 * 7,)
    key1, key2, key3 = jax.random.split(jax.random.PRNGKey(1), 3)
    th = jax.random.uniform(key1, (3000,), maxval=2 * np.pi)
    z = jax.random.uniform(key2, (3000,), minval=-Hh / 2, maxval=Hh / 2)
    side = np.stack([R * np.cos(th), R * np.sin(th), z], 1)
    rho = R * np.sqrt(jax.random.uniform(key3, (3000,)))
    caps = np.stack([rho * np.cos(th), rho * np.sin(th), np.sign(z) * Hh / 2], 1)
    assert _covered(side, np.asarray(c), np.asarray(r))
    assert _covered(caps, np.asarray(c), np.asarray(r))
    # Centres lie on the surface.
    on_side = np.isclose(np.linalg.norm(c[:, :2], axis=1), R)
    on_cap = np.isclose(np.abs(c[:, 2]), Hh / 2)
    assert np.all(on_side | on_cap)


def test_box_and_sphere_covers():
    half = jnp.array([0.2, 0.1, 0.05])
    c, r = box.cover_surface(half, n=3)
    assert c.shape == (54, 3)
    u = jax.random.uniform(jax.random.PRNGKey(2), (2000, 3), minval=-1.0, maxval=1.0)
    face = jax.random.randint(jax.random.PRNGKey(3), (2000,), 0, 6)
    axis, side = face // 2, jnp.where(face % 2 == 0, -1.0, 1.0)
    pts = u.at[jnp.arange(2000), axis].set(side) * half
    assert _covered(np.asarray(pts), np.asarray(c), np.asarray(r))
    cs, rs = sphere.cover_surface(0.15)
    np.testing.assert_allclose(cs, 0.0) and np.testing.assert_allclose(rs, [0.15])


def test_tool_chain_and_rotor_spheres():
    a, b = jnp.array([0.0, 0.0, 0.0]), jnp.array([0.0, 0.0, 0.25])
    c, r = co.segment_spheres(a, b, 0.01, n=4)
    np.testing.assert_allclose(c[:, 2], [0.03125, 0.09375, 0.15625, 0.21875])
    np.testing.assert_allclose(r, np.hypot(0.01, 0.25 / 8))
    rod = np.stack([0.01 * np.ones(500), np.zeros(500), np.linspace(0, 0.25, 500)], 1)
    assert _covered(rod, np.asarray(c), np.asarray(r))
    hubs = jnp.array([[0.17, 0, 0], [0, 0.17, 0], [-0.17, 0, 0], [0, -0.17, 0]])
    cr, rr = co.rotor_spheres(hubs, 0.06)
    np.testing.assert_allclose(cr, hubs) and np.testing.assert_allclose(rr, 0.06)


def test_rigid_points_velocity_is_the_derivative():
    body = jnp.array([[0.1, 0.0, 0.0], [0.0, -0.2, 0.3]])
    w = jnp.array([0.3, -0.2, 0.5])
    v = jnp.array([1.0, 0.0, -0.5])

    def at(t):
        th = jnp.linalg.norm(w) * t
        k = w / jnp.linalg.norm(w)
        K = jnp.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        R = jnp.eye(3) + jnp.sin(th) * K + (1 - jnp.cos(th)) * K @ K
        return co.rigid_points(v * t, R, v, w, body)

    _, vel = at(0.0)
    fd = (at(1e-6)[0] - at(-1e-6)[0]) / 2e-6
    np.testing.assert_allclose(vel, fd, atol=1e-6)


def test_line_of_sight():
    eye = jnp.array([5.0, 0.0, 0.0])
    pts = jnp.array([[-6.0, 0.0, 0.0], [-6.0, 0.0, 5.0], [-6.0, 10.0, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(co.line_of_sight(eye, pts, ENV), [False, True, True, True])
    # Axis-parallel sight line grazing past the box top, and one through it.
    eye2 = jnp.array([1.0, 0.0, 1.6])
    np.testing.assert_array_equal(
        co.line_of_sight(eye2, jnp.array([[-5.0, 0.0, 1.6], [-5.0, 0.0, 1.4]]), ENV), [True, False]
    )
    # Paper camera: start and target visible, the +y detour behind the box is hidden.
    vis = co.line_of_sight(ENV.camera, jnp.array([[0.0, 0, 0], [-7.0, 0, 0], [-2.0, 4.0, 0]]), ENV)
    np.testing.assert_array_equal(vis, [True, True, False])


def test_environment_config():
    e = EnvironmentConfig().to_params()
    np.testing.assert_allclose(e.box_half, [[1.5, 3.0, 1.5]])
    # the mission's box stands on the ground, its face 0.6 m from the start (docs/modeling.md)
    np.testing.assert_allclose(e.box_center, [[-2.1, 0.0, 0.5]])
    assert float(e.box_center[0, 2] - e.box_half[0, 2]) == float(e.ground_z) == -1.0
    assert float(e.completion_radius) == 0.12 and float(e.start_clearance) == 0.02
    for a, b in zip(jax.tree.leaves(e), jax.tree.leaves(defaults.paper_environment())):
        np.testing.assert_allclose(a, b)
    with pytest.raises(pydantic.ValidationError):
        EnvironmentConfig(target=(-2.0, 0.0, 0.0))  # inside the box
    with pytest.raises(pydantic.ValidationError):
        EnvironmentConfig(boxes=[{"center": (0, 0, 0), "size": (1.0, -1.0, 1.0)}])
    with pytest.raises(pydantic.ValidationError):
        EnvironmentConfig(camera=(0.0, -9.0, -2.0))  # under the ground
