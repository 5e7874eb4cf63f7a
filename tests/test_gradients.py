"""jax.grad through the whole closed loop (MJX physics, controllers, allocation, and every
plant effect: rotor lag and delay, sensor noise with the sample's fixed key, the
estimator's latency line, object mismatch, joint friction) against central finite
differences in float64."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cooptele.sim import loop

from helpers import paper_setup

REL = 1e-3


@pytest.fixture(scope="module")
def problem():
    s = paper_setup(duration=0.5)
    pp = s.params.plant
    assert all(float(x) == 1.0 for x in (pp.on_actuators, pp.on_sensing, pp.on_mismatch, pp.on_joints))
    sample = loop.Sample(offsets=jnp.array([[0.03, 0.0], [-0.021, 0.021], [0.0, -0.03]]),
                         key=jax.random.PRNGKey(5))
    g0 = s.params.gains

    def unpack(theta):
        return s.params.replace(gains=g0.replace(kp=theta[:6], kd=theta[6:12], epsilon=theta[12]))

    def metrics(theta):
        return loop.fly(s.model, unpack(theta), sample, s.ref_p, s.ref_v, record=False)[0]

    theta = jnp.concatenate([g0.kp, g0.kd, g0.epsilon[None]])
    return metrics, theta


METRICS = ("tracking_performance_m", "loss_tracking")
# Central differences along a translational entry of K_P, a rotational one of K_D and
# epsilon (every entry of all 13 is FD-checked through the tuner's objective,
# tests/test_tune.py): each coordinate costs two flights of the constrained allocation.
CHECKED = (0, 10, 12)


def test_grad_wrt_kp_kd_epsilon_matches_central_differences(problem):
    """Both tracking metrics at once: one reverse-mode program (jacrev), one forward program."""
    metrics, theta = problem

    def values(th):
        m = metrics(th)
        return jnp.stack([getattr(m, k) for k in METRICS])

    f = jax.jit(values)
    value = np.asarray(f(theta))
    jac = np.asarray(jax.jit(jax.jacrev(values))(theta))  # (2, 13)
    assert np.all(np.isfinite(jac))
    assert np.all(value > 0)
    jac = jac[:, CHECKED]
    fd = np.zeros_like(jac)
    for col, i in enumerate(CHECKED):
        h = 1e-5 * max(1.0, abs(float(theta[i])))
        e = jnp.zeros_like(theta).at[i].set(h)
        fd[:, col] = (np.asarray(f(theta + e)) - np.asarray(f(theta - e))) / (2 * h)
    for j, name in enumerate(METRICS):
        grad, d = jac[j], fd[j]
        scale = np.abs(d) + 1e-3 * np.abs(d).max()  # relative, guarded for near-zero entries
        rel = np.abs(grad - d) / scale
        assert rel.max() < REL, dict(metric=name, grad=grad, fd=d, rel=rel)
        assert abs(d[-1]) > 0  # epsilon really acts on the flight (with offsets the null space moves)
