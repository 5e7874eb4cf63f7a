"""jax.grad through the whole closed loop (MJX physics, controllers, allocation)
against central finite differences in float64."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cooptele.sim import loop

from helpers import paper_setup

REL = 1e-3


@pytest.fixture(scope="module")
def problem():
    s = paper_setup(duration=2.0)
    sample = loop.Sample(offsets=jnp.array([[0.03, 0.0], [-0.021, 0.021], [0.0, -0.03]]))
    g0 = s.params.gains

    def unpack(theta):
        return s.params.replace(gains=g0.replace(kp=theta[:6], kd=theta[6:12], epsilon=theta[12]))

    def metrics(theta):
        return loop.fly(s.model, unpack(theta), sample, s.ref_p, s.ref_v, record=False)[0]

    theta = jnp.concatenate([g0.kp, g0.kd, g0.epsilon[None]])
    return metrics, theta


@pytest.mark.parametrize("metric", ["tracking_performance_m", "loss_tracking"])
def test_grad_wrt_kp_kd_epsilon_matches_central_differences(problem, metric):
    metrics, theta = problem
    f = jax.jit(lambda th: getattr(metrics(th), metric))
    value, grad = jax.jit(jax.value_and_grad(lambda th: getattr(metrics(th), metric)))(theta)
    grad = np.asarray(grad)
    assert np.all(np.isfinite(grad))
    assert float(value) > 0
    fd = np.zeros_like(grad)
    for i in range(theta.shape[0]):
        h = 1e-5 * max(1.0, abs(float(theta[i])))
        e = jnp.zeros_like(theta).at[i].set(h)
        fd[i] = (float(f(theta + e)) - float(f(theta - e))) / (2 * h)
    scale = np.abs(fd) + 1e-3 * np.abs(fd).max()  # relative, guarded for near-zero entries
    rel = np.abs(grad - fd) / scale
    assert rel.max() < REL, dict(grad=grad, fd=fd, rel=rel)
    assert abs(fd[12]) > 0  # epsilon really acts on the flight (with offsets the null space moves)
