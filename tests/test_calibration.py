"""The study's arms and the operator calibration's pieces: the feedback-off arm keeps the
device's centring spring, candidates keep each spread's shape, the moments and their
distance to Table I's, and a tiny calibration end to end on the batch engine (slow)."""

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cooptele.batch import calibrate as cal
from cooptele.batch import study_sweep
from cooptele.batch.spec import feedback_off
from cooptele.config import ConfigError, load_config
from cooptele.reports import study
from cooptele.sim import mission as ms

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "configs" / "mission.yaml"


def test_the_feedback_off_arm_switches_the_information_forces_and_keeps_the_spring():
    sw = study_sweep(MISSION, 2)
    on, off = sw.configs
    assert on.feedback.centring.enabled and on.feedback.obstacle.enabled and on.feedback.tracking.enabled
    assert off.feedback.centring.enabled  # device mechanics in both arms
    assert not off.feedback.obstacle.enabled and not off.feedback.tracking.enabled
    assert off.feedback.centring.k_h == on.feedback.centring.k_h  # untouched
    every = study_sweep(MISSION, 2, off=("centring", "obstacle", "tracking")).configs[1]
    assert not every.feedback.centring.enabled  # the ablation of every term, when asked
    only = study_sweep(MISSION, 2, off=("tracking",)).configs[1]
    assert only.feedback.obstacle.enabled and not only.feedback.tracking.enabled
    with pytest.raises(ConfigError, match="--off nope: each term must be one of centring, obstacle, tracking"):
        feedback_off(("nope",))
    # `cooptele mission --no-feedback` flies the same arm
    fbp = ms.information_off(load_config(MISSION).feedback.to_params())
    assert float(fbp.w_centring) == 1.0 and float(fbp.w_obstacle) == 0.0 and float(fbp.w_tracking) == 0.0


def test_a_candidate_moves_the_means_keeps_each_spread_and_the_route_ratios():
    op = cal.scenario_section(MISSION)["operator"]
    new = cal.candidate(op, ["cruise_speed", "margin", "route_right", "percept_noise"], [0.8, 0.5, 0.3, 0.02])
    cs = new["cruise_speed"]
    assert cs["mean"] == 0.8 and math.isclose(cs["std"] / cs["mean"], op["cruise_speed"]["std"] / op["cruise_speed"]["mean"])
    assert cs["low"] <= 0.8 <= cs["high"] and cs["low"] == op["cruise_speed"]["low"]
    assert new["margin"]["mean"] == 0.5 and new["margin"]["low"] == op["margin"]["low"]
    r, r0 = new["routes"], op["routes"]
    assert math.isclose(r["right"], 0.3) and math.isclose(r["over"] + r["left"] + r["right"], 1.0)
    assert math.isclose(r["over"] / r["left"], r0["over"] / r0["left"])
    assert op["cruise_speed"]["mean"] != 0.8  # the scenario's section is not modified
    # every candidate is a valid scenario
    sw = cal.calibration_sweep(MISSION, ["cruise_speed", "margin"], np.array([[0.3, 0.5], [0.85, 1.3]]), 2)
    assert [c.operator.cruise_speed.mean for c in sw.configs] == [0.3, 0.85]
    assert all(not c.feedback.obstacle.enabled and c.feedback.centring.enabled for c in sw.configs)
    with pytest.raises(ConfigError, match="--parameters speed"):
        cal.check_names(["speed"])


def test_the_slave_bandwidth_scales_the_translational_loop_and_keeps_its_damping():
    sec = cal.scenario_section(MISSION)
    kp, kd = sec["gains"]["kp"], sec["gains"]["kd"]
    pt = cal.case(sec, ["cruise_speed", "slave_bandwidth"], [0.6, 0.5])
    assert pt["gains.kp"] == [k * 0.25 for k in kp[:3]] + kp[3:] and pt["gains.kd"] == [k * 0.5 for k in kd[:3]] + kd[3:]
    for i in range(3):  # natural frequency x 0.5, damping ratio kd / (2 sqrt(kp)) unchanged
        assert math.isclose(math.sqrt(pt["gains.kp"][i]), 0.5 * math.sqrt(kp[i]))
        assert math.isclose(pt["gains.kd"][i] / math.sqrt(pt["gains.kp"][i]), kd[i] / math.sqrt(kp[i]))
    assert pt["operator"]["cruise_speed"]["mean"] == 0.6
    assert set(cal.case(sec, ["cruise_speed"], [0.6])) == {"operator"}  # gains untouched unless calibrated
    sw = cal.calibration_sweep(MISSION, ["slave_bandwidth", "margin"], np.array([[0.5, 0.5], [1.0, 1.3]]), 2)
    assert [list(c.gains.kp) for c in sw.configs] == [[k * 0.25 for k in kp[:3]] + kp[3:], kp]
    assert [c.operator.margin.mean for c in sw.configs] == [0.5, 1.3]


def test_the_design_fills_its_box_and_refining_stays_inside_the_range():
    names = ["cruise_speed", "delay_ms"]
    v = cal.design(names, 64, seed=0)
    lo = np.array([cal.PARAMETERS[k][1] for k in names])
    hi = np.array([cal.PARAMETERS[k][2] for k in names])
    assert v.shape == (64, 2) and np.all(v >= lo) and np.all(v <= hi)
    assert np.all(np.ptp(v, axis=0) > 0.9 * (hi - lo))  # space-filling: it reaches across
    box = cal.refine_bounds(names, np.array([0.26, 300.0]))
    assert box["cruise_speed"][0] == cal.PARAMETERS["cruise_speed"][1]  # clipped at the range
    assert box["delay_ms"] == (300.0 - 0.125 * 230.0, 300.0 + 0.125 * 230.0)
    w = cal.design(names, 16, seed=1, bounds=box)
    assert np.all(w[:, 1] >= box["delay_ms"][0]) and np.all(w[:, 1] <= box["delay_ms"][1])


def test_moments_and_their_distance_to_the_papers_feedback_off_arm():
    t = cal.Target.paper("off")
    se = t.standard_errors()
    assert math.isclose(se["t_f_mean"], 3.92 / math.sqrt(8)) and math.isclose(se["failure"], math.sqrt(0.2 * 0.8 / 10))
    rng = np.random.default_rng(0)
    rows = [{"outcome": "COMPLETED", "completed": True, "collided": False, "t_f_s": 27.82 + 3.92 * z,
             "tracking_performance_m": 0.172 + 0.038 * w} for z, w in rng.standard_normal((4000, 2))]
    rows += [{"outcome": "COLLIDED", "completed": False, "collided": True, "t_f_s": math.nan,
              "tracking_performance_m": math.nan}] * 1000
    rows += [{"outcome": "INVALID_START", "completed": False, "collided": False, "t_f_s": math.nan,
              "tracking_performance_m": math.nan}] * 7  # not counted
    m = cal.moments_of(rows)
    assert m["subjects"] == 5000 and m["completed"] == 4000 and math.isclose(m["failure"], 0.2)
    assert abs(m["t_f_mean"] - 27.82) < 0.2 and abs(m["tracking_std"] - 0.038) < 0.002
    assert cal.distance(m, t) < 0.1  # the target's own population is near it
    far = dict(m, t_f_mean=27.82 + 5 * se["t_f_mean"])
    assert 20 < cal.distance(far, t) < 30  # five standard errors of one moment: ~25
    assert cal.distance(dict(m, tracking_std=math.nan), t) == math.inf
    assert math.isclose(cal.accept_threshold(), 11.0705, rel_tol=1e-4)


def test_the_ranges_a_ten_subject_study_would_report():
    """Bootstrapped 10-subject studies of a known population: the ranges hold its values,
    are as wide as ten subjects make them, and the same subjects fly both arms."""
    rng = np.random.default_rng(1)
    rows = []
    for i in range(2000):
        hit = rng.random() < 0.2
        for arm, shift in (("on", -1.0), ("off", 0.0)):
            rows.append({"subject": i, "feedback": arm, "outcome": "COLLIDED" if hit else "COMPLETED",
                         "collided": hit, "completed": not hit, "t_f_s": 28.0 + shift + 4.0 * rng.standard_normal(),
                         "tracking_performance_m": 0.17 + 0.04 * rng.standard_normal(), "diverged": False,
                         "timed_out": False, "mean_hand_force_N": 2.0, "min_clearance_m": 0.3})
    r = study.paper_size_intervals(rows, n_boot=2000)
    assert r["subjects"] == 10 and r["studies"] == 2000
    lo, hi = r["off"]["failure"]
    assert lo == 0.0 and 0.4 <= hi <= 0.6  # binomial(10, 0.2): 0 to 5 collisions
    lo, hi = r["off"]["t_f_mean"]
    assert lo < 28.0 < hi and 4.0 < hi - lo < 8.0  # +-1.96 x 4/sqrt(8) around the mean
    assert r["on"]["t_f_mean"][1] < r["off"]["t_f_mean"][1]  # the on arm's 1 s shift
    assert r["on"]["failure"] == r["off"]["failure"]  # same subjects, same collisions in both arms
    md = study.table_markdown(study.summarise(rows[:40]), "cmd", {})
    assert "| t_f_mean | 26.88 |" in md and "| tracking_std | 0.038 |" in md  # the paper's own numbers beside


@pytest.mark.slow  # a mission sweep's compile
def test_a_tiny_calibration_runs_end_to_end_and_its_scenario_loads(tmp_path):
    from experiments import calibrate_operators

    out, scen = tmp_path / "cal", tmp_path / "calibrated.yaml"
    calibrate_operators.main(["--config", str(MISSION), "--parameters", "cruise_speed", "slave_bandwidth", "--design", "2",
                              "--subjects", "2", "--refine", "2", "--refine-subjects", "2", "--refine-around", "2", "--time-limit", "0.3",
                              "--chunk", "4", "--lanes", "2", "--set", "allocation.solver=closed_form",
                              "--out", str(out), "--scenario-out", str(scen)])
    rep = json.loads((out / "calibration.json").read_text())
    df = pd.read_csv(out / "design.csv")
    assert len(df) == 4 and set(df["design"]) == {"coarse", "fine"} and rep["candidates"] == 4
    names = ["cruise_speed", "slave_bandwidth"]
    starts = df[df["design"] == "coarse"].sort_values("distance", kind="stable")  # the fit's order
    fine = df[df["design"] == "fine"]
    for (_, start), (_, row) in zip(starts.iterrows(), fine.iterrows()):  # --refine-around 2: one around each
        box = cal.refine_bounds(names, start[names].to_numpy(float))
        assert all(box[k][0] <= row[k] <= box[k][1] for k in names)
    best = df.loc[df["distance"].idxmin()]
    cfg = load_config(scen)
    assert math.isclose(cfg.operator.cruise_speed.mean, best["cruise_speed"], rel_tol=1e-12)
    base = load_config(MISSION)
    assert math.isclose(cfg.gains.kp[0], base.gains.kp[0] * best["slave_bandwidth"] ** 2, rel_tol=1e-12)
    assert cfg.gains.kp[3] == base.gains.kp[3]
    assert cfg.allocation.solver == "closed_form"
    assert np.all(df["subjects"] == 2)
