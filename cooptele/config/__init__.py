"""Validated, frozen scenario configuration."""

from cooptele.config.load import ConfigError, load_config, parse_overrides, validate
from cooptele.config.schema import ScenarioConfig

__all__ = ["ConfigError", "ScenarioConfig", "load_config", "parse_overrides", "validate"]
