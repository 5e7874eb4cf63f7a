"""The gain tuner in mission mode: the CI-sized mission tune file (the teleoperated
mission over the surrogate operators, K_1 of (26) among the tuned gains) runs end to end
through the CLI. Its own file, so that its programs (the operator source's) compile on
the other pytest worker than the reference-mode tune files'."""

from pathlib import Path

from cooptele.cli import main
from cooptele.tune import load_tune
from helpers import check_tune_outputs

TUNE = Path(__file__).resolve().parents[1] / "configs" / "tune"


def test_mission_ci_runs_end_to_end(tmp_path):
    out = tmp_path / "mission"
    assert main(["tune", str(TUNE / "mission_ci.yaml"), "--out", str(out)]) == 0
    _, v, _ = check_tune_outputs(out, load_tune(TUNE / "mission_ci.yaml"))
    assert "min_clearance_m" in v and "completed" in v
