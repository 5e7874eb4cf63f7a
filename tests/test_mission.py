"""The teleoperated mission: completion, failure isolation in one vmapped batch,
feedback on/off as a traced weight, gradients, and a CI-sized study."""


import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cooptele.master import operator as op
from cooptele.sim import mission as ms
from cooptele.sim import cohort as ch

from helpers import CLOSED_FORM, paper_setup

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = np.zeros((3, 2))  # nominal contacts: the missions below test the mission, not the grasp


def _mean_subject(cfg, mp):
    s = op.mean_subject(cfg.operator.to_params(mp.env))
    return jax.tree.map(lambda x: x.astype(jnp.float64) if jnp.issubdtype(x.dtype, jnp.floating) else x, s)


def _rows(trees):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


@pytest.fixture(scope="module")
def world():
    s = paper_setup(1.0, **CLOSED_FORM)
    return s.cfg, s


def test_one_batch_completes_fails_and_switches_feedback_by_its_weights(world):
    """One vmapped batch: the default operator with feedback completes; a subject driven into
    the box is flagged COLLIDED and frozen while the others fly on; two rows with every
    feedback weight 0 but different feedback gains are identical (the weights, not the
    gains, switch the feedback)."""
    cfg, s = world
    mp = ms.mission_params(cfg, time_limit=40.0)
    good = _mean_subject(cfg, mp)
    # A subject whose route runs straight through the box to the target.
    bad = good.replace(waypoints=jnp.stack([mp.env.start, (mp.env.start + mp.env.target) / 2,
                                            (mp.env.start + mp.env.target) / 2, mp.env.target]))  # fmt: skip
    off_a = ms.feedback_off(mp.feedback)
    off_b = ms.feedback_off(mp.feedback.replace(k_1=3 * mp.feedback.k_1, k_h=0.5 * mp.feedback.k_h,
                                                f_o_max=jnp.asarray(9.0)))  # fmt: skip
    cohort = ch.Cohort(sample=_rows([s.sample(NOMINAL)] * 4), subject=_rows([good, bad, good, good]),
                       key=jnp.stack([jax.random.PRNGKey(0), jax.random.PRNGKey(0), jax.random.PRNGKey(4),
                                      jax.random.PRNGKey(4)]))  # fmt: skip
    fbp = ch.stack_feedback([mp.feedback, ms.feedback_off(mp.feedback), off_a, off_b])
    met = jax.device_get(ch.BatchRunner(s, mp, segment=1000).run(cohort, fbp))
    # Row 0: the default operator with feedback completes, without touching anything.
    assert ms.Outcome(int(met.outcome[0])) == ms.Outcome.COMPLETED
    assert bool(met.completed[0]) and not bool(met.collided[0]) and not bool(met.diverged[0])
    assert 20.0 < float(met.t_f_s[0]) < 40.0, met.t_f_s
    assert float(met.final_distance_m[0]) < 0.12 and float(met.min_clearance_m[0]) > 0.0
    assert abs(float(met.flight.flown_time_s[0]) - float(met.t_f_s[0])) < 0.02  # metrics stop at t_f
    assert float(met.flight.tracking_performance_m[0]) < 0.3
    # Row 1: flagged as collided with the box, with its time and place; frozen there.
    assert ms.Outcome(int(met.outcome[1])) == ms.Outcome.COLLIDED
    assert bool(met.collided[1]) and not bool(met.completed[1]) and np.isnan(met.t_f_s[1])
    assert 0.0 < float(met.collision_time_s[1]) < 10.0
    assert ms.obstacle_names(cfg)[int(met.collision_obstacle[1])] == "box0"
    point = np.asarray(met.collision_point_m[1])
    box_face_x = float(mp.env.box_center[0, 0] + mp.env.box_half[0, 0])  # the +x face
    assert abs(point[0] - box_face_x) < 0.1 and abs(point[1]) < 3.0, point
    assert ms.part_names(cfg)[int(met.collision_part[1])]  # a named part
    assert float(met.min_clearance_m[1]) <= 0.0
    assert abs(float(met.flown_time_s[1]) - float(met.collision_time_s[1])) < 2e-3
    # Rows 2 and 3: feedback weights 0, gains different: the same mission, bit for bit.
    for leaf in jax.tree.leaves(met):
        np.testing.assert_array_equal(np.asarray(leaf)[2], np.asarray(leaf)[3])
    assert float(met.mean_feedback_force_N[2]) < 1e-9 and float(met.mean_feedback_force_N[0]) > 0.1


@pytest.mark.slow
def test_gradient_of_smooth_mission_loss_wrt_feedback_gain_and_kp_is_finite(world):
    cfg, s = world
    mp = ms.mission_params(cfg, time_limit=2.0)
    subj = _mean_subject(cfg, mp)
    key = jax.random.PRNGKey(1)

    def loss(theta):
        k1, kp = theta
        m = mp.replace(feedback=mp.feedback.replace(k_1=k1 * jnp.ones(3)))
        p = s.params.replace(gains=s.params.gains.replace(kp=s.params.gains.kp.at[:3].set(kp)))
        met, _ = ms.fly_mission(s.model, p, m, s.sample(NOMINAL), subj, key, record=False)
        return (met.flight.loss_tracking + met.loss_distance + met.loss_clearance
                - met.smooth_completion + 1e-3 * met.effort_sq_N2s)  # fmt: skip

    theta = (jnp.asarray(6.0), jnp.asarray(9.0))
    val, g = jax.jit(jax.value_and_grad(loss))(theta)
    g = np.asarray(jnp.stack(g))
    assert np.isfinite(float(val)) and np.all(np.isfinite(g)), g
    assert np.all(np.abs(g) > 0), g


def test_the_default_mission_starts_clear_with_10_and_15_percent_offsets():
    """Every draw of 10 % contact offsets and at least 99.9 % of 15 % ones start at least
    environment.start_clearance from the box and the ground (4000 draws each)."""
    from cooptele.config import load_config
    from cooptele.model.geometry import sample_offsets
    from cooptele.sim import build
    from cooptele.sim.plant import Sample

    cfg = load_config(ROOT / "configs" / "mission.yaml")
    s, mp = build.setup(cfg, 0.1), ms.mission_params(cfg, 0.1)
    subj = _mean_subject(cfg, mp)
    d0 = jax.jit(jax.vmap(lambda off: ms.mission_start(s.model, s.params, mp, Sample(offsets=off), subj,
                                                       jax.random.PRNGKey(0))[1].source.mis.start_clearance))
    for frac, need in ((0.10, 1.0), (0.15, 0.999)):
        keys = jax.random.split(jax.random.PRNGKey(7), 4000)
        off = jax.vmap(lambda k: sample_offsets(k, 3, frac * cfg.object.characteristic_size))(keys)
        clear = np.asarray(d0(off)) >= float(mp.env.start_clearance)
        assert clear.mean() >= need, (frac, clear.mean())


def test_an_invalid_start_is_flagged_and_does_not_fly(world):
    """A box 0.5 m nearer: every team starts inside its clearance margin: INVALID_START, no
    tick flown, no collision counted; the batch runner returns at once."""
    cfg, s = world
    mp = ms.mission_params(cfg, time_limit=40.0)  # the shapes of the batch above: one compiled program
    near = mp.replace(env=mp.env.replace(box_center=mp.env.box_center + jnp.array([0.5, 0.0, 0.0])))
    good = _mean_subject(cfg, near)
    cohort = ch.Cohort(sample=_rows([s.sample(NOMINAL)] * 4), subject=_rows([good] * 4),
                       key=jnp.stack([jax.random.PRNGKey(i) for i in range(4)]))
    met = jax.device_get(ch.BatchRunner(s, near, segment=1000).run(cohort, ch.stack_feedback([near.feedback] * 4)))
    assert all(ms.Outcome(int(o)) == ms.Outcome.INVALID_START for o in met.outcome)
    assert np.all(met.invalid_start) and not np.any(met.collided) and np.all(met.flown_time_s == 0.0)
    assert np.all(met.start_clearance_m < float(near.env.start_clearance))
