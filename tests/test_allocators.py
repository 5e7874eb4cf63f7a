"""Every allocator of the registry through the same checks: the wrench equality (14), the
closed form (15) where no constraint is active, the constraints kept where the allocator
claims to keep them, vmap equal to one call, and gradients against finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cooptele import allocation
from cooptele.allocation import closed_form
from cooptele.allocation.constraints import margins
from cooptele.allocation.problem import AllocationProblem, Status

from helpers import paper_setup

ALLOCATORS = sorted(allocation.SOLVERS)


def _problem(params, wrench, eps=None):
    f_e = jnp.asarray(wrench, jnp.float64)
    w = jnp.tile(jnp.array([0.0, 0.0, 0.7 * 9.81]), (3, 1))  # hover: each vehicle's weight
    f_prev = (params.nominal.G_pinv @ f_e).reshape(3, 3)
    epsilon = params.gains.epsilon if eps is None else jnp.asarray(eps, jnp.float64)
    return AllocationProblem(f_E=f_e, f_prev=f_prev + jnp.array([[0.3, -0.2, 0.1], [0.0, 0.2, -0.1], [-0.3, 0.0, 0.0]]),
                             w=w, epsilon=epsilon, u=f_prev / jnp.linalg.norm(f_prev, axis=1, keepdims=True))


@pytest.fixture(scope="module")
def params():
    return paper_setup(duration=1.0).params


@pytest.fixture(scope="module")
def tight():
    return paper_setup(duration=1.0, **{"vehicles.cone_half_angle_deg": 5.0}).params


def _chi(params, f, prob):
    return np.asarray(margins(f, f - prob.w, params.nominal.grasp, params.vehicle, params.limits))


@pytest.mark.parametrize("name", ALLOCATORS)
def test_wrench_equality_and_closed_form_where_nothing_is_active(params, name):
    alloc = jax.jit(lambda p, pr: allocation.SOLVERS[name].allocate(p, pr))
    for wrench in ([0.0, 0.0, 44.1, 0.0, 0.0, 0.0], [1.0, -2.0, 46.0, 0.3, -0.2, 0.1]):
        prob = _problem(params, wrench)
        f, info = alloc(params, prob)
        assert int(info.status) == Status.CONVERGED
        np.testing.assert_allclose(np.asarray(params.nominal.G @ f.reshape(-1)), np.asarray(prob.f_E), atol=1e-6)
        f_cf, _ = closed_form.allocate(params, prob)
        assert _chi(params, f_cf, prob).max() < 0  # nothing active: (16) is (15) under (14)
        # ... so the constrained allocator returns it before any iteration, to rounding
        assert int(info.iterations) == 0, int(info.iterations)
        np.testing.assert_allclose(np.asarray(f), np.asarray(f_cf), atol=1e-9)
    # vmap over problems equals one call each
    probs = jax.tree.map(lambda *a: jnp.stack(a), _problem(params, [0, 0, 44.1, 0, 0, 0]),
                         _problem(params, [1.0, -2.0, 46.0, 0.3, -0.2, 0.1]))
    fb, _ = jax.jit(jax.vmap(lambda pr: allocation.SOLVERS[name].allocate(params, pr)))(probs)
    for i in range(2):
        f1, _ = alloc(params, jax.tree.map(lambda a: a[i], probs))
        np.testing.assert_allclose(np.asarray(fb[i]), np.asarray(f1), atol=1e-9)


@pytest.mark.parametrize("name", ALLOCATORS)
def test_constraints_kept_where_the_allocator_enforces_them(tight, name):
    """Sideways force plus yaw torque with a 5 deg joint cone: the minimum-norm split tilts a
    vehicle past the cone, internal forces can share the tilt out."""
    entry = allocation.SOLVERS[name]
    prob = _problem(tight, [0.0, 3.0, 44.1, 0.0, 0.0, 0.6], eps=0.5)
    f, info = jax.jit(lambda pr: entry.allocate(tight, pr))(prob)
    np.testing.assert_allclose(np.asarray(tight.nominal.G @ f.reshape(-1)), np.asarray(prob.f_E), atol=1e-6)
    chi = _chi(tight, f, prob)
    if entry.enforces:
        assert int(info.status) == Status.CONVERGED and chi.max() <= 1e-6, chi.max()
    else:
        assert chi[:, 0].max() > 0.01  # the closed form leaves the cone: the check would catch a false claim


@pytest.mark.parametrize("name", ALLOCATORS)
def test_gradients_match_finite_differences(params, name):
    """d(c . f)/d(f_E, epsilon) by jax.grad against central differences (float64)."""
    entry = allocation.SOLVERS[name]
    c = jnp.asarray(np.random.default_rng(0).normal(size=(3, 3)))
    base = _problem(params, [1.0, -2.0, 46.0, 0.3, -0.2, 0.1], eps=0.5)

    def value(theta):
        prob = base.replace(f_E=theta[:6], epsilon=theta[6])
        return jnp.sum(c * entry.allocate(params, prob)[0])

    theta = jnp.concatenate([base.f_E, base.epsilon[None]])
    g = np.asarray(jax.jit(jax.grad(value))(theta))
    f = jax.jit(value)
    fd = np.array([(float(f(theta.at[i].add(1e-6))) - float(f(theta.at[i].add(-1e-6)))) / 2e-6 for i in range(7)])
    np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max())
    assert np.abs(fd[6]) > 0  # epsilon moves the force (f_prev differs from the least-norm split)
