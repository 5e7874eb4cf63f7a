"""Grasp geometry and the grasp matrix (3)."""

import jax
import numpy as np
import pytest

from cooptele.config import validate
from cooptele.model import geometry


def test_grasp_matrix_maps_forces_to_the_wrench_about_the_com():
    cfg = validate({})
    g = geometry.grasp_from_config(cfg)
    G = np.asarray(geometry.grasp_matrix(g.r))
    assert G.shape == (6, 9)
    assert np.linalg.matrix_rank(G) == 6
    f = np.random.default_rng(0).normal(size=(3, 3))
    r = np.asarray(g.r)
    want = np.concatenate([f.sum(0), np.cross(r, f).sum(0)])
    np.testing.assert_allclose(G @ f.ravel(), want, atol=1e-12)


@pytest.mark.parametrize("shape,size", [("cylinder", (0.12, 0.3)), ("sphere", (0.15,)), ("box", (0.3, 0.25, 0.3))])
def test_offset_contacts_stay_on_the_surface(shape, size):
    cfg = validate({"object": {"shape": shape, "size": list(size)}})
    off = np.asarray(geometry.sample_offsets(jax.random.key(1), 3, 0.03))
    g = geometry.grasp_from_config(cfg, off)
    c, fr = np.asarray(g.contact), np.asarray(g.frame)
    if shape == "cylinder":
        np.testing.assert_allclose(np.linalg.norm(c[:, :2], axis=1), size[0], atol=1e-12)
    elif shape == "sphere":
        np.testing.assert_allclose(np.linalg.norm(c, axis=1), size[0], atol=1e-12)
    else:
        np.testing.assert_allclose(np.max(np.abs(c[:, :2]) / np.array(size[:2]) * 2, axis=1), 1.0, atol=1e-12)
    for f in fr:  # contact frames are proper rotations, n outward
        np.testing.assert_allclose(f.T @ f, np.eye(3), atol=1e-12)
        assert np.linalg.det(f) == pytest.approx(1.0)
    assert np.all(np.einsum("ni,ni->n", c, fr[:, :, 2]) > 0)
    # the tool is rigid: the joint sits tool_length out along the true normal
    np.testing.assert_allclose(np.asarray(g.r) - c, cfg.contacts.tool_length * fr[:, :, 2], atol=1e-12)
    # offset magnitude is (to first order) the arc length moved on the surface
    g0 = geometry.grasp_from_config(cfg, np.zeros((3, 2)))
    moved = np.linalg.norm(c - np.asarray(g0.contact), axis=1)
    np.testing.assert_allclose(moved, np.linalg.norm(off, axis=1), rtol=0.05)


def test_sampled_offsets_within_bound():
    off = np.asarray(geometry.sample_offsets(jax.random.key(0), 10000, 0.03))
    assert np.linalg.norm(off, axis=1).max() <= 0.03 + 1e-12
    assert np.linalg.norm(off, axis=1).max() > 0.029
