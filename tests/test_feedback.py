"""Feedback forces (21)-(26): hand-computed cases for every branch, switches, saturation."""

import jax
import jax.numpy as jnp
import numpy as np
import pydantic
import pytest

from cooptele.config import defaults
from cooptele.config.master_schema import FeedbackConfig
from cooptele.master import feedback as fb

N_O = jnp.array([0.6, 0.0, 0.8])  # a unit vector away from the obstacle


def _p(**kw):
    return defaults.default_feedback_params(**kw)  # k_o = 0.1 s, f_o_max = 4 N, a_max = 1 m/s^2


# ----------------------------------------------------------------------------- (23), (22)


@pytest.mark.parametrize(
    "x, expect",
    [
        ([0.01, 0.02, 0.0], [0.01, 0.02, 0.0]),  # inside: identity
        ([0.0, 0.03, 0.04], [0.0, 0.03, 0.04]),  # |x| = x_max exactly: first case of (23)
        ([0.0, 0.06, 0.08], [0.0, 0.03, 0.04]),  # |x| = 0.1 > 0.05: x/|x| x_max
        ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
    ],
)
def test_sat_is_eq23(x, expect):
    np.testing.assert_allclose(fb.sat(jnp.array(x), 0.05), expect, atol=1e-15)


def test_sat_gradient_finite_at_zero_and_norm_preserving():
    g = jax.jacobian(lambda x: fb.sat(x, 0.05))(jnp.zeros(3))
    np.testing.assert_allclose(g, np.eye(3))
    assert float(jnp.linalg.norm(fb.sat(jnp.array([3.0, -4.0, 12.0]), 0.05))) == pytest.approx(0.05)


def test_centring_force_saturates_as_eq23():
    p = _p(k_h=[50.0, 100.0, 200.0], b_h=[1.0, 2.0, 3.0], x_max=0.04)
    x = jnp.array([0.0, 0.0, 0.5])  # far beyond x_max
    np.testing.assert_allclose(fb.centring_force(p, x, jnp.zeros(3)), [0.0, 0.0, -200.0 * 0.04])
    np.testing.assert_allclose(
        fb.centring_force(p, jnp.array([0.01, 0.01, 0.0]), jnp.array([0.1, 0.0, -0.2])),
        [-50.0 * 0.01 - 0.1, -100.0 * 0.01, 0.6],
    )


# ----------------------------------------------------------------------------- (25)


@pytest.mark.parametrize(
    "d, v, expect",
    [
        (1.0, 0.0, 1.0),
        (1.0, 0.5, 1.0 - 0.25 / 2.0),  # approaching: d - v^2/(2 a)
        (1.0, -0.5, 1.0 + 0.25 / 2.0),  # receding: d + v^2/(2 a)
        (0.2, 1.0, 0.2 - 0.5),  # cannot stop in time: negative
    ],
)
def test_reserve_distance_eq25(d, v, expect):
    assert float(fb.reserve_distance(jnp.asarray(d), jnp.asarray(v), 1.0)) == pytest.approx(expect)


# ----------------------------------------------------------------------------- (24)


@pytest.mark.parametrize(
    "d, v, level, branch",
    [
        (0.2, 1.0, 1.0, "d_res <= 0 (d_res = -0.3): f_max"),
        (-0.1, 0.0, 1.0, "penetrating, at rest: f_max"),
        (-0.1, -2.0, 0.0, "inside but leaving at 2 m/s: d_res = 1.9 > 0, 1+v < 0: 0"),
        (2.0, -1.5, 0.0, "receding fast, d_res = 3.125 > 0, 1+v = -0.5: 0"),
        (2.0, -1.0, 0.0, "1+v = 0 exactly: 0"),
        (2.0, 0.0, 0.1 * 1.0 / 2.0, "k_o (1+v)/d_res = 0.05"),
        (2.0, 0.5, 0.1 * 1.5 / 1.875, "approaching, d_res = 1.875"),
        (1.0, -0.5, 0.1 * 0.5 / 1.125, "receding slowly, d_res = 1.125"),
        (0.1, 0.0, 1.0, "k_o (1+v)/d_res = 1 exactly: the branches meet"),
        (0.05, 0.0, 1.0, "risk 2 saturates at f_max"),
    ],
)
def test_obstacle_force_branches(d, v, level, branch):
    p = _p()
    f, d_res = fb.obstacle_force(p, jnp.asarray(d), N_O, jnp.asarray(v))
    np.testing.assert_allclose(f, 4.0 * level * N_O, atol=1e-12, err_msg=branch)
    assert float(d_res) == pytest.approx(d - v * abs(v) / 2.0)


def test_obstacle_force_matches_printed_formula_when_f_max_is_one():
    # With f_o^max = 1 N the printed "otherwise" branch k_o (1+v)/d_res n_o is recovered.
    p = _p(f_o_max=1.0, k_o=0.3)
    for d, v in [(2.0, 0.3), (1.5, -0.4), (0.9, 0.0)]:
        d_res = d - v * abs(v) / 2.0
        assert 0.3 * (1 + v) / d_res < 1.0
        f, _ = fb.obstacle_force(p, jnp.asarray(d), N_O, jnp.asarray(v))
        np.testing.assert_allclose(f, 0.3 * (1 + v) / d_res * N_O)


def test_obstacle_force_continuous_and_finite_gradient():
    p = _p()
    mag = lambda d, v: jnp.dot(fb.obstacle_force(p, d, N_O, v)[0], N_O)  # noqa: E731
    # Continuity across the saturation switch and at 1 + v = 0 and d_res = 0 (approaching).
    eps = 1e-7
    for d, v in [(0.1, 0.0), (2.0, -1.0), (0.5, 1.0)]:
        a = float(mag(jnp.asarray(d - eps), jnp.asarray(v - eps)))
        b = float(mag(jnp.asarray(d + eps), jnp.asarray(v + eps)))
        assert a == pytest.approx(b, abs=1e-5)
    ds, vs = jnp.meshgrid(jnp.linspace(-0.5, 3.0, 29), jnp.linspace(-2.0, 2.0, 21))
    g = jax.vmap(jax.grad(mag, argnums=(0, 1)))(ds.ravel(), vs.ravel())
    assert all(np.all(np.isfinite(x)) for x in g)
    # In the graded region the force falls with distance and rises with approach speed.
    gd, gv = jax.grad(mag, argnums=(0, 1))(jnp.asarray(2.0), jnp.asarray(0.2))
    assert float(gd) < 0.0 < float(gv)


# ----------------------------------------------------------------------------- (26)


def test_tracking_force_resists_the_lag():
    p = _p(k_1=[6.0, 6.0, 6.0], k_2=[1.0, 2.0, 3.0])
    x_d, v_d = jnp.array([1.0, 0.0, 0.0]), jnp.array([0.5, 0.0, 0.0])  # reference ahead in +x
    x, v = jnp.array([0.7, 0.0, 0.0]), jnp.array([0.3, 0.0, 0.0])  # slave lagging
    f = fb.tracking_force(p, x_d, v_d, x, v)
    np.testing.assert_allclose(f, [-(6.0 * 0.3 + 1.0 * 0.2), 0.0, 0.0])
    # The probe commands +x velocity; the felt force points back (-x): resists more command.
    assert float(f[0]) < 0.0
    paper = fb.tracking_force(p.replace(tracking_sign=jnp.asarray(1.0)), x_d, v_d, x, v)
    np.testing.assert_allclose(paper, -f)  # (26) as printed


# ----------------------------------------------------------------------------- (21)


def _all_terms(p, limit=12.0):
    return fb.feedback_force(
        p,
        x_m=jnp.array([0.02, 0.0, 0.0]),
        v_m=jnp.zeros(3),
        d=jnp.asarray(0.5),
        n_o=N_O,
        v_o=jnp.asarray(0.0),
        x_d=jnp.array([1.0, 0.0, 0.0]),
        v_d=jnp.zeros(3),
        x=jnp.array([0.9, 0.0, 0.0]),
        v=jnp.zeros(3),
        force_limit=jnp.asarray(limit),
    )


def test_sum_switches_and_device_saturation():
    p = _p()
    t = _all_terms(p)
    np.testing.assert_allclose(t.f_m, [-60.0 * 0.02, 0.0, 0.0])
    np.testing.assert_allclose(t.f_o, 4.0 * 0.2 * N_O)
    np.testing.assert_allclose(t.f_e, [-0.6, 0.0, 0.0])
    np.testing.assert_allclose(t.f_c, t.f_m + t.f_o + t.f_e)
    off = _all_terms(p.replace(w_centring=0.0, w_obstacle=0.0, w_tracking=0.0))
    np.testing.assert_allclose(off.f_c, 0.0)
    only_o = _all_terms(p.replace(w_centring=0.0, w_tracking=0.0))
    np.testing.assert_allclose(only_o.f_c, t.f_o)
    sat = _all_terms(p, limit=1.0)
    assert float(jnp.linalg.norm(sat.f_c)) == pytest.approx(1.0)
    np.testing.assert_allclose(sat.f_c / 1.0, t.f_sum / jnp.linalg.norm(t.f_sum))


def test_feedback_on_off_is_one_vmap_axis():
    p = _p()
    w = jnp.array([0.0, 1.0])
    batch = jax.vmap(lambda wi: _all_terms(p.replace(w_centring=wi, w_obstacle=wi, w_tracking=wi)))(w)
    np.testing.assert_allclose(batch.f_c[0], 0.0)
    np.testing.assert_allclose(batch.f_c[1], _all_terms(p).f_c)


def test_config_to_params_and_validation():
    q = FeedbackConfig(obstacle={"enabled": False}, tracking={"sign": "paper"}).to_params()
    assert float(q.w_obstacle) == 0.0 and float(q.w_centring) == 1.0
    assert float(q.tracking_sign) == 1.0
    assert float(FeedbackConfig().to_params().tracking_sign) == -1.0
    with pytest.raises(pydantic.ValidationError):
        FeedbackConfig(centring={"k_h": (1.0, -1.0, 1.0)})
    with pytest.raises(pydantic.ValidationError):
        FeedbackConfig(obstacle={"gain": 1.0})
