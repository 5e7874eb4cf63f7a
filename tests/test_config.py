"""Config validation: every mistake refused before compute, one line naming the key."""

import subprocess
import sys
from pathlib import Path

import pytest

from cooptele.config import ConfigError, load_config, validate

ROOT = Path(__file__).resolve().parents[1]


def test_paper_config_loads_with_the_papers_numbers():
    cfg = load_config(ROOT / "configs/paper.yaml")
    assert cfg.vehicles.count == 3 and cfg.vehicles.mass == 0.7
    assert cfg.object.shape == "cylinder" and cfg.object.mass == 2.4
    assert cfg.object.size == (0.12, 0.30)
    from cooptele.reports.figures import team_radius

    assert team_radius(cfg) == pytest.approx(0.60, abs=1e-9)


def test_paper_config_flies_the_documented_draw_of_10_percent_offsets():
    """contacts.offsets of configs/paper.yaml: sample_offsets(key(0), 3, 0.10 x 0.30 m) in
    float64 (what ``fly --offsets random --seed 0`` draws), rounded to 0.01 mm."""
    import jax
    import numpy as np

    from cooptele.model.geometry import sample_offsets

    cfg = load_config(ROOT / "configs/paper.yaml")
    bound = cfg.contacts.offset_fraction * cfg.object.characteristic_size
    drawn = np.asarray(sample_offsets(jax.random.key(0), cfg.vehicles.count, bound))
    assert drawn.dtype == np.float64
    np.testing.assert_allclose(np.asarray(cfg.contacts.offsets), drawn, rtol=0, atol=5e-6 + 1e-12)
    assert np.all(np.linalg.norm(np.asarray(cfg.contacts.offsets), axis=1) <= bound)


@pytest.mark.parametrize(
    "raw, key, rule",
    [
        ({"vehicles": {"mass": -1.0}}, "vehicles.mass", "greater than 0"),
        ({"object": {"mass": 0}}, "object.mass", "greater than 0"),
        ({"vehicles": {"thrust": [30.0, 20.0]}}, "vehicles.thrust", "f_min < f_max"),
        ({"vehicles": {"thrust": [2.0, 40.0]}}, "vehicles.thrust", "four rotors"),
        ({"vehicles": {"cone_half_angle_deg": 95}}, "vehicles.cone_half_angle_deg", "less than 90"),
        ({"vehicles": {"cone_half_angle_deg": 0}}, "vehicles.cone_half_angle_deg", "greater than 0"),
        ({"vehicles": {"count": 2}}, "vehicles.count", "greater than or equal to 3"),
        ({"gains": {"kp": [1, 2, 3]}}, "gains.kp", "too few values"),
        ({"gains": {"kd": [1, 1, 1, 1, 1, -1]}}, "gains.kd", "> 0"),
        ({"vehicles": {"mass": "heavy"}}, "vehicles.mass", "expected a number"),
        ({"vehicle": {"mass": 1.0}}, "vehicle", "Extra inputs"),
        ({"object": {"shape": "torus"}}, "object.shape", "cylinder"),
        ({"object": {"shape": "box", "size": [0.3, 0.3]}}, "object.size", "takes 3 numbers"),
        ({"contacts": {"heights": 0.5}}, "contacts.heights", "within"),
        ({"contacts": {"azimuths_deg": [0, 120]}}, "contacts.azimuths_deg", "need 3"),
        ({"rates": {"physics_dt": -0.001}}, "rates.physics_dt", "greater than 0"),
        ({"plant": {"joints": {"damping": 0.8}}}, "plant.joints.damping", "explicit damping"),
    ],
)
def test_bad_input_is_refused_naming_key_and_rule(raw, key, rule):
    with pytest.raises(ConfigError) as e:
        validate(raw)
    msg = str(e.value)
    assert msg.startswith(key + ":"), msg
    assert rule in msg, msg
    assert len(msg.splitlines()) == 1, msg


def test_collinear_contacts_refused_at_load():
    # three contacts on one face of a box at one height: the joints are collinear, rank(G) = 5
    with pytest.raises(ConfigError, match=r"^contacts: grasp matrix \(3\) has rank 5 < 6"):
        validate({"object": {"shape": "box", "size": [0.3, 0.3, 0.3]},
                  "contacts": {"azimuths_deg": [-25, 0, 25], "tool_length": 0.6}})


def test_overlapping_rotors_refused():
    with pytest.raises(ConfigError, match=r"^contacts: two vehicles' rotor discs overlap"):
        validate({"contacts": {"tool_length": 0.02}})


def test_cli_reports_config_error_in_one_line_without_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("vehicles:\n  mass: -0.7\n")
    r = subprocess.run([sys.executable, "-m", "cooptele.cli", "fly", str(bad), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert lines == ["config error vehicles.mass: Input should be greater than 0 (got -0.7)"], r.stderr
    assert "Traceback" not in r.stderr
