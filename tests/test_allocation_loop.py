"""The constrained allocation (ipm) in the closed loop."""

import numpy as np

from cooptele.allocation import closed_form, ipm
from cooptele.allocation.constraints import margins
from cooptele.allocation.problem import AllocationProblem, Status
from cooptele.testing import clarabel_ref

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


def _problem(params, f_e):
    import jax.numpy as jnp

    w = jnp.tile(jnp.array([0.0, 0.0, 0.7 * 9.81]), (3, 1))  # hover: each vehicle's weight
    f_prev = (params.nominal.G_pinv @ f_e).reshape(3, 3)
    return AllocationProblem(f_E=f_e, f_prev=f_prev, w=w, epsilon=params.gains.epsilon,
                             u=f_prev / jnp.linalg.norm(f_prev, axis=1, keepdims=True))


def _step(params, wrench):
    import jax.numpy as jnp

    f_e = jnp.asarray(wrench)
    prob = _problem(params, f_e)
    g = params.nominal.grasp
    f_cf, _ = closed_form.allocate(params, prob)
    f_ip, info = ipm.allocate(params, prob)
    chi = lambda f: np.asarray(margins(f, f - prob.w, g, params.vehicle, params.limits))  # noqa: E731
    return f_e, f_ip, info, chi(f_cf), chi(f_ip)


def test_a_wrench_beyond_the_joint_cones_is_met_and_the_cones_give_way_by_the_least_amount():
    """The degradation policy (docs/modeling.md): out of reach only through the joint cones
    (9), the wrench is met, the cones are exceeded by the least amount (Clarabel on the
    same re-solve), every other constraint is kept; the step is flagged INFEASIBLE."""
    p = paper_setup(duration=1.0, **{"vehicles.cone_half_angle_deg": 5.0}).params
    # 6.7 N sideways with 44 N up needs a tilt of 8.7 deg: beyond every vehicle's 5 deg cone
    f_e, f_ip, info, chi_cf, chi_ip = _step(p, [6.0, 3.0, 44.1, 0.0, 0.0, 0.0])
    assert int(info.status) == Status.INFEASIBLE
    assert float(info.wrench_residual) < 1e-3  # the wrench is met (to the penalties' ratio)
    assert chi_ip[:, 1:].max() <= 1e-6  # thrust bounds and the grasp kept
    over = lambda chi: np.sum(np.maximum(chi[:, 0], 0.0) ** 2)  # noqa: E731
    assert chi_ip[:, 0].max() > 0.1 and over(chi_ip) < over(chi_cf)  # the cones give way, less than the closed form's
    st = ipm.settings_for(f_e.dtype)
    prog, dims, _, _ = ipm.program(p, _problem(p, f_e))
    x_ref, v_ref, status = clarabel_ref.soft_elastic(prog, dims, st.elastic_penalty, st.soft_penalty)
    assert status == "Solved"
    merit = lambda x: clarabel_ref.soft_merit(prog, x, dims, st.elastic_penalty, st.soft_penalty)  # noqa: E731
    assert merit(np.asarray(f_ip).reshape(-1)) <= merit(x_ref) + 1e-9 * abs(merit(x_ref))
    # the cone's margin chi = cos(gamma) |f| - a^T f is cos(gamma) times the program's relaxation v
    np.testing.assert_allclose(np.maximum(chi_ip[:, 0], 0.0), float(p.vehicle.cos_gamma) * v_ref, atol=2e-3)


def test_a_wrench_beyond_the_thrust_is_met_in_least_squares_with_the_thrust_kept():
    p = paper_setup(duration=1.0).params
    f_e, f_ip, info, chi_cf, chi_ip = _step(p, [0.0, 0.0, 1.3 * 3 * 24.0, 0.0, 0.0, 0.0])  # 1.3 n f_max up
    assert int(info.status) == Status.INFEASIBLE
    assert float(info.wrench_residual) > 10.0
    assert chi_ip[:, 1:].max() <= 1e-6 and chi_cf[:, 1].max() > 1.0  # thrust_max kept; the closed form exceeds it
    np.testing.assert_allclose(np.linalg.norm(np.asarray(f_ip), axis=1), 24.0, atol=1e-3)  # every vehicle at f_max


def test_gradient_where_the_cones_give_way_matches_finite_differences():
    """d(c . f)/d f_E by jax.grad at a wrench beyond the joint cones (the re-solve's branch of
    the implicit gradient) against central differences."""
    import jax
    import jax.numpy as jnp

    p = paper_setup(duration=1.0, **{"vehicles.cone_half_angle_deg": 5.0}).params
    base = _problem(p, jnp.asarray([6.0, 3.0, 44.1, 0.0, 0.0, 0.0]))
    c = jnp.asarray(np.random.default_rng(0).normal(size=(3, 3)))
    def value(fe):
        f, info = ipm.allocate(p, base.replace(f_E=fe))
        return jnp.sum(c * f), info.status

    g, status = jax.jit(jax.grad(value, has_aux=True))(base.f_E)
    assert int(status) == Status.INFEASIBLE
    f = jax.jit(lambda fe: value(fe)[0])
    fd = np.array([(float(f(base.f_E.at[i].add(1e-5))) - float(f(base.f_E.at[i].add(-1e-5)))) / 2e-5 for i in range(6)])
    np.testing.assert_allclose(g, fd, rtol=1e-3, atol=1e-3 * np.abs(fd).max())


# The stressed variant of configs/paper.yaml: a 10 deg joint cone, a 4 kg object, the mission
# in 16 s, contacts offset by up to 10 % (the sample below). The pose controller (8) knows only
# the nominal grasp and settles with the object tilted 14 deg, beyond the cones: the weight
# itself is out of their reach for most of the flight.
STRESSED = {"vehicles.cone_half_angle_deg": 10.0, "object.mass": 4.0, "contacts.offset_fraction": 0.1,
            "reference.duration": 16.0, "flight.duration": 18.0}


def test_stressed_flight_stays_as_stable_with_ipm_as_with_the_closed_form():
    import jax

    from cooptele.model.geometry import sample_offsets
    from cooptele.sim.metrics import Outcome

    res = {}
    for solver in ("closed_form", "ipm"):
        s = paper_setup(**{**STRESSED, "allocation.solver": solver})
        off = sample_offsets(jax.random.PRNGKey(1), 3, 0.1 * s.cfg.object.characteristic_size)
        res[solver] = fly(s, s.sample(off))
    (mc, _), (mi, log) = res["closed_form"], res["ipm"]
    assert not bool(mc.diverged) and not bool(mi.diverged)
    assert float(mi.max_position_error_m) <= float(mc.max_position_error_m) + 0.01 < 0.30
    status = np.asarray(log.alloc_status)
    assert np.mean(status == Status.INFEASIBLE) > 0.5  # flagged, step by step ...
    assert int(mi.outcome) == Outcome.INFEASIBLE_ALLOCATION  # ... and as the flight's verdict
    # the cones give way (as the closed form ignores them), by less; the rest is kept as there
    assert float(mi.worst_margin[0]) < float(mc.worst_margin[0])
    assert np.all(np.asarray(mi.violation_fraction)[1:] == 0.0)
