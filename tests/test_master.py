"""Haptic device (7): omega.3 figures, centring, workspace walls, force limit, reference."""

import jax
import jax.numpy as jnp
import numpy as np
import pydantic
import pytest

from cooptele.config import defaults
from cooptele.config.master_schema import MasterConfig
from cooptele.master import device as dv
from cooptele.master import feedback as fb

DT = 1e-3


def _inside(params, x, tol):
    r = np.linalg.norm(np.asarray(x)[..., :2], axis=-1)
    z = np.abs(np.asarray(x)[..., 2])
    return np.all(r <= params.workspace_radius + tol) and np.all(z <= params.workspace_half_height + tol)


def _roll(params, state, f_h_fn, f_c_fn, n):
    def body(s, _):
        s = dv.device_step(params, s, f_h_fn(s), f_c_fn(s), DT)
        return s, s.x_m

    return jax.lax.scan(body, state, None, length=n)


def test_datasheet_defaults_and_config_agree():
    p = defaults.omega3_params()
    assert float(p.workspace_radius) == pytest.approx(0.080)  # diameter 160 mm
    assert float(p.workspace_half_height) == pytest.approx(0.055)  # height 110 mm
    assert float(p.force_limit) == pytest.approx(12.0)
    assert float(p.wall_stiffness) == pytest.approx(14.5e3)
    q = MasterConfig().to_params()
    for a, b in zip(jax.tree.leaves(p), jax.tree.leaves(q)):
        np.testing.assert_allclose(a, b)


def test_config_rejects_unknown_and_unstable():
    with pytest.raises(pydantic.ValidationError):
        MasterConfig(bogus=1.0)
    with pytest.raises(pydantic.ValidationError):
        MasterConfig(mass=-1.0)
    with pytest.raises(pydantic.ValidationError):
        MasterConfig(wall_stiffness=1.9e5, mass=0.01)  # sqrt(k/m) dt > 1


def test_no_hand_force_returns_to_centre_and_stays_inside():
    p = defaults.omega3_params()
    f = defaults.default_feedback_params()
    s0 = dv.device_init(p).replace(x_m=jnp.array([0.07, -0.03, 0.05]), v_m=jnp.array([0.3, 0.2, -0.1]))
    _, xs = _roll(
        p, s0, lambda s: jnp.zeros(3), lambda s: fb.centring_force(f, s.x_m, s.v_m), 3000
    )
    assert _inside(p, xs, 1e-3)
    assert float(jnp.linalg.norm(xs[-1])) < 1e-3
    assert float(jnp.max(jnp.linalg.norm(xs[-500:], axis=-1))) < 2e-3  # stays there


@pytest.mark.parametrize("axis,limit_name", [(0, "workspace_radius"), (2, "workspace_half_height")])
def test_walls_hold_the_probe(axis, limit_name):
    p = defaults.omega3_params()
    push = jnp.zeros(3).at[axis].set(10.0)  # 10 N outward, held
    _, xs = _roll(p, dv.device_init(p), lambda s: push, lambda s: jnp.zeros(3), 2000)
    lim = float(getattr(p, limit_name))
    # Static equilibrium of the C^1 wall: k (pen - delta/2) + friction = 10 N.
    expect = lim + (10.0 - float(p.coulomb)) / float(p.wall_stiffness) + 0.5 * float(p.wall_smoothing)
    assert float(xs[-1, axis]) == pytest.approx(expect, abs=2e-5)
    # The impact (10 N accelerating 0.2 kg over 5 cm: ~2 m/s) overshoots by < 1 cm.
    assert _inside(p, xs, 1e-2)


def test_wall_force_is_zero_inside_and_c1_at_the_boundary():
    p = defaults.omega3_params()
    v0 = jnp.zeros(3)
    assert np.allclose(dv.wall_force(p, jnp.array([0.05, 0.05, 0.0]), v0), 0.0)
    g = jax.grad(lambda x: dv.wall_force(p, jnp.array([x, 0.0, 0.0]), v0)[0])
    assert float(g(float(p.workspace_radius))) == pytest.approx(0.0, abs=1e-9)
    assert float(g(float(p.workspace_radius) + 0.01)) == pytest.approx(-float(p.wall_stiffness))


def test_force_limit_by_norm():
    p = defaults.omega3_params(damping=0.0, coulomb=0.0)
    s0 = dv.device_init(p)
    f_c = jnp.array([30.0, 40.0, 0.0])  # 50 N requested
    s1 = dv.device_step(p, s0, jnp.zeros(3), f_c, DT)
    acc = s1.v_m / DT
    np.testing.assert_allclose(acc * (p.mass + p.hand_mass), f_c / 50.0 * 12.0, rtol=1e-12)
    np.testing.assert_allclose(dv.clip_norm(jnp.array([1.0, 2.0, 2.0]), 12.0), [1.0, 2.0, 2.0])


def test_reference_is_the_integrated_scaled_probe():
    p = defaults.omega3_params()
    s = dv.device_init(p, x_d0=jnp.array([1.0, 2.0, 3.0])).replace(x_m=jnp.array([0.01, -0.02, 0.0]))
    np.testing.assert_allclose(dv.reference_rate(p, s), [0.1, -0.2, 0.0])
    s1 = dv.device_step(p, s, jnp.zeros(3), jnp.zeros(3), DT)
    np.testing.assert_allclose(s1.x_d, s.x_d + DT * 10.0 * s1.x_m)
    np.testing.assert_allclose(dv.reference_pose(s1)[3:], 0.0)
    assert dv.reference_twist(p, s1).shape == (6,)
    assert set(vars(dv.probe_of(s1))) == {"x", "v"}  # the hand cannot feel x_d


def test_vmap_jit_and_finite_gradient():
    p = defaults.omega3_params()
    f = defaults.default_feedback_params()

    def final(mass, x0):
        q = p.replace(mass=mass)
        s0 = dv.device_init(q).replace(x_m=x0)
        s, _ = _roll(q, s0, lambda s: jnp.zeros(3), lambda s: fb.centring_force(f, s.x_m, s.v_m), 200)
        return jnp.sum(s.x_m**2) + jnp.sum(s.x_d)

    x0 = jnp.array([[0.09, 0.0, 0.0], [0.0, 0.0, 0.06], [0.0, 0.0, 0.0]])  # outside walls and at 0
    vals = jax.jit(jax.vmap(final, in_axes=(None, 0)))(jnp.asarray(0.2), x0)
    grads = jax.vmap(jax.grad(final, argnums=(0, 1)), in_axes=(None, 0))(jnp.asarray(0.2), x0)
    assert np.all(np.isfinite(vals))
    assert all(np.all(np.isfinite(g)) for g in grads)
