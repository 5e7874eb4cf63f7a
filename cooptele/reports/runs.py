"""Run folders as the commands write them: which kind of run, its tables and files, and a
sample of a sweep re-flown (recorded) for its figures.

A kind is detected from the folder's files through a registry (:func:`register_kind`),
first match wins: ``tune`` (``tuned.yaml`` and ``history.parquet``), ``study``
(``table.json`` beside a sweep manifest), ``sweep``
(``sweep.json``), ``mission`` (``trajectory.npz`` whose ``metrics.json`` has ``t_f_s``)
and ``fly`` (``trajectory.npz``). Each kind names the notebook that reports it.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd
import yaml

from cooptele.errors import ConfigError


def _run_dir(path: Path) -> dict:
    return {"RUN_DIR": str(path)}


@dataclasses.dataclass(frozen=True)
class RunKind:
    name: str
    detect: Callable[[Path], bool]  # does this folder hold a run of this kind?
    notebook: str  # the notebook of notebooks/ that reports it
    parameters: Callable[[Path], dict] = _run_dir  # the notebook's parameters for a folder


_KINDS: list[RunKind] = []


def register_kind(name: str, detect: Callable[[Path], bool], notebook: str,
                  parameters: Callable[[Path], dict] = _run_dir) -> None:
    """Add a kind of run folder (detected before those registered earlier); ``parameters``
    gives the values of the notebook's parameter cell for a folder (default RUN_DIR)."""
    _KINDS.insert(0, RunKind(name, detect, notebook, parameters))


def kinds() -> list[RunKind]:
    return list(_KINDS)


def _metrics(path: Path) -> dict:
    try:
        return json.loads((path / "metrics.json").read_text())
    except (OSError, json.JSONDecodeError):
        return {}


_FLIGHT = lambda p: {"RUN_DIR": str(p), "STUDY_DIR": ""}  # noqa: E731
register_kind("fly", lambda p: (p / "trajectory.npz").is_file(), "paper_reproduction.ipynb", _FLIGHT)
register_kind("mission", lambda p: (p / "trajectory.npz").is_file() and "t_f_s" in _metrics(p),
              "paper_reproduction.ipynb", _FLIGHT)
register_kind("sweep", lambda p: (p / "sweep.json").is_file() and (p / "results.parquet").is_file(),
              "monte_carlo_report.ipynb")
register_kind("study", lambda p: (p / "table.json").is_file() and (p / "results.parquet").is_file(),
              "paper_reproduction.ipynb", lambda p: {"RUN_DIR": "", "STUDY_DIR": str(p)})
register_kind("tune", lambda p: (p / "tuned.yaml").is_file() and (p / "history.parquet").is_file(),
              "tuning.ipynb")


def run_kind(path) -> RunKind:
    """The kind of the run folder ``path``; a ConfigError (one line) if it holds none."""
    path = Path(path)
    if not path.is_dir():
        raise ConfigError(f"RUN_DIR {path}: no such folder")
    for k in _KINDS:
        if k.detect(path):
            return k
    names = ", ".join(k.name for k in reversed(_KINDS))
    raise ConfigError(f"RUN_DIR {path}: holds no finished run ({names}): no trajectory.npz, "
                      "or no sweep.json with results.parquet")


@dataclasses.dataclass
class Run:
    """One run folder, read. Tables are None where the kind has none.

    Attributes:
      path, kind: the folder and its kind's name.
      config: the resolved scenario (``config.yaml``; a sweep's or study's ``base_config.yaml``).
      metrics: ``metrics.json`` (fly, mission).
      trajectory: ``trajectory.npz`` as a dict of arrays (fly, mission).
      results: ``results.parquet``, one row per sample, with ``contact_offset_max_m`` (m, the
        largest contact offset of the team) added (sweep, study).
      summary: ``summary.csv``, one row per grid point (sweep, study).
      timeseries: ``timeseries.parquet`` when the sweep kept one.
      table: ``table.json`` (study).
      spec: the sweep file as run (``sweep.yaml``).
    """

    path: Path
    kind: str
    config: object = None
    metrics: dict | None = None
    trajectory: dict | None = None
    results: pd.DataFrame | None = None
    summary: pd.DataFrame | None = None
    timeseries: pd.DataFrame | None = None
    table: dict | None = None
    spec: dict | None = None

    @property
    def figures(self) -> list[Path]:
        """The PNG figures in the folder, the paper's Figs. 6-9 first."""
        return sorted(self.path.glob("*.png"), key=lambda p: (not p.name.startswith("fig"), p.name))

    @property
    def metric_columns(self) -> list[str]:
        """The numeric per-sample metrics of ``results`` (not inputs, flags or indices)."""
        if self.results is None:
            return []
        skip = ("sample", "point", "draw", "grid.", "offset", "random.", "operator.", "contact_offset")
        return [c for c in self.results.columns if not c.startswith(skip)
                and pd.api.types.is_float_dtype(self.results[c]) and self.results[c].nunique() > 1]

    @property
    def axes(self) -> list[str]:
        """The sweep's grid axes (columns ``grid.NAME`` of results and summary)."""
        return [] if self.spec is None else list(self.spec.get("grid", {}))


def load_run(path) -> Run:
    """Read a run folder of ``fly``, ``mission``, ``sweep`` or ``study``."""
    from cooptele.config import load_config

    path = Path(path)
    kind = run_kind(path).name
    run = Run(path=path, kind=kind)
    if (path / "trajectory.npz").is_file():
        with np.load(path / "trajectory.npz") as z:
            run.trajectory = {k: z[k] for k in z.files}
        run.metrics = _metrics(path)
        run.config = load_config(path / "config.yaml")
        return run
    run.config = load_config(path / "base_config.yaml")
    run.spec = yaml.safe_load((path / "sweep.yaml").read_text())
    res = pd.read_parquet(path / "results.parquet")
    n = sum(1 for c in res.columns if c.startswith("offset") and c.endswith("_t_m"))
    if n:
        mag = np.hypot(np.stack([res[f"offset{i}_t_m"] for i in range(n)], 1),
                       np.stack([res[f"offset{i}_z_m"] for i in range(n)], 1))
        res["contact_offset_max_m"] = mag.max(1)
    run.results = res
    run.summary = pd.read_csv(path / "summary.csv")
    if (path / "timeseries.parquet").is_file():
        run.timeseries = pd.read_parquet(path / "timeseries.parquet")
    if (path / "table.json").is_file():
        run.table = json.loads((path / "table.json").read_text())
    return run


def sweep_of(run: Run):
    """The Sweep that wrote a sweep or study folder, rebuilt from its files and checked
    against the folder's fingerprint (the same configs, seeds and draws)."""
    from cooptele.batch.spec import Sweep, SweepSpec

    base_raw = yaml.safe_load((run.path / "base_config.yaml").read_text())
    sw = Sweep(SweepSpec.model_validate(run.spec), base_raw, None)
    want = json.loads((run.path / "sweep.json").read_text())["fingerprint"]
    if sw.fingerprint() != want:
        raise ConfigError(f"{run.path}: its sweep.yaml and base_config.yaml do not rebuild the sweep that "
                          f"wrote it (fingerprint {sw.fingerprint()} != {want})")
    return sw


def refly(run: Run, sample: int, out=None) -> Run:
    """Re-fly sample ``sample`` (its ``results`` row) of a sweep or study exactly as the
    sweep flew it, recorded, and write it as ``fly``/``mission`` would (trajectory,
    metrics, config, Figs. 6-9) into ``out`` (default ``RUN_DIR/replay/sample_NNNNNN``);
    returns that folder, read."""
    import jax

    from cooptele.batch.engine import Engine
    from cooptele.reports import mission_figures as mf
    from cooptele.reports.output import write_flight
    from cooptele.sim import metrics as mx
    from cooptele.sim import mission as ms

    if run.results is None:
        raise ConfigError(f"{run.path}: a {run.kind} run has no samples to re-fly")
    sw = sweep_of(run)
    jax.config.update("jax_enable_x64", sw.base.precision == "float64")
    point, j = divmod(int(sample), sw.spec.samples)
    cfg = sw.configs[point]
    engine = Engine(sw, jax.local_devices()[:1])
    metrics, log = jax.device_get(engine.replay(point, j))
    out = Path(out) if out is not None else run.path / "replay" / f"sample_{int(sample):06d}"
    out.mkdir(parents=True, exist_ok=True)
    row = run.results.loc[run.results["sample"] == int(sample)].iloc[0]
    offsets = [[float(row[f"offset{i}_t_m"]), float(row[f"offset{i}_z_m"])] for i in range(cfg.vehicles.count)]
    if sw.spec.mode == "mission":
        arrays = ms.log_arrays(log)
        met = ms.metrics_dict(metrics, cfg)
        feedback = any(b.enabled for b in (cfg.feedback.centring, cfg.feedback.obstacle, cfg.feedback.tracking))
        met["feedback"], met["contact_offsets_m"] = feedback, offsets
        write_flight(out, arrays, cfg, met)
        mf.write_mission(arrays, cfg, out, met, feedback)
    else:
        arrays = {k: np.asarray(v) for k, v in log.__dict__.items()}
        met = mx.to_dict(metrics)
        met["contact_offsets_m"] = offsets
        write_flight(out, arrays, cfg, met)
    (out / "sample.json").write_text(json.dumps({"from": str(run.path), "sample": int(sample), "point": point,
                                                 "draw": j}, indent=2))
    return load_run(out)
