"""Tune files (``configs/tune/*.yaml``): what ``cooptele tune`` adjusts, on which samples,
against which objective, with which optimizer. Validated before any compile; one line
per mistake naming the key and the rule.

```yaml
name: paper_offsets
base: ../paper.yaml                 # scenario, relative to this file
overrides: {}                       # dotted keys, as a sweep's
mode: reference                     # or mission (the teleoperated mission; time_limit: s)
parameters:                         # traced gains by config path (cooptele.tune.space.LEAVES)
  gains.kp: {bounds: [1.0, 100.0], transform: log}
  gains.kd: {bounds: [0.5, 50.0]}   # transform: log by default (positive gains)
  gains.epsilon: {bounds: [0.01, 100.0]}
objective:
  terms: {tracking: 1.0, violation: 0.01, force_rate: 0.001}   # cooptele.tune.objective.TERMS
  aggregate: {kind: cvar, level: 0.8}                           # mean | cvar (level) | worst_k (k)
train: {samples: 64, seed: 0, offsets: 0.10, resample: false}  # resample: false = common random numbers
validation: {samples: 1000, seed: 1, every: 10}
horizon: {window: 2.0, placement: cycle}                        # first | cycle | random
optimizer: {name: adam, learning_rate: 0.05, schedule: cosine, steps: 60, clip_norm: 1.0}
checkpoint_every: 5
baseline: {methods: [random_search, cma_es], population: 8, sigma: 0.3}
```
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, ValidationError, field_validator, model_validator

from cooptele.config.load import ConfigError, format_errors, read_base, set_dotted, validate
from cooptele.config.schema import ScenarioConfig
from cooptele.config.strict import Strict, read_yaml
from cooptele.tune.objective import AGGREGATES, MISSION_TERMS, TERMS
from cooptele.tune.space import LEAVES

Bound = float | list[float]


class ParamSpec(Strict):
    bounds: tuple[Bound, Bound] = Field(description="(low, high), a number or one per element, in the gain's unit")
    transform: Literal["log", "linear"] = Field("log", description="log: the optimizer moves log(x) (positive gains)")


class Aggregate(Strict):
    kind: str = Field("mean", description="mean | cvar | worst_k, over the Monte Carlo samples")
    level: float = Field(0.8, gt=0.0, lt=1.0, description="cvar: the mean of the worst (1 - level) of the samples")
    k: int = Field(4, ge=1, description="worst_k: the mean of the k worst samples")

    @field_validator("kind")
    @classmethod
    def _known(cls, kind):
        if kind not in AGGREGATES:
            raise ValueError(f"unknown aggregate {kind!r}; known: {', '.join(AGGREGATES)}")
        return kind


class ObjectiveSpec(Strict):
    terms: dict[str, float] = Field(min_length=1, description="term name -> weight >= 0")
    aggregate: Aggregate = Aggregate()

    @field_validator("terms")
    @classmethod
    def _known_terms(cls, terms):
        for name, w in terms.items():
            if name not in TERMS:
                raise ValueError(f"{name}: unknown term; known: {', '.join(TERMS)}")
            if not (isinstance(w, (int, float)) and math.isfinite(w) and w >= 0):
                raise ValueError(f"{name}: the weight must be a finite number >= 0, got {w!r}")
        if not any(w > 0 for w in terms.values()):
            raise ValueError("at least one term needs a weight > 0")
        return terms


class SampleSet(Strict):
    samples: int = Field(gt=0, le=1_000_000, description="Monte Carlo samples")
    seed: int = Field(0, ge=0)
    offsets: float | None = Field(None, ge=0.0, le=0.5, description="contact offsets: radius as a fraction of "
                                  "the object size (default the scenario's contacts.offset_fraction)")


class TrainSet(SampleSet):
    resample: bool = Field(False, description="false: the same samples every step (common random numbers); "
                           "true: fresh draws every step")


class ValidationSet(SampleSet):
    every: int = Field(0, ge=0, description="steps between validations (0: only at the start and the end)")
    lanes: int = Field(16, gt=0, le=65536, description="compiled vmap width of the validation flights")


class Horizon(Strict):
    window: float = Field(gt=0, le=600, description="s, the window a gradient flies")
    placement: Literal["first", "cycle", "random"] = Field(
        "cycle", description="first: always from t = 0; cycle: window i of the flight at step i; random: a "
        "seeded draw per step (a window starting at t0 is reached by flying [0, t0) without gradient)")
    span: float | None = Field(None, gt=0, description="s, the part of the flight windows cover (default all)")


class OptimizerSpec(Strict):
    name: Literal["adam", "adamw", "sgd", "rmsprop"] = "adam"
    learning_rate: float = Field(0.05, gt=0, le=10)
    schedule: Literal["constant", "cosine", "exponential"] = "constant"
    decay: float = Field(0.5, gt=0, le=1, description="exponential: the factor over all steps")
    steps: int = Field(gt=0, le=100_000)
    clip_norm: float | None = Field(1.0, gt=0, description="global-norm clipping of the gradient")


class BaselineSpec(Strict):
    methods: tuple[Literal["random_search", "cma_es"], ...] = ("random_search", "cma_es")
    population: int = Field(8, ge=2, le=4096, description="candidates per generation (CMA-ES's popsize)")
    sigma: float = Field(0.3, gt=0, le=5, description="CMA-ES initial step, in the optimizer's (log) units")
    seed: int = Field(0, ge=0)
    gradient_cost: float | None = Field(
        None, gt=0, le=1000,
        description="a gradient's cost in forward windows, the exchange rate of the baselines' budget; "
                    "unset: measured in the run (the budget then moves a little with the machine's timing)")


class TuneSpec(Strict):
    name: str = "tune"
    base: str = Field(description="scenario YAML, relative to the tune file")
    overrides: dict[str, Any] = {}
    mode: Literal["reference", "mission"] = "reference"
    time_limit: float | None = Field(None, gt=0, le=3600, description="s, mission mode: the mission's time limit")
    parameters: dict[str, ParamSpec] = Field(min_length=1)
    objective: ObjectiveSpec
    train: TrainSet
    validation: ValidationSet
    horizon: Horizon
    optimizer: OptimizerSpec
    checkpoint_every: int = Field(5, gt=0, description="steps between checkpoints")
    baseline: BaselineSpec | None = BaselineSpec()

    @field_validator("parameters")
    @classmethod
    def _known_parameters(cls, params):
        for path in params:
            if path not in LEAVES:
                raise ValueError(f"{path}: not a traced gain; tunable: {', '.join(LEAVES)}")
        return params

    @model_validator(mode="after")
    def _mode_options(self):
        if self.mode != "mission":
            if self.time_limit is not None:
                raise ValueError("time_limit: only for mode: mission")
            for name in self.objective.terms:
                if name in MISSION_TERMS:
                    raise ValueError(f"objective.terms.{name}: a mission term; only for mode: mission")
            for path in self.parameters:
                if LEAVES[path].where == "mission":
                    raise ValueError(f"parameters.{path}: a master-side gain; only for mode: mission")
        return self


class Tune:
    """A validated tune file: the spec and its base scenario (overrides applied)."""

    def __init__(self, spec: TuneSpec, base_raw: dict, path: Path | None):
        self.spec, self.base_raw, self.path = spec, base_raw, path
        self.base: ScenarioConfig = validate(base_raw, spec.overrides)
        t_c = self.base.rates.physics_dt * self.base.rates.control_every
        self.window = int(round(spec.horizon.window / t_c))
        if self.window < 1 or abs(self.window * t_c - spec.horizon.window) > 1e-9:
            raise ConfigError(f"horizon.window: {spec.horizon.window} s is not a whole number of control "
                              f"periods ({t_c} s)")
        self.duration = spec.time_limit if spec.time_limit is not None else self.base.flight.duration
        span = spec.horizon.span or self.duration
        if span > self.duration + 1e-9:
            raise ConfigError(f"horizon.span: {span} s is longer than the flight ({self.duration} s)")
        self.n_windows = int(math.floor(span / spec.horizon.window + 1e-9))
        if self.n_windows < 1:
            raise ConfigError(f"horizon.window: {spec.horizon.window} s is longer than the flight's {span} s")
        k = spec.objective.aggregate
        if k.kind == "worst_k" and k.k > spec.train.samples:
            raise ConfigError(f"objective.aggregate.k: {k.k} is more than train.samples ({spec.train.samples})")

    @property
    def offsets(self) -> dict:
        """The contact-offset radius (fraction) of the train and validation sets."""
        d = self.base.contacts.offset_fraction
        return {"train": d if self.spec.train.offsets is None else self.spec.train.offsets,
                "validation": d if self.spec.validation.offsets is None else self.spec.validation.offsets}

    def fingerprint(self) -> str:
        """Hash of everything that determines the run's numbers."""
        body = {"spec": json.loads(self.spec.model_dump_json()), "base": json.loads(self.base.model_dump_json())}
        return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()[:16]


def _unknown_path(raw: dict, key: str) -> bool:
    node = raw
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return True
        node = node[part]
    return False


def load_tune(path: str | Path, overrides: dict[str, Any] | None = None) -> Tune:
    """Read and validate a tune file; ConfigError (one line per mistake) otherwise.

    ``overrides``: dotted keys of the tune file itself (e.g. ``{"optimizer.steps": 3}``)."""
    path = Path(path)
    raw = read_yaml(path, "tune")
    if "base" not in raw and set(raw) & set(ScenarioConfig.model_fields):
        raise ConfigError(f"{path}: this is a scenario file, not a tune file; name it as the base: of one")
    for key, value in (overrides or {}).items():
        set_dotted(raw, key, value)
    try:
        spec = TuneSpec.model_validate(raw)
    except ValidationError as err:
        raise ConfigError(format_errors(err)) from None
    base_raw = read_base(path.parent, spec.base)
    plain = json.loads(validate(base_raw).model_dump_json())
    for key in spec.overrides:
        if _unknown_path(plain, key):
            raise ConfigError(f"overrides.{key}: unknown parameter path in the scenario")
    try:
        validate(base_raw, spec.overrides)
    except ConfigError as e:
        raise ConfigError(f"overrides: {str(e).splitlines()[0]}") from None
    tune = Tune(spec, base_raw, path)
    from cooptele.tune.space import check_bounds

    check_bounds(tune)
    return tune


__all__ = ["Tune", "TuneSpec", "load_tune"]
