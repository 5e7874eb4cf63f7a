"""The constrained allocation (ipm) in the closed loop."""

import numpy as np

from cooptele.allocation import closed_form, ipm
from cooptele.allocation.constraints import margins
from cooptele.allocation.problem import AllocationProblem, Status

from helpers import fly, paper_setup


def test_ipm_equals_closed_form_where_no_constraint_is_active_and_plans_inside_chi():
    """Inside the feasible set the optimum of (16) is the optimum of (15) under (14) alone."""
    off = np.array([[0.03, 0.0], [-0.021, 0.021], [0.0, -0.03]])
    logs = {}
    for solver in ("closed_form", "ipm"):
        s = paper_setup(duration=3.0, **{"allocation.solver": solver})
        m, log = fly(s, s.sample(off))
        assert not bool(m.diverged)
        logs[solver] = (m, log)
    m, log = logs["ipm"]
    assert np.all(np.asarray(log.alloc_status) == Status.CONVERGED)
    assert np.all(np.asarray(m.violation_fraction) == 0.0)
    np.testing.assert_allclose(np.asarray(log.f_alloc), np.asarray(logs["closed_form"][1].f_alloc), atol=1e-4)


def _step(params, wrench):
    import jax.numpy as jnp

    f_e = jnp.asarray(wrench)
    w = jnp.tile(jnp.array([0.0, 0.0, 0.7 * 9.81]), (3, 1))  # hover: each vehicle's weight
    f_prev = (params.nominal.G_pinv @ f_e).reshape(3, 3)
    prob = AllocationProblem(f_E=f_e, f_prev=f_prev, w=w, epsilon=params.gains.epsilon,
                             u=f_prev / jnp.linalg.norm(f_prev, axis=1, keepdims=True))
    g = params.nominal.grasp
    f_cf, _ = closed_form.allocate(params, prob)
    f_ip, info = ipm.allocate(params, prob)
    chi = lambda f: np.asarray(margins(f, f - w, g, params.vehicle, params.limits))  # noqa: E731
    return f_e, f_ip, info, chi(f_cf), chi(f_ip)


def test_ipm_flags_a_wrench_the_cone_cannot_give_and_keeps_the_cones():
    p = paper_setup(duration=1.0, **{"vehicles.cone_half_angle_deg": 5.0}).params
    # 6.7 N sideways with 44 N up needs a tilt of 8.7 deg: beyond every vehicle's 5 deg cone
    f_e, f_ip, info, chi_cf, chi_ip = _step(p, [6.0, 3.0, 44.1, 0.0, 0.0, 0.0])
    assert int(info.status) == Status.INFEASIBLE
    assert float(info.wrench_residual) > 1.0
    assert chi_ip[:, 0].max() <= 1e-6  # the cones are kept; the wrench is met in least squares
