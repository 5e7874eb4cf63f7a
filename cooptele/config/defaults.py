"""Default parameter pytrees of the master side, from the schema's defaults.

The numbers live once, in :mod:`cooptele.config.master_schema` (with their datasheet
sources); keywords override fields.
"""

from __future__ import annotations

import jax.numpy as jnp

from cooptele.config.master_schema import (
    EnvironmentConfig,
    FeedbackConfig,
    MasterConfig,
    OperatorConfig,
)
from cooptele.master.device import DeviceParams
from cooptele.master.feedback import FeedbackParams
from cooptele.master.operator import OperatorPopulation
from cooptele.scenario.collision import Environment


def _over(p, overrides):
    return p.replace(**{k: jnp.asarray(v, dtype=float) for k, v in overrides.items()})


def omega3_params(**overrides) -> DeviceParams:
    """DeviceParams of a Force Dimension omega.3."""
    return _over(MasterConfig().to_params(), overrides)


def default_feedback_params(**overrides) -> FeedbackParams:
    """FeedbackParams with all terms of (21) on."""
    return _over(FeedbackConfig().to_params(), overrides)


def paper_environment(**overrides) -> Environment:
    """Sec. IV scenario: box 3x6x3 m at (-2,0,0), ground z=-1, start 0, target (-7,0,0)."""
    return _over(EnvironmentConfig().to_params(), overrides)


def default_population(env: Environment, **overrides) -> OperatorPopulation:
    """The operator population of the schema's defaults, routes around ``env``'s boxes."""
    return OperatorConfig(**overrides).to_params(env)
