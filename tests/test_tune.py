"""The gain tuner: the reference-mode CI tune files run end to end through the CLI, the training
objective's gradient against central finite differences (float64), a stopped run resumes
bitwise, bad tune files are refused in one line before any compile.

The reference-mode CI files (paper_offsets_ci, stressed_ci) share one set of compiled
programs (the same shapes; everything else is an argument of the compiled calls): the
first run compiles them, the rest of the file loads them from the persistent cache.
"""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from cooptele.cli import main
from cooptele.tune import load_tune, run
from cooptele.tune.rollout import Problem
from helpers import check_tune_outputs

ROOT = Path(__file__).resolve().parents[1]
TUNE = ROOT / "configs" / "tune"
PAPER_CI = TUNE / "paper_offsets_ci.yaml"
REL = 1e-3
VOLATILE = ("wall_s",)  # wall-clock: differs between any two runs (the CI file fixes the gradient's cost)


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune") / "paper"
    assert main(["tune", str(PAPER_CI), "--out", str(out)]) == 0
    return out


def test_paper_ci_runs_end_to_end_and_its_tuned_yaml_flies_as_validated(paper_run, tmp_path):
    tune = load_tune(PAPER_CI)
    _, v, cfg = check_tune_outputs(paper_run, tune)
    report = yaml.safe_load((paper_run / "report.json").read_text())
    np.testing.assert_allclose(cfg.gains.kp, report["tuned"]["gains.kp"], rtol=0, atol=0)
    assert cfg.gains.epsilon == report["tuned"]["gains.epsilon"]
    assert report["tuned"] != report["initial"]
    # the budget at the file's rate (a gradient = 3 forward windows), the measured one beside it:
    # each step flies its window's start (w windows) and takes one gradient
    hist = pd.read_parquet(paper_run / "history.parquet")
    assert report["cost"]["gradient_in_forwards"] == 3.0 and report["cost"]["measured_in_forwards"] > 0
    np.testing.assert_array_equal(hist["evals"], np.cumsum(hist["window"] + 3.0))
    assert report["evals"] == hist["evals"].iloc[-1]
    assert "a gradient counted as 3.00 forward windows, measured at" in (paper_run / "report.md").read_text()
    for m in ("random_search", "cma_es"):
        assert 0 < report["baseline"][m]["evals"] <= report["evals"] + 1e-9  # the gradient run's budget
    # the tuned YAML as a scenario, flown with its own gains: the "tuned" validation rows, bitwise
    spec = yaml.safe_load(PAPER_CI.read_text())
    spec["base"] = str(paper_run / "tuned.yaml")
    spec["overrides"] = {}
    path = tmp_path / "again.yaml"
    path.write_text(yaml.safe_dump(spec))
    again = Problem(load_tune(path))
    n = tune.spec.validation.samples
    draws = again.draws(tune.spec.validation.seed, np.arange(n), tune.offsets["validation"])
    metrics, _ = again.fly_validation(again.space.theta0(), draws, n)
    tuned = v[v["label"] == "tuned"].sort_values("sample")
    np.testing.assert_array_equal(np.asarray(metrics.tracking_performance_m), tuned["tracking_performance_m"])


def test_stressed_ci_runs_end_to_end(tmp_path):
    out = tmp_path / "stressed"
    assert main(["tune", str(TUNE / "stressed_ci.yaml"), "--out", str(out)]) == 0
    _, v, cfg = check_tune_outputs(out, load_tune(TUNE / "stressed_ci.yaml"))
    assert cfg.vehicles.cone_half_angle_deg == 10.0
    assert v["violation_steps"].max() > 0  # the constraints are active: the stressed case's point


def test_training_objective_gradient_matches_central_differences(paper_run):
    """Every tuned coordinate (12 K_P/K_D entries and epsilon, log units) of window 1 (after
    window 0 flown without gradient), in float64."""
    tune = load_tune(PAPER_CI)
    p = Problem(tune)
    theta = p.space.theta0() + 0.1 * np.sin(np.arange(p.space.dim))  # off the scenario's gains
    n = tune.spec.train.samples
    draws = p.shard(p.draws(tune.spec.train.seed, np.arange(n), tune.offsets["train"]), n)  # as run() does
    ep, carry = p.start(theta, draws)
    carry = p.reach(theta, ep, carry, 1)
    (value, _), grad = p.grad(theta, ep, carry, 1)
    grad = np.asarray(grad)
    assert np.isclose(float(value), float(p.forward(theta, ep, carry, 1)[0]), rtol=1e-12)
    fd = np.zeros_like(grad)
    for i in range(p.space.dim):
        e = np.zeros_like(theta)
        e[i] = 1e-5
        fd[i] = (float(p.forward(theta + e, ep, carry, 1)[0]) - float(p.forward(theta - e, ep, carry, 1)[0])) / 2e-5
    scale = np.abs(fd) + 1e-3 * np.abs(fd).max()
    rel = np.abs(grad - fd) / scale
    assert rel.max() < REL, dict(grad=grad, fd=fd, rel=rel)
    assert abs(fd[-1]) > 0  # epsilon acts on the window


def test_a_stopped_run_resumes_bitwise(paper_run, tmp_path):
    tune = load_tune(PAPER_CI)
    out = tmp_path / "stopped"
    assert run(tune, out, stop_after=1) is None  # as a kill after the first step's checkpoint
    assert not (out / "tuned.yaml").exists()
    assert len(pd.read_parquet(out / "history.parquet")) == 1
    run(tune, out)
    a, b = pd.read_parquet(out / "history.parquet"), pd.read_parquet(paper_run / "history.parquet")
    keep = [c for c in a.columns if c not in VOLATILE]
    pd.testing.assert_frame_equal(a[keep], b[keep], check_exact=True)
    va, vb = (pd.read_parquet(o / "validation.parquet") for o in (out, paper_run))
    pick = lambda f, lab: f[f["label"] == lab].sort_values("sample").reset_index(drop=True)
    for lab in ("initial", "tuned"):
        pd.testing.assert_frame_equal(pick(va, lab), pick(vb, lab), check_exact=True)
    assert (out / "tuned.yaml").read_text() == (paper_run / "tuned.yaml").read_text()


def _tune_file(tmp, **changes):
    raw = yaml.safe_load(PAPER_CI.read_text())
    raw["base"] = str(ROOT / "configs" / "paper.yaml")
    for key, value in changes.items():
        node = raw
        *parents, leaf = key.split("__")
        for part in parents:
            node = node.setdefault(part, {})
        if value is None:
            node.pop(leaf, None)
        else:
            node[leaf] = value
    path = tmp / "t.yaml"
    path.write_text(yaml.safe_dump(raw))
    return str(path)


BAD = {
    "untraced path": ({"parameters": {"vehicles.mass": {"bounds": [0.1, 2.0]}}},
                      "parameters.vehicles.mass: not a traced gain"),
    "unknown term": ({"objective__terms": {"trackin": 1.0}}, "objective.terms.trackin: unknown term"),
    "value outside bounds": ({"parameters": {"gains.kp": {"bounds": [10.0, 20.0]}}},
                             "parameters.gains.kp.bounds: the scenario's value"),
    "log of a non-positive bound": ({"parameters": {"gains.epsilon": {"bounds": [0.0, 2.0]}}},
                                    "parameters.gains.epsilon.bounds: transform log needs bounds > 0"),
    "window off the control grid": ({"horizon__window": 0.305}, "horizon.window: 0.305 s is not a whole number"),
    "mission term in reference mode": ({"objective__terms": {"tracking": 1.0, "clearance": 1.0}},
                                       "objective.terms.clearance: a mission term"),
    "unknown aggregate": ({"objective__aggregate": {"kind": "median"}}, "objective.aggregate.kind: unknown aggregate"),
    "missing optimizer steps": ({"optimizer__steps": None}, "optimizer.steps: Field required"),
    "bad override": ({"overrides": {"vehicles.mass": -1.0}}, "overrides: vehicles.mass"),
    "non-positive gradient cost": ({"baseline__gradient_cost": 0.0}, "baseline.gradient_cost: Input should be greater than 0"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_tune_file_gets_one_line_and_exit_2(name, tmp_path, capsys):
    changes, expect = BAD[name]
    out = tmp_path / "out"
    code = main(["tune", _tune_file(tmp_path, **changes), "--out", str(out)])
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if x.strip()]
    assert code == 2 and len(lines) == 1, err
    assert expect in lines[0], lines[0]
    assert not out.exists()


def test_a_validation_set_is_the_sweep_of_its_seed(tmp_path):
    """Validation and training draws are the batch engine's: offsets and plant keys of draw j
    equal a sweep's with the same seed and offset disc (no compile: the draws only)."""
    import jax

    from cooptele.batch import load_sweep
    from cooptele.batch.engine import Engine

    tune = load_tune(PAPER_CI)
    p = Problem(tune)
    sweep = tmp_path / "s.yaml"
    sweep.write_text(yaml.safe_dump({"base": str(ROOT / "configs" / "paper.yaml"), "samples": 4, "seed": 1,
                                     "overrides": {**tune.spec.overrides},
                                     "random": {"contacts.offsets": {"disc": tune.offsets["validation"]}}}))
    e = Engine(load_sweep(sweep), jax.local_devices()[:1])
    d = p.draws(1, np.arange(4), tune.offsets["validation"])
    for j in range(4):
        _, sample, _ = e._inputs(0, j)
        np.testing.assert_array_equal(np.asarray(sample.offsets), np.asarray(d.sample.offsets[j]))
        np.testing.assert_array_equal(np.asarray(sample.key), np.asarray(d.sample.key[j]))
