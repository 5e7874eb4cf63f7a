"""The user-facing commands end to end on CI-sized runs: what they write, and what they say."""

import json

import numpy as np
from typer.testing import CliRunner

from cooptele.cli import app

from helpers import ROOT

PAPER = str(ROOT / "configs" / "paper.yaml")


def test_fly_writes_trajectory_metrics_config_and_figures(tmp_path):
    out = tmp_path / "fly"
    res = CliRunner().invoke(app, ["fly", PAPER, "--out", str(out), "--set", "flight.duration=1.0",
                                   "--offsets", "random", "--seed", "3", "--chunk", "1.0"])
    assert res.exit_code == 0, res.output
    for name in ("trajectory.npz", "config.yaml", "metrics.json", "fig6_path_errors.png",
                 "fig7_wrench_allocation.png", "fig8_attitude_motors.png", "constraint_margins.png"):
        assert (out / name).stat().st_size > 0, name
    met = json.loads((out / "metrics.json").read_text())
    assert met["diverged"] is False and 0 < met["max_position_error_m"] < 0.3
    assert set(met["violation_fraction"]) == {"cone", "thrust_max", "thrust_min", "fragility", "slip", "pull_off",
                                              "twist", "peel"}
    traj = np.load(out / "trajectory.npz")
    assert traj["p"].shape == (100, 3) and traj["chi"].shape == (100, 3, 8)
    assert np.abs(np.asarray(met["contact_offsets_m"])).max() > 0  # --offsets random was flown


def test_mission_writes_the_haptic_side_too(tmp_path):
    out = tmp_path / "mission"
    res = CliRunner().invoke(app, ["mission", str(ROOT / "configs" / "mission.yaml"), "--out", str(out),
                                   "--time-limit", "0.5", "--chunk", "0.5"])
    assert res.exit_code == 0, res.output
    met = json.loads((out / "metrics.json").read_text())
    assert met["outcome"] == "TIMED_OUT" and met["time_limit_s"] == 0.5
    assert met["mean_hand_force_N"] > 0
    traj = np.load(out / "trajectory.npz")
    assert traj["h_x_m"].shape == (50, 3) and traj["p"].shape == (50, 3)
    assert len(list(out.glob("*.png"))) >= 5
