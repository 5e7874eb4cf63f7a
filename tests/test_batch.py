"""Batch engine: resumable after a real kill, deterministic over chunk size and
device count, bad sweep input refused before compute, shipped sweeps run."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from cooptele import programs
from cooptele.batch import load_sweep, run
from cooptele.batch.engine import plant_key
from cooptele.batch.store import chunk_path
from cooptele.config import ConfigError

from helpers import fly

ROOT = Path(__file__).resolve().parents[1]
CI_SWEEP = ROOT / "configs/sweeps/offsets_ci.yaml"


def _cli(args, devices=1, **kw):
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               XLA_FLAGS=f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={devices}")
    return subprocess.Popen([sys.executable, "-m", "cooptele.cli", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _results(out: Path) -> pd.DataFrame:
    return pd.read_parquet(out / "results.parquet")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run, in process."""
    out = tmp_path_factory.mktemp("ref") / "ref"
    return run(load_sweep(CI_SWEEP), out)  # chunks of 4 (two lanes-wide vmaps), as every run below


def test_results_have_one_row_per_sample_with_parameters_and_flags(reference):
    res = reference
    assert list(res["sample"]) == list(range(12))
    for col in ("offset0_t_m", "offset2_z_m", "max_position_error_m", "violation_fraction.peel", "failed",
                "diverged", "allocation_not_converged"):
        assert col in res
    off = res[[c for c in res.columns if c.startswith("offset")]].to_numpy().reshape(12, 3, 2)
    assert np.all(np.linalg.norm(off, axis=-1) <= 0.1 * 0.30 + 1e-12)
    assert np.all(np.linalg.norm(off, axis=-1) > 0)


def test_chunk_size_does_not_change_results(reference, tmp_path, monkeypatch):
    assert programs.folder() is not None  # the tests' cache (tests/conftest.py) keeps programs
    traced = []
    monkeypatch.setattr(programs, "_export", lambda *a: traced.append(a))  # a trace would come here
    res = run(load_sweep(CI_SWEEP, chunk=3), tmp_path / "c3")  # 4 chunks, each padded to the 4 of the reference
    pd.testing.assert_frame_equal(res, reference, check_exact=True)
    assert not traced, "the reference run's lowering was not read back from the program store"


DEVICE_RTOL = 1e-12  # see docs/performance.md: XLA:CPU compiles the per-device program
# differently when the host is split into several devices (last-ulp differences)


@pytest.mark.slow
def test_forced_device_counts_give_the_same_results(reference, tmp_path):
    procs = {k: _cli(["sweep", str(CI_SWEEP), "--out", str(tmp_path / f"d{k}")], devices=k) for k in (1, 2, 4)}
    got = {}
    for k, p in procs.items():
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err
        got[k] = _results(tmp_path / f"d{k}")
    # one device in another process: bitwise the in-process run
    pd.testing.assert_frame_equal(got[1], reference, check_exact=True)
    for k in (2, 4):
        # same rows, same flags and integer counts exactly; floats to the last few ulps
        pd.testing.assert_frame_equal(got[k], reference, check_exact=False, rtol=DEVICE_RTOL, atol=0.0)
        ints = [c for c in reference.columns if reference[c].dtype.kind in "biu"]
        pd.testing.assert_frame_equal(got[k][ints], reference[ints], check_exact=True)


# The sweep CLI in a child process that SIGKILLs itself the moment its second results
# chunk is on disk: a real kill, mid-run, at a point that does not depend on how fast
# the machine is (polling for a chunk from outside raced a fast CI runner to the end).
_KILLED_AFTER_TWO_CHUNKS = """
import os, signal, sys
from cooptele.batch import store
from cooptele.cli import app
_write, _n = store.write_chunk, [0]
def write_chunk(out, index, frame, kind="chunks"):
    _write(out, index, frame, kind)
    if kind == "chunks":
        _n[0] += 1
        if _n[0] == 2:
            os.kill(os.getpid(), signal.SIGKILL)
store.write_chunk = write_chunk
sys.exit(app(sys.argv[1:]))
"""


def test_resume_after_kill_equals_uninterrupted_run(reference, tmp_path):
    out = tmp_path / "killed"
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               XLA_FLAGS=f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=1")
    p = subprocess.run([sys.executable, "-c", _KILLED_AFTER_TWO_CHUNKS, "sweep", str(CI_SWEEP), "--out", str(out)],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == -signal.SIGKILL, p.stderr
    assert not (out / "results.parquet").exists()
    done = sorted((out / "chunks").glob("chunk_*.parquet"))
    assert [d.name for d in done] == [chunk_path(out, i).name for i in (0, 1)]
    # a corrupt chunk left behind is detected and redone (the resume in process: one import less)
    chunk_path(out, 2).write_bytes(b"not parquet")
    notes = []
    pd.testing.assert_frame_equal(run(load_sweep(CI_SWEEP), out, log=notes.append), reference, check_exact=True)
    assert notes == ["chunks/chunk_000002.parquet: unreadable (ArrowInvalid); recomputed"], notes
    pd.testing.assert_frame_equal(_results(out), reference, check_exact=True)


def _write(tmp_path, body: dict) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"base": str(ROOT / "configs/paper.yaml"), "samples": 4, **body}))
    return path


def test_a_sweep_flies_its_configs_offsets_unless_it_draws_them(tmp_path):
    """Without random.contacts.offsets every sample has its point's contacts.offsets
    (nominal when a point has none); with it, a draw."""
    import jax

    from cooptele.batch.engine import Engine

    given = [[0.01, 0.0], [0.0, -0.01], [-0.005, 0.005]]
    body = {"grid": {"contacts.offsets": [None, given]}, "overrides": {"flight.duration": 0.1}}
    e = Engine(load_sweep(_write(tmp_path, body)), jax.local_devices()[:1])
    for point, want in enumerate((np.zeros((3, 2)), given)):
        np.testing.assert_array_equal(np.asarray(e._inputs(point, 1)[1].offsets), want)
    e = Engine(load_sweep(_write(tmp_path, {**body, "random": {"contacts.offsets": {"disc": 0.1}}})),
               jax.local_devices()[:1])
    for point in (0, 1):
        off = np.asarray(e._inputs(point, 1)[1].offsets)
        assert np.all(off != np.asarray(given)) and np.all(np.linalg.norm(off, axis=1) <= 0.03)


def test_cases_are_listed_points_crossed_with_the_grid(tmp_path):
    """Each case sets its keys together (a mapping merges into its section); the grid's
    axes cross the cases; every axis is a column of the points."""
    cases = [{"gains.kd": [3.0] * 6, "operator": {"cruise_speed": {"mean": 0.4}}},
             {"operator": {"cruise_speed": {"mean": 0.7}}, "gains.kd": [5.0] * 6}]  # keys in any order
    sw = load_sweep(_write(tmp_path, {"cases": cases, "grid": {"gains.epsilon": [0.5, 2.0]}}))
    assert sw.axes == ["gains.kd", "operator", "gains.epsilon"] and sw.n_points == 4
    got = [(c.gains.kd[0], c.operator.cruise_speed.mean, c.gains.epsilon) for c in sw.configs]
    assert got == [(3.0, 0.4, 0.5), (3.0, 0.4, 2.0), (5.0, 0.7, 0.5), (5.0, 0.7, 2.0)]
    base = load_sweep(_write(tmp_path, {})).configs[0]
    assert sw.configs[0].operator.cruise_speed.std == base.operator.cruise_speed.std  # merged, not replaced


@pytest.mark.parametrize(
    "body, message",
    [
        ({"grid": {"gains.epsilon": []}}, "grid.gains.epsilon: empty axis"),
        ({"grid": {"gains.epsilonn": [1.0]}}, "grid.gains.epsilonn: unknown parameter path"),
        ({"random": {"vehicles.masss": {"uniform": [1, 2]}}}, "random.vehicles.masss: unknown parameter path"),
        ({"samples": 0}, "samples: Input should be greater than 0"),
        ({"samples": -5}, "samples: Input should be greater than 0"),
        ({"random": {"gains.epsilon": {"uniform": [2.0, 1.0]}}}, "random.gains.epsilon.uniform: need finite low < high"),
        ({"random": {"gains.epsilon": {"normal": [1.0, -1.0]}}}, "random.gains.epsilon.normal: std must be > 0"),
        ({"random": {"gains.epsilon": {"beta": [1, 2]}}}, "random.gains.epsilon: expected one of"),
        ({"grid": {"gains.epsilon": [-1.0]}}, "grid {'gains.epsilon': -1.0}: gains.epsilon: Input should be greater than or equal to 0"),
        ({"grid": {"vehicles.count": [3, 4]}, "overrides": {"contacts.offsets": None}},  # paper.yaml's are for 3
         "grid: an axis changes a static size"),
        ({"timeseries": {"fields": ["pos_error"]}}, "timeseries.fields: unknown field 'pos_error'; known: t, p,"),
        ({"timeseries": {"every": 0}}, "timeseries.every: Input should be greater than 0"),
        ({"time_limit": 5.0}, "time_limit: only for mode: mission"),
        ({"mode": "mission", "timeseries": {"every": 5}}, "timeseries: not available in mode: mission"),
        ({"mode": "teleop"}, "mode: Input should be 'reference' or 'mission'"),
        ({"grid": {"gains.epsilon": [{"a": 1}]}}, "grid.gains.epsilon: a mapping value needs a config section"),
        ({"cases": [{"gains.epsilon": 1.0}, {"gains.kp": [1] * 6}]}, "cases: every case must set the same keys"),
        ({"cases": [{"gains.epsilon": 1.0}], "grid": {"gains.epsilon": [2.0]}}, "cases: gains.epsilon is also a grid"),
        ({"cases": [{"gains.epsilonn": 1.0}]}, "cases.gains.epsilonn: unknown parameter path"),
        ({"cases": [{}]}, "cases: a case must set at least one key"),
    ],
)
def test_bad_sweep_input_refused_with_one_clear_line(tmp_path, body, message):
    with pytest.raises(ConfigError) as e:
        load_sweep(_write(tmp_path, body))
    assert message in str(e.value), str(e.value)


def test_output_folder_of_a_different_sweep_is_refused(reference, tmp_path):
    out = tmp_path / "o"
    run(load_sweep(CI_SWEEP), out)
    other = _write(tmp_path, {"overrides": {"flight.duration": 1.0}, "chunk": 4, "lanes": 2})
    with pytest.raises(ConfigError, match=r"this folder holds a different sweep"):
        run(load_sweep(other), out)
    p = _cli(["sweep", str(other), "--out", str(out)])
    _, err = p.communicate(timeout=300)
    assert p.returncode == 2 and "holds a different sweep" in err and "Traceback" not in err


def _grid_sweep_checks(sw, res, tmp_path, name, points):
    assert sw.n_points == points
    summ = pd.read_csv(tmp_path / name / "summary.csv")
    assert len(summ) == points and len(res) == points * sw.spec.samples
    assert {"failure_rate", "max_position_error_m.mean", "max_position_error_m.q95"} <= set(summ.columns)
    # common random numbers: draw j has the same offsets at every grid point
    off = res.groupby("draw")["offset0_t_m"].nunique()
    assert (off == 1).all()
    assert (tmp_path / name / "versions.json").exists()


def test_shipped_kp_kd_grid_runs_with_summary_per_point_and_a_timeseries(tmp_path):
    sw = load_sweep(ROOT / "configs/sweeps/kp_kd_ci.yaml")
    res = run(sw, tmp_path / "kp_kd_ci")
    _grid_sweep_checks(sw, res, tmp_path, "kp_kd_ci", 4)
    ts = pd.read_parquet(tmp_path / "kp_kd_ci" / "timeseries.parquet")
    assert len(ts) == len(res) * 4 and list(ts[ts["sample"] == 0]["step"]) == [0, 25, 50, 75]
    # the kept position error at step 0 is the start's (zero error), later the flight's
    assert np.allclose(ts[ts["step"] == 0]["pos_err"], 0.0, atol=1e-6) and (ts["pos_err"] <= res["max_position_error_m"].max()).all()


@pytest.mark.slow
def test_shipped_epsilon_grid_with_timeseries_equal_to_the_flight_log_downsampled(tmp_path):
    """epsilon_ci keeps p, pos_err, att_err, f_alloc every 10 control steps: the rows equal
    a separately flown sample's StepLog at steps 0, 10, 20, ...; the metrics those of fly."""
    from cooptele.sim import build

    sw = load_sweep(ROOT / "configs/sweeps/epsilon_ci.yaml")
    res = run(sw, tmp_path / "epsilon_ci")
    _grid_sweep_checks(sw, res, tmp_path, "epsilon_ci", 6)  # the shipped epsilon sweep, CI-sized
    ts = pd.read_parquet(tmp_path / "epsilon_ci" / "timeseries.parquet")
    every, K = sw.spec.timeseries.every, build.control_steps(sw.base)
    assert len(ts) == len(res) * (K // every)
    assert {"sample", "step", "t_s", "p[0]", "p[2]", "pos_err", "f_alloc[2,2]"} <= set(ts.columns)
    g = int(res["sample"].iloc[-1])  # the last grid point's last draw
    row = res[res["sample"] == g].iloc[0]
    s = build.setup(sw.configs[g // sw.spec.samples])
    off = np.array([[row[f"offset{i}_t_m"], row[f"offset{i}_z_m"]] for i in range(3)])
    m, log = fly(s, s.sample(off, key=plant_key(sw.spec.seed, g % sw.spec.samples)))
    mine = ts[ts["sample"] == g]
    np.testing.assert_array_equal(mine["step"].to_numpy(), np.arange(0, K, every))
    np.testing.assert_allclose(mine["pos_err"].to_numpy(), np.asarray(log.pos_err)[::every], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(mine[["p[0]", "p[1]", "p[2]"]].to_numpy(), np.asarray(log.p)[::every], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(mine["f_alloc[2,2]"].to_numpy(), np.asarray(log.f_alloc)[::every, 2, 2], rtol=1e-9)
    assert row["max_position_error_m"] == pytest.approx(float(m.max_position_error_m), rel=1e-9)


def test_mission_sweep_flies_the_operator_population_with_feedback_on_and_off(tmp_path):
    """mode: mission on the engine: per draw one subject and one set of offsets at every grid
    point (feedback on / off: the study's arms, the centring spring in both); rows flag the outcome."""
    sw = load_sweep(ROOT / "configs/sweeps/mission_feedback_ci.yaml")
    res = run(sw, tmp_path / "m")
    assert len(res) == 4 and sw.n_points == 2
    for col in ("outcome", "completed", "collided", "t_f_s", "min_clearance_m", "flight.tracking_performance_m",
                "flight.violation_fraction.cone", "collision_point_m_x", "operator.route", "operator.delay_s"):
        assert col in res, col
    on, off = res[res["point"] == 0].set_index("draw"), res[res["point"] == 1].set_index("draw")
    for col in ("operator.route", "operator.delay_s", "offset0_t_m", "offset2_z_m"):
        assert (on[col] == off[col]).all(), col  # common random numbers
    assert (on["operator.delay_s"].nunique() == 2) and np.all(on["operator.delay_s"] > 0.1)
    assert np.all(on["mean_feedback_force_N"] > 0.1) and np.all(off["mean_feedback_force_N"] > 0.1)  # the spring
    assert np.any(on["mean_feedback_force_N"] != off["mean_feedback_force_N"])  # and the tracking force
    assert set(res["outcome"]) == {"TIMED_OUT"} and res["failed"].all()  # 0.5 s: nobody is there yet
    summ = pd.read_csv(tmp_path / "m" / "summary.csv")
    assert {"completed_rate", "collided_rate", "timed_out_rate", "t_f_s.mean"} <= set(summ.columns)
    assert list(summ["timed_out_rate"]) == [1.0, 1.0]
    mem = json.loads((tmp_path / "m" / "memory.json").read_text())
    assert mem["xla_bytes_per_device_call"] > 0 and mem["lanes"] == 2
    tm = json.loads((tmp_path / "m" / "timing.json").read_text())  # where the time went
    assert tm["samples"] == 4 and tm["compile_s"] > 0 and tm["run_s"] > 0
    assert set(tm) >= {"setup_s", "lower_s", "fetch_s", "write_s"}


def test_study_cli_tiny_and_resumable(tmp_path):
    """2 subjects (both arms: 4 missions) in chunks of 2 on the batch engine, the shapes of
    mission_feedback_ci (one compiled program); a lost chunk is recomputed alone and the
    tables are unchanged; another study in the same folder is refused with one line."""
    from cooptele.cli import app

    out = tmp_path / "study"
    args = ["study", str(ROOT / "configs/mission.yaml"), "--subjects", "2", "--chunk", "2", "--lanes", "2",
            "--time-limit", "0.5", "--set", "allocation.solver=closed_form", "--out", str(out)]  # fmt: skip
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    table = json.loads((out / "table.json").read_text())
    assert table["ours"]["on"]["subjects"] == 2 and table["ours"]["off"]["subjects"] == 2
    assert table["paper"]["on"]["t_f"] == [26.88, 5.21]
    rows = (out / "subjects.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 4
    assert "Table I" in (out / "table.md").read_text()
    subj = {r.split(",")[0] for r in rows[1:]}
    assert subj == {"0", "1"}
    # both arms of a subject: the same operator (the draw index is the subject)
    res_df = pd.read_parquet(out / "results.parquet")
    on, off = res_df[res_df["point"] == 0].set_index("draw"), res_df[res_df["point"] == 1].set_index("draw")
    assert (on["operator.delay_s"] == off["operator.delay_s"]).all()
    # feedback off: the information forces off, the device's centring spring still felt
    assert (on["mean_feedback_force_N"] > 0).all() and (off["mean_feedback_force_N"] > 0).all()
    # resume: chunk 1 lost, chunk 0 kept (its file is not rewritten)
    (out / "chunks" / "chunk_000001.parquet").unlink()
    mtime0 = (out / "chunks" / "chunk_000000.parquet").stat().st_mtime_ns
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert (out / "chunks" / "chunk_000000.parquet").stat().st_mtime_ns == mtime0
    assert (out / "subjects.csv").read_text().strip().splitlines() == rows
    # another study in the same folder is refused with one line
    res = CliRunner().invoke(app, [*args[:-2], "--seed", "5", "--out", str(out)])
    assert res.exit_code == 2 and "holds a different sweep" in res.output


def test_lanes_too_wide_for_the_device_refused_before_compute(tmp_path, monkeypatch):
    """The compiled lanes-wide program's working set (XLA memory analysis) against the device."""
    from cooptele.batch import engine

    monkeypatch.setattr(engine, "device_memory", lambda device: 10**4)  # a 10 kB device (the CI flight needs ~0.1 MB)
    with pytest.raises(ConfigError) as e:
        run(load_sweep(CI_SWEEP), tmp_path / "small")
    msg = str(e.value)
    assert msg.startswith("lanes: 2 samples per vmap need") and "use lanes <= " in msg and "\n" not in msg
    assert not list((tmp_path / "small").glob("chunks/chunk_*.parquet"))  # nothing computed, nothing written


def test_shipped_full_size_sweeps_validate():
    assert load_sweep(ROOT / "configs/sweeps/mission_feedback.yaml").total == 2 * 1000
    for name, total in (("offsets_mc", 4096), ("epsilon", 6 * 256), ("kp_kd", 9 * 128), ("mission_100k", 100_000)):
        assert load_sweep(ROOT / f"configs/sweeps/{name}.yaml").total == total


@pytest.mark.slow
def test_two_local_processes_through_jax_distributed(reference, tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "mh"
    procs = [_cli(["sweep", str(CI_SWEEP), "--out", str(out), "--coordinator", f"127.0.0.1:{port}",
                   "--num-processes", "2", "--process-id", str(i)]) for i in (0, 1)]
    for p in procs:
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err[-3000:]
    assert len(list((out / "chunks").glob("chunk_*.parquet"))) == 3  # chunks 0, 2 on process 0, chunk 1 on process 1
    pd.testing.assert_frame_equal(_results(out), reference, check_exact=True)
