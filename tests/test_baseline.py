"""The benchmark's baselines fly the same loops as cooptele's JAX/MJX code.

* Flight (experiments/baseline_numpy.py, MuJoCo C + NumPy controllers): same qpos at
  every control step and the same metrics as loop.fly, on a 2 s flight of
  configs/paper.yaml with 10 % contact offsets.
* Mission (experiments/baseline_mission.py: device (7), feedback (21)-(26), surrogate
  operator with the JAX operator's own noise stream, clearance and outcome bookkeeping):
  two short missions of configs/mission.yaml with 10 % offsets, the default subject and
  one driven into a box placed just ahead (collision path), against mission.fly_mission's
  start / period / finalize.
"""

from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from cooptele.config import load_config
from cooptele.config.plant_schema import IDEAL
from cooptele.master import operator as op
from cooptele.model import geometry, mjcf
from cooptele.sim import build, episode, loop, plant
from cooptele.sim import mission as ms

from helpers import CLOSED_FORM, offsets_at_max, paper_setup

from experiments import baseline_mission as bm
from experiments import baseline_numpy as bl

ROOT = Path(__file__).resolve().parents[1]

DURATION = 2.0  # s
QPOS_TOL = 1e-6  # max |qpos_C - qpos_MJX| over all control steps
METRIC_RTOL = 1e-6
SCALARS = ("max_position_error_m", "tracking_performance_m", "rms_position_error_m",
           "max_attitude_error_deg", "max_rotor_thrust_N", "loss_tracking", "loss_violation")  # fmt: skip
COUNTS = ("saturation_count", "allocation_not_converged", "flown_time_s", "diverged")


@pytest.fixture(scope="module")
def world():
    # the numpy baseline implements the closed form on the ideal team of the paper's equations
    s = paper_setup(DURATION, **IDEAL, **CLOSED_FORM)
    return s, bl.plan_from_setup(s), offsets_at_max(s.cfg, 2, seed=3)


@pytest.fixture(scope="module")
def jax_flight(world):
    s, _, off = world
    return _jax_trajectory(s, s.sample(off[0]))


def _jax_trajectory(s, sample):
    """qpos after every control period and the StepLog (the episode's periods with the state
    read out after each), and loop.fly's Metrics."""

    def run(sample):
        ep, carry = loop.start(s.model, s.params, sample)

        def body(c, xs):
            k, p_d, v_d = xs
            c, (log, _) = episode.period(ep, c, k, (p_d, v_d))
            return c, (c.plant.data.qpos, log)

        carry, (qpos, log) = jax.lax.scan(body, carry, (jnp.arange(s.steps), s.ref_p, s.ref_v))
        met, _ = loop.fly(s.model, s.params, sample, s.ref_p, s.ref_v, record=False)  # the public API
        return qpos, log, met

    return jax.device_get(jax.jit(run)(sample))


def test_true_grasp_matches_cooptele_geometry(world):
    s, plan, off = world
    g_np = bl.true_grasp(plan, off[0])
    g_jx = jax.device_get(plant.true_grasp(s.params, s.sample(off[0])))
    for name in ("contact", "frame", "r", "r_b", "neutral"):
        np.testing.assert_allclose(getattr(g_np, name), np.asarray(getattr(g_jx, name)), atol=1e-12,
                                   err_msg=f"grasp.{name}")  # fmt: skip


@pytest.mark.parametrize("stepper", ["mj_step", "rollout"])
def test_baseline_flies_the_same_loop_as_jax(world, jax_flight, stepper):
    s, plan, off = world
    qpos_j, log_j, met_j = jax_flight

    fl = bl.Flyer(plan, stepper)
    met_c, log_c = fl.fly(off[0], record=True)
    fl.close()

    assert log_c["qpos"].shape == qpos_j.shape
    print(f"{stepper}: max |dqpos| {np.abs(log_c['qpos'] - qpos_j).max():.2e}, max pos err rel diff "
          f"{abs(met_c['max_position_error_m'] / float(met_j.max_position_error_m) - 1):.2e}")
    err = np.abs(log_c["qpos"] - qpos_j)
    k_bad = int(np.argmax(err.max(-1)))
    assert err.max() < QPOS_TOL, f"qpos differs by {err.max():.2e} at control step {k_bad} ({stepper})"
    assert np.linalg.norm(qpos_j[-1, :3] - qpos_j[0, :3]) > 0.01  # the team really flew (3 cm in 2 s)
    np.testing.assert_allclose(log_c["thrust"], np.asarray(log_j.rotor_thrust), atol=1e-5, err_msg="rotor thrust")
    np.testing.assert_allclose(log_c["chi"], np.asarray(log_j.chi), atol=1e-5, err_msg="chi margins")
    np.testing.assert_allclose(log_c["f_alloc"], np.asarray(log_j.f_alloc), atol=1e-5, err_msg="allocation")

    for name in SCALARS:
        np.testing.assert_allclose(met_c[name], float(getattr(met_j, name)), rtol=METRIC_RTOL, err_msg=name)
    for name in COUNTS:
        assert met_c[name] == pytest.approx(float(getattr(met_j, name))), name
    np.testing.assert_allclose(met_c["worst_margin"], np.asarray(met_j.worst_margin), rtol=METRIC_RTOL,
                               atol=1e-9, err_msg="worst_margin")  # fmt: skip
    np.testing.assert_array_equal(met_c["violation_fraction"], np.asarray(met_j.violation_fraction))


def test_moving_tools_equals_compiling_at_true_contacts(world):
    """set_contacts (body_pos/body_quat) gives the model mjcf.build_model compiles at the true grasp."""
    s, plan, off = world
    nominal = geometry.grasp_from_config(s.cfg, np.zeros((3, 2)))
    g = bl.true_grasp(plan, off[1])
    compiled = mjcf.build_model(s.cfg, jax.device_get(plant.true_grasp(s.params, s.sample(off[1]))), nominal)
    moved = mujoco.MjModel.from_xml_string(plan.xml)
    bl.set_contacts(moved, plan, g)
    da, db = mujoco.MjData(compiled), mujoco.MjData(moved)
    ctrl = np.linspace(2.0, 5.0, compiled.nu)
    for _ in range(300):
        da.ctrl[:] = db.ctrl[:] = ctrl
        mujoco.mj_step(compiled, da)
        mujoco.mj_step(moved, db)
    np.testing.assert_allclose(db.qpos, da.qpos, atol=1e-9)


def test_process_and_thread_pools_give_the_serial_results(world):
    s, plan, off = world
    serial, _ = bl.run_serial(plan, off)
    for kind in ("process", "thread"):  # one sample per worker
        pooled, wall = bl.run_pool(plan, off, workers=2, kind=kind)
        assert wall > 0
        for a, b in zip(serial, pooled):
            assert a["max_position_error_m"] == b["max_position_error_m"], kind


# --------------------------------------------------------------------------- the mission

MISSION_TIME_LIMIT = 0.6  # s
MISSION_SCALARS = ("flown_time_s", "min_clearance_m", "final_distance_m", "min_distance_m", "effort_sq_N2s",
           "mean_hand_force_N", "mean_feedback_force_N", "max_feedback_force_N", "max_obstacle_force_N",
           "soft_min_clearance_m", "loss_clearance", "smooth_completion", "loss_distance")  # fmt: skip
MISSION_FLAGS = ("outcome", "completed", "collided", "diverged", "timed_out", "collision_part", "collision_obstacle")


@pytest.fixture(scope="module")
def mission_world():
    cfg = load_config(ROOT / "configs" / "mission.yaml", {**IDEAL, **CLOSED_FORM})  # the baseline's team
    s = build.setup(cfg, MISSION_TIME_LIMIT)
    mp = ms.mission_params(cfg, time_limit=MISSION_TIME_LIMIT)
    subj = op.mean_subject(cfg.operator.to_params(mp.env))
    subj = jax.tree.map(lambda x: x.astype(jnp.float64) if jnp.issubdtype(x.dtype, jnp.floating) else x, subj)
    return cfg, s, mp, subj


@pytest.fixture(scope="module")
def jax_mission(mission_world):
    """One compiled program: per-period qpos and x_d (mission_start + scan of the period) and
    the MissionMetrics of finalize (= fly_mission's); mp / subject are traced arguments."""
    _, s, _, _ = mission_world

    def run(mp, subject, key, sample):
        ep, carry = ms.mission_start(s.model, s.params, mp, sample, subject, key)

        def body(c, k):
            c, _ = episode.period(ep, c, k, None)
            return c, (c.plant.data.qpos, c.source.dev.x_d)

        carry, out = jax.lax.scan(body, carry, jnp.arange(mp.periods))
        return out, ms.finalize(carry, s.params, mp)

    return jax.jit(run)


def _cases(mission_world):
    cfg, s, mp, subj = mission_world
    # The paper's box 1 cm nearer the team (which starts 1.5 cm from its +x face), and
    # a subject whose route runs straight at it: the team touches it within the time limit.
    # (the mission's box stands 10 cm further off than the paper's: 11 cm nearer; the start
    # margin off, as the baseline has none)
    near = mp.replace(env=mp.env.replace(box_center=mp.env.box_center + jnp.array([0.11, 0.0, 0.0]),
                                         start_clearance=jnp.asarray(0.0)))
    at_box = subj.replace(waypoints=jnp.stack([mp.env.start, jnp.array([-1.0, 0.0, 0.0]),
                                               jnp.array([-1.5, 0.0, 0.0]), mp.env.target]))  # fmt: skip
    return {"default": (mp, subj), "into_box": (near, at_box)}


@pytest.mark.slow
@pytest.mark.parametrize("case", ["default", "into_box"])
def test_mission_baseline_agrees_with_jax(mission_world, jax_mission, case):
    cfg, s, _, _ = mission_world
    mp, subj = _cases(mission_world)[case]
    off = offsets_at_max(cfg, 1, seed=5)[0]
    key = jax.random.PRNGKey(7)
    (qpos_j, xd_j), met_j = jax.device_get(jax_mission(mp, subj, key, s.sample(off)))

    plan = bm.plan_from_mission(s, mp)
    noise = bm.jax_noise(key, mp.periods * s.params.control_every)
    met_c, log_c = bm.MissionFlyer(plan).fly(off, bm.subject_dict(subj), noise, record=True)

    k = log_c["qpos"].shape[0]  # the baseline stops when the mission ends (JAX flies on frozen)
    assert k == mp.periods or met_c["outcome"] != ms.Outcome.TIMED_OUT
    err = np.abs(log_c["qpos"] - qpos_j[:k]).max()
    print(f"{case}: outcome {ms.Outcome(met_c['outcome']).name}, {k} periods, max |dqpos| {err:.2e}, "
          f"min clearance {met_c['min_clearance_m']:.4f} m")
    assert err < QPOS_TOL, f"qpos differs by {err:.2e}"
    np.testing.assert_allclose(log_c["x_d"], xd_j[:k], atol=QPOS_TOL, err_msg="haptic reference x_d")
    if k < mp.periods:  # frozen in JAX from there on
        np.testing.assert_allclose(qpos_j[k:], np.broadcast_to(qpos_j[k - 1], qpos_j[k:].shape), atol=1e-12)
    for name in MISSION_FLAGS:
        assert int(met_c[name]) == int(np.asarray(getattr(met_j, name))), name
    for name in MISSION_SCALARS:
        np.testing.assert_allclose(met_c[name], float(np.asarray(getattr(met_j, name))), rtol=METRIC_RTOL, atol=1e-12,
                                   err_msg=name)  # fmt: skip
    for name in ("t_f_s", "collision_time_s", "diverged_time_s"):
        np.testing.assert_allclose(met_c[name], float(np.asarray(getattr(met_j, name))), atol=1e-9, err_msg=name)
    np.testing.assert_allclose(met_c["collision_point_m"], np.asarray(met_j.collision_point_m), atol=1e-9)
    for name in ("max_position_error_m", "tracking_performance_m", "max_rotor_thrust_N", "loss_violation",
                 "flown_time_s"):
        np.testing.assert_allclose(met_c["flight"][name], float(np.asarray(getattr(met_j.flight, name))),
                                   rtol=METRIC_RTOL, atol=1e-12, err_msg=f"flight.{name}")  # fmt: skip
    if case == "into_box":
        assert met_c["collided"] and ms.obstacle_names(cfg)[met_c["collision_obstacle"]] == "box0"
    else:
        assert met_c["timed_out"] and met_c["mean_hand_force_N"] > 0 and met_c["mean_feedback_force_N"] > 0
