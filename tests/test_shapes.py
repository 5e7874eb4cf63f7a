"""A new object shape is one module and one registry line: a capsule, defined here."""

import jax.numpy as jnp
import numpy as np

from cooptele.config import validate
from cooptele.model import geometry, shapes
from cooptele.model.shapes import Shape, cylinder, register
from cooptele.sim import build, mission

from helpers import CLOSED_FORM, fly, offsets_at_max, paper_cfg

BOUND = 0.30  # m, the paper's bound on the position error


# --- the whole capsule: size (radius, length of the cylindrical part), axis along z --------------


def _capsule_surface(size, azimuth, height):
    r, half = size[0], size[1] / 2
    c, s = jnp.cos(azimuth), jnp.sin(azimuth)
    cap = jnp.clip(height, -half, half)  # the centre of the circle (or cap sphere) under the point
    dz = height - cap
    rho = jnp.sqrt(jnp.maximum(r**2 - dz**2, 1e-12))
    p = jnp.stack([rho * c, rho * s, height])
    n = (p - jnp.stack([0.0 * c, 0.0 * c, cap])) / r
    return p, n


def _capsule_inertia(m, size):
    r, length = size
    v_cyl, v_sph = np.pi * r**2 * length, 4 / 3 * np.pi * r**3
    m_c, m_s = m * v_cyl / (v_cyl + v_sph), m * v_sph / (v_cyl + v_sph)
    ixx = m_c * (3 * r**2 + length**2) / 12 + m_s * (0.4 * r**2 + length**2 / 4 + 3 * r * length / 8)
    return jnp.array([ixx, ixx, m_c * r**2 / 2 + 0.4 * m_s * r**2])


def _capsule_cover(size):
    r, length = size
    c, rr = cylinder.cover_surface(r, length)
    ends = jnp.array([[0.0, 0.0, length / 2], [0.0, 0.0, -length / 2]])
    return jnp.concatenate([c, ends]), jnp.concatenate([rr, jnp.full(2, r)])


CAPSULE = Shape(name="capsule", n_size=2, size_doc="(radius, cylinder length)", surface=_capsule_surface,
                half_height=lambda size: size[1] / 2 + size[0],
                characteristic_size=lambda size: max(2 * size[0], size[1] + 2 * size[0]),
                inertia=_capsule_inertia, geom=lambda size: ("capsule", f"{size[0]} {size[1] / 2}"),
                cover=_capsule_cover)
register(CAPSULE)  # the one registry line


# --- what the registry gives it ---------------------------------------------------------------------


def test_a_registered_capsule_flies_from_config_alone():
    cfg = validate(paper_cfg().model_dump(), {"object.shape": "capsule", "object.size": [0.12, 0.2], **CLOSED_FORM})
    assert "capsule" in shapes.SHAPES and cfg.object.characteristic_size == 0.44
    s = build.setup(cfg, duration=2.0)
    assert 'type="capsule"' in build.mjcf.build_mjcf(cfg, geometry.grasp_from_config(cfg, np.zeros((3, 2))))
    m, log = fly(s, s.sample(offsets_at_max(cfg, 1, seed=1)[0]))
    assert not bool(m.diverged) and float(m.max_position_error_m) < BOUND
    # contacts on its surface, the cover around it, the inertia from its own formula
    g = geometry.grasp_from_config(cfg)
    np.testing.assert_allclose(np.linalg.norm(np.asarray(g.contact)[:, :2], axis=1), 0.12, atol=1e-9)
    centres, radii = (np.asarray(a) for a in mission.object_cover(cfg))
    rng = np.random.default_rng(0)
    for az, h in zip(rng.uniform(0, 2 * np.pi, 200), rng.uniform(-0.22, 0.22, 200)):
        p, _ = _capsule_surface(jnp.asarray((0.12, 0.2)), jnp.asarray(az), jnp.asarray(h))
        assert np.any(np.linalg.norm(centres - np.asarray(p), axis=1) <= radii + 1e-9)  # every surface point covered
    np.testing.assert_allclose(np.asarray(s.params.object_inertia), np.asarray(_capsule_inertia(2.4, (0.12, 0.2))))


def test_capsule_surface_points_and_normals():
    size = (0.1, 0.3)
    for az, h in ((0.3, 0.0), (1.0, 0.14), (2.0, 0.2), (4.0, -0.24)):
        p, n = (np.asarray(a) for a in _capsule_surface(jnp.asarray(size), jnp.asarray(az), jnp.asarray(h)))
        np.testing.assert_allclose(np.linalg.norm(n), 1.0, atol=1e-9)
        axis_pt = np.array([0.0, 0.0, np.clip(h, -0.15, 0.15)])
        np.testing.assert_allclose(np.linalg.norm(p - axis_pt), 0.1, atol=1e-9)  # on the surface
