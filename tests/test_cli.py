"""The user-facing commands end to end on CI-sized runs: what they write, and what they say."""

import json

import numpy as np
import yaml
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
    # ... and the config written beside it says so: `fly config.yaml` flies the same contacts
    written = yaml.safe_load((out / "config.yaml").read_text())
    np.testing.assert_array_equal(written["contacts"]["offsets"], met["contact_offsets_m"])


def test_fly_flies_the_configs_offsets_and_marks_a_divergence_on_its_figures(tmp_path, monkeypatch):
    """configs/paper.yaml flies its 10 % contact offsets by default; a flight that leaves
    flight.divergence_error exits 1 saying why, and its figures carry the verdict and a
    line at the divergence time (the program of the test above: only traced values differ)."""
    from cooptele.config import load_config
    from cooptele.reports import figures as figs

    drawn = {}
    save = figs.save_figure

    def keep(fig, path, **kw):
        drawn[path.name] = fig
        save(fig, path, **kw)

    monkeypatch.setattr(figs, "save_figure", keep)
    out = tmp_path / "fly"
    res = CliRunner().invoke(app, ["fly", PAPER, "--out", str(out), "--set", "flight.duration=1.0",
                                   "--set", "flight.divergence_error=5e-4", "--chunk", "1.0"])
    assert res.exit_code == 1, res.output
    met = json.loads((out / "metrics.json").read_text())
    assert met["outcome"] == "DIVERGED" and 0 < met["diverged_time_s"] < 1.0
    assert "verdict DIVERGED" in res.output and f"diverged at t = {met['diverged_time_s']:.2f} s" in res.output
    np.testing.assert_allclose(met["contact_offsets_m"], load_config(PAPER).contacts.offsets)
    label = f"DIVERGED at {met['diverged_time_s']:.2f} s"
    assert set(drawn) == {"fig6_path_errors.png", "fig7_wrench_allocation.png", "fig8_attitude_motors.png",
                          "constraint_margins.png"}
    for name, fig in drawn.items():
        assert label in fig._suptitle.get_text(), name
        marks = [ln for a in fig.axes for ln in a.get_lines()
                 if ln.get_label() == label and np.allclose(ln.get_xdata(), met["diverged_time_s"])]
        assert marks, name
    tau = drawn["fig7_wrench_allocation.png"].axes[1]  # the object torque: real, with the offsets
    assert tau.get_title().startswith("(b)")
    assert max(np.abs(ln.get_ydata()).max() for ln in tau.get_lines()[:3]) > 1e-3


def test_mission_writes_the_haptic_side_too(tmp_path):
    out = tmp_path / "mission"
    # the haptic side's plumbing: the closed form (tests/helpers.py, CLOSED_FORM)
    res = CliRunner().invoke(app, ["mission", str(ROOT / "configs" / "mission.yaml"), "--out", str(out),
                                   "--time-limit", "0.5", "--chunk", "0.5", "--set", "allocation.solver=closed_form"])
    assert res.exit_code == 0, res.output
    met = json.loads((out / "metrics.json").read_text())
    assert met["outcome"] == "TIMED_OUT" and met["time_limit_s"] == 0.5
    assert met["mean_hand_force_N"] > 0
    traj = np.load(out / "trajectory.npz")
    assert traj["h_x_m"].shape == (50, 3) and traj["p"].shape == (50, 3)
    assert len(list(out.glob("*.png"))) >= 5


def test_one_sample_commands_fly_on_the_cpu_unless_told():
    """fly/mission --platform auto pick the CPU before JAX's backends start; a user's
    JAX_PLATFORMS and --platform gpu leave JAX's own choice alone (one fresh process, whose
    backends never start)."""
    import os
    import subprocess
    import sys

    code = """
import os, jax
from cooptele.cli.common import Platform, choose_platform
for arg, env in (("auto", None), ("cpu", None), ("gpu", None), ("auto", "cuda,cpu")):
    jax.config.update("jax_platforms", None)
    os.environ.pop("JAX_PLATFORMS", None) if env is None else os.environ.update(JAX_PLATFORMS=env)
    choose_platform(Platform(arg))
    print(jax.config.jax_platforms)
"""
    env = {k: v for k, v in os.environ.items() if k != "JAX_PLATFORMS"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["cpu", "cpu", "None", "None"], out.stdout
