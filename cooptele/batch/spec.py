"""Sweep files (``configs/sweeps/*.yaml``): a base scenario, grid axes, random
axes, a sample count and a seed. Validated before any compute; one line per
mistake naming the key and the rule.

```yaml
base: ../paper.yaml            # scenario, relative to this file
overrides: {flight.duration: 32.0}
samples: 4096                  # Monte Carlo samples per grid point
seed: 0
grid:                          # cartesian product of these axes
  gains.epsilon: [0.1, 1.0, 10.0]          # any config key: values replace it
  gains.kp: {scale: [0.5, 1.0, 2.0]}       # or scale a number / vector
cases:                         # optional: points listed one by one (several keys set together),
  - {gains.kd: [6, 6, 6, 10, 10, 10], operator: {cruise_speed: {mean: 0.5}}}   # crossed with the grid
  - {gains.kd: [3, 3, 3, 10, 10, 10], operator: {cruise_speed: {mean: 0.7}}}
mode: reference                # or mission: the teleoperated mission, one surrogate operator per
                               # sample from the scenario's population (time_limit: s)
random:                        # drawn per sample, deterministically from (seed, sample index)
  contacts.offsets: {disc: 0.10}           # uniform in a disc of 10 % of the object size
  gains.epsilon: {uniform: [0.1, 2.0]}     # traced gains only: uniform / normal / lognormal
timeseries:                    # optional: keep these StepLog fields every 10 control steps (0.1 s)
  every: 10
  fields: [p, pos_err, att_err]
```
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import (
    Discriminator,
    Field,
    Tag,
    ValidationError,
    field_validator,
    model_validator,
)

from cooptele.config.load import (
    ConfigError,
    format_errors,
    read_base,
    read_scenario,
    validate,
)
from cooptele.config.schema import ScenarioConfig
from cooptele.config.strict import Strict as _Strict
from cooptele.config.strict import read_yaml
from cooptele.sim.episode import SERIES_FIELDS

# Random axes act on traced leaves of FlightParams, per sample (no rebuild).
RANDOM_GAIN_PATHS = {"gains.epsilon": ("gains", "epsilon"), "gains.kp": ("gains", "kp"),
                     "gains.kd": ("gains", "kd"), "gains.k_r": ("gains", "k_r"),
                     "gains.k_omega": ("gains", "k_omega")}




class Scale(_Strict):
    scale: tuple[float, ...] = Field(min_length=1)


class Disc(_Strict):
    disc: float = Field(ge=0.0, le=0.5, description="radius as a fraction of the object size")


class Uniform(_Strict):
    uniform: tuple[float, float]

    @model_validator(mode="after")
    def _bounds(self):
        lo, hi = self.uniform
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"uniform: need finite low < high, got [{lo}, {hi}]")
        return self


class Normal(_Strict):
    normal: tuple[float, float] = Field(description="(mean, std)")
    clip: tuple[float, float] | None = None

    @model_validator(mode="after")
    def _bounds(self):
        if not self.normal[1] > 0:
            raise ValueError(f"normal: std must be > 0, got {self.normal[1]}")
        if self.clip is not None and not self.clip[0] < self.clip[1]:
            raise ValueError(f"clip: need low < high, got {list(self.clip)}")
        return self


class LogNormal(_Strict):
    lognormal: tuple[float, float] = Field(description="(median, sigma of log)")

    @model_validator(mode="after")
    def _bounds(self):
        if not (self.lognormal[0] > 0 and self.lognormal[1] > 0):
            raise ValueError(f"lognormal: median and sigma must be > 0, got {list(self.lognormal)}")
        return self


def _kind(v):
    for cls, tag in ((Disc, "disc"), (Uniform, "uniform"), (Normal, "normal"), (LogNormal, "lognormal")):
        if isinstance(v, cls):
            return tag
    if isinstance(v, dict) and len(v) >= 1:
        for k in ("disc", "uniform", "normal", "lognormal"):
            if k in v:
                return k
    return None


Distribution = Annotated[
    Union[Annotated[Disc, Tag("disc")], Annotated[Uniform, Tag("uniform")],
          Annotated[Normal, Tag("normal")], Annotated[LogNormal, Tag("lognormal")]],
    Discriminator(_kind, custom_error_type="distribution",
                  custom_error_message="expected one of {disc: F}, {uniform: [lo, hi]}, "
                                       "{normal: [mean, std]}, {lognormal: [median, sigma]}"),
]


class TimeSeries(_Strict):
    every: int = Field(10, gt=0, le=100_000, description="keep one control step in this many (10 ms each)")
    fields: tuple[str, ...] = Field(("p", "pos_err", "att_err"), min_length=1)

    @field_validator("fields")
    @classmethod
    def _known_fields(cls, fields):
        for f in fields:
            if f not in SERIES_FIELDS:
                raise ValueError(f"unknown field {f!r}; known: {', '.join(SERIES_FIELDS)}")
        return fields


class SweepSpec(_Strict):
    base: str = Field(description="scenario YAML, relative to the sweep file")
    overrides: dict[str, Any] = {}
    samples: int = Field(gt=0, le=10_000_000, description="samples per grid point")
    seed: int = Field(0, ge=0)
    grid: dict[str, list[Any] | Scale] = {}
    cases: list[dict[str, Any]] = Field([], description="grid points listed one by one, each a mapping of "
                                        "config path to value (as a grid axis value), crossed with the grid")
    random: dict[str, Distribution] = {}
    chunk: int = Field(1024, gt=0, le=1_048_576, description="samples per stored chunk and device call")
    lanes: int = Field(64, gt=0, le=1_048_576, description="compiled vmap width: results are bitwise "
                       "identical for any chunk size and device count at a fixed lanes")
    name: str = "sweep"
    timeseries: TimeSeries | None = Field(None, description="optional downsampled time series per sample")
    mode: Literal["reference", "mission"] = Field(
        "reference", description="reference: the scripted object reference (sim/loop.py); mission: the "
        "teleoperated mission of Sec. IV (sim/mission.py), one surrogate operator per sample drawn from "
        "the scenario's operator population")
    time_limit: float | None = Field(None, gt=0, le=3600, description="s, mission mode: time limit "
                                     "(default flight.duration)")

    @model_validator(mode="after")
    def _mode_options(self):
        if self.mode != "mission" and self.time_limit is not None:
            raise ValueError("time_limit: only for mode: mission")
        if self.mode == "mission" and self.timeseries is not None:
            raise ValueError("timeseries: not available in mode: mission (use `cooptele mission` for one "
                             "mission's time series)")
        return self

    @field_validator("grid")
    @classmethod
    def _no_empty_axis(cls, grid):
        for k, v in grid.items():
            vals = v.scale if isinstance(v, Scale) else v
            if len(vals) == 0:
                raise ValueError(f"{k}: empty axis (give at least one value)")
        return grid

    @model_validator(mode="after")
    def _same_case_keys(self):
        keys = [set(c) for c in self.cases]
        if any(not k for k in keys):
            raise ValueError("cases: a case must set at least one key")
        other = next((k for k in keys if k != keys[0]), None)
        if other is not None:
            raise ValueError(f"cases: every case must set the same keys, got {sorted(keys[0])} and {sorted(other)}")
        both = [k for k in (self.cases[0] if self.cases else ()) if k in self.grid]
        if both:
            raise ValueError(f"cases: {both[0]} is also a grid axis")
        return self


class Sweep:
    """A validated sweep: the spec, its base config and the grid's configs."""

    def __init__(self, spec: SweepSpec, base_raw: dict, path: Path | None):
        self.spec = spec
        self.path = path
        self.base_raw = base_raw
        self.base = validate(base_raw, spec.overrides)
        self.axes = list(spec.cases[0] if spec.cases else ()) + list(spec.grid)
        self.points = self._grid_points()
        self.configs = [self._point_config(p) for p in self.points]
        statics = {self._statics(c) for c in self.configs}
        if len(statics) > 1:
            raise ConfigError("grid: an axis changes a static size or choice (vehicle count, solver, rates, "
                              "shape, duration); run one sweep per value")
        for key, dist in spec.random.items():
            if key == "contacts.offsets":
                if not isinstance(dist, Disc):
                    raise ConfigError("random.contacts.offsets: use {disc: FRACTION}")
            elif key not in RANDOM_GAIN_PATHS:
                raise ConfigError(f"random.{key}: unknown parameter path; random axes take "
                                  f"contacts.offsets or one of {sorted(RANDOM_GAIN_PATHS)}")
            elif isinstance(dist, Disc):
                raise ConfigError(f"random.{key}: disc is only for contacts.offsets")

    @staticmethod
    def _statics(cfg):
        return (cfg.vehicles.count, cfg.allocation.solver, cfg.rates.physics_dt, cfg.rates.control_every,
                cfg.object.shape, cfg.flight.duration, cfg.precision, len(cfg.environment.boxes))

    def _grid_points(self) -> list[dict[str, Any]]:
        points = [dict(c) for c in self.spec.cases] or [{}]
        for key, axis in self.spec.grid.items():
            vals = [{"scale": s} for s in axis.scale] if isinstance(axis, Scale) else list(axis)
            points = [{**p, key: v} for p in points for v in vals]
        return points

    def _point_config(self, point: dict[str, Any]):
        over = dict(self.spec.overrides)
        raw = json.loads(self.base.model_dump_json())
        for key, v in point.items():
            if isinstance(v, dict) and "scale" in v:
                node = raw
                for part in key.split("."):
                    if not isinstance(node, dict) or part not in node:
                        raise ConfigError(f"grid.{key}: unknown parameter path in the scenario")
                    node = node[part]
                if isinstance(node, (list, tuple)):
                    v = [x * v["scale"] for x in node]
                elif isinstance(node, (int, float)) and not isinstance(node, bool):
                    v = node * v["scale"]
                else:
                    raise ConfigError(f"grid.{key}: scale needs a number or a list of numbers")
            elif isinstance(v, dict):  # a mapping merges into the section it names
                node = raw
                for part in key.split("."):
                    node = node.get(part) if isinstance(node, dict) else None
                if not isinstance(node, dict):
                    raise ConfigError(f"grid.{key}: a mapping value needs a config section at {key}")
                v = _merged(node, v)
            over[key] = v
        try:
            return validate(raw, over)
        except ConfigError as e:
            first = str(e).splitlines()[0]
            known = _known_path(raw, list(point))
            if known is not None:
                raise ConfigError(f"grid.{known}: unknown parameter path in the scenario") from None
            raise ConfigError(f"grid {point}: {first}") from None

    @property
    def n_points(self) -> int:
        return len(self.points)

    @property
    def total(self) -> int:
        return self.n_points * self.spec.samples

    def fingerprint(self) -> str:
        """Hash of everything that determines the results (the chunk size does not)."""
        body = {"spec": json.loads(self.spec.model_dump_json(exclude={"chunk"})),
                "base": json.loads(self.base.model_dump_json())}
        return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()[:16]


def _merged(base: dict, new: dict) -> dict:
    out = dict(base)
    for k, v in new.items():
        out[k] = _merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _known_path(raw: dict, keys: list[str]) -> str | None:
    """The first key whose dotted path does not exist in the scenario, or None."""
    for key in keys:
        node = raw
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                return key
            node = node[part]
    return None


def load_sweep(path: str | Path, chunk: int | None = None, lanes: int | None = None) -> Sweep:
    path = Path(path)
    raw = read_yaml(path, "sweep")
    if "base" not in raw and set(raw) & set(ScenarioConfig.model_fields):
        raise ConfigError(f"{path}: this is a scenario file, not a sweep; fly it with `cooptele fly` or "
                          "`cooptele mission`, or name it as the base: of a sweep")
    if chunk is not None:
        raw["chunk"] = chunk
    if lanes is not None:
        raw["lanes"] = lanes
    try:
        spec = SweepSpec.model_validate(raw)
    except ValidationError as err:
        raise ConfigError(format_errors(err)) from None
    base_raw = read_base(path.parent, spec.base)  # the base itself must be valid
    for key in spec.overrides:
        if _known_path(json.loads(validate(base_raw).model_dump_json()), [key]) is not None:
            raise ConfigError(f"overrides.{key}: unknown parameter path in the scenario")
    for key in spec.grid:
        if _known_path(json.loads(validate(base_raw).model_dump_json()), [key]) is not None:
            raise ConfigError(f"grid.{key}: unknown parameter path in the scenario")
    for key in spec.cases[0] if spec.cases else ():
        if _known_path(json.loads(validate(base_raw).model_dump_json()), [key]) is not None:
            raise ConfigError(f"cases.{key}: unknown parameter path in the scenario")
    return Sweep(spec, base_raw, path)


# The terms of (21): the centring spring (22) is the device's rate-control mechanics, the
# obstacle (24)-(25) and tracking (26) forces are the information the feedback carries.
FEEDBACK_TERMS = ("centring", "obstacle", "tracking")
# The "feedback off" arm of a study, as the paper means it: the information forces off,
# the device's centring spring kept (docs/modeling.md, "The study's arms").
INFORMATION_TERMS = ("obstacle", "tracking")


def feedback_off(terms=INFORMATION_TERMS) -> dict:
    """The feedback override with ``terms`` of (21) switched off (the study's second arm)."""
    bad = [t for t in terms if t not in FEEDBACK_TERMS]
    if bad or not terms:
        raise ConfigError(f"--off {','.join(terms) or '(none)'}: each term must be one of {', '.join(FEEDBACK_TERMS)}"
                          " and at least one given")
    return {t: {"enabled": False} for t in dict.fromkeys(terms)}


def study_sweep(config: str | Path, subjects: int, *, seed: int = 0, chunk: int = 64, lanes: int = 16,
                time_limit: float | None = None, overrides: dict[str, Any] | None = None,
                off=INFORMATION_TERMS) -> Sweep:
    """The with/without-feedback study as a mission sweep: ``subjects`` surrogate operators
    (draws), each at grid point 0 (the scenario's feedback) and point 1 (the terms ``off``
    of (21) switched off: by default the information forces, the centring spring kept),
    contact offsets within the scenario's ``contacts.offset_fraction``."""
    path = Path(config)
    grid_off = feedback_off(tuple(off))
    base_raw = read_scenario(path)
    base = validate(base_raw, overrides)
    body = {"base": str(path.resolve()), "overrides": dict(overrides or {}), "samples": subjects, "seed": seed,
            "chunk": chunk, "lanes": lanes, "name": "study", "mode": "mission", "time_limit": time_limit,
            "grid": {"feedback": [{}, grid_off]},
            "random": {"contacts.offsets": {"disc": base.contacts.offset_fraction}}}
    try:
        spec = SweepSpec.model_validate(body)
    except ValidationError as err:
        raise ConfigError(format_errors(err)) from None
    return Sweep(spec, base_raw, None)


__all__ = ["ConfigError", "FEEDBACK_TERMS", "INFORMATION_TERMS", "Sweep", "SweepSpec", "feedback_off", "load_sweep",
           "study_sweep", "RANDOM_GAIN_PATHS"]
