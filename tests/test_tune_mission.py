"""The gain tuner in mission mode: the CI-sized mission tune file (the teleoperated
mission over the surrogate operators, K_1 of (26) among the tuned gains) runs end to end
through the CLI. Its own file, so that its programs (the operator source's) compile on
the other pytest worker than the reference-mode tune files'. In the slow tier: the gradient
program of the mission (the operator source, both channels, the clearance) is the
suite's largest compile (2.5-3 min cold on two cores); the tuner itself is tested in the
default tier through the reference-mode tune files (tests/test_tune.py)."""

from pathlib import Path

import pytest

from cooptele.cli import main
from cooptele.tune import load_tune
from helpers import check_tune_outputs

TUNE = Path(__file__).resolve().parents[1] / "configs" / "tune"


@pytest.mark.slow
def test_mission_ci_runs_end_to_end(tmp_path):
    out = tmp_path / "mission"
    assert main(["tune", str(TUNE / "mission_ci.yaml"), "--out", str(out)]) == 0
    _, v, _ = check_tune_outputs(out, load_tune(TUNE / "mission_ci.yaml"))
    assert "min_clearance_m" in v and "completed" in v
