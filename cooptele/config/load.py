"""Load and validate a scenario: one clear line per mistake, before any compute."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import ValidationError

from cooptele.config.schema import ScenarioConfig
from cooptele.config.strict import parse_value, read_yaml
from cooptele.errors import ConfigError
from cooptele.model.geometry import check_grasp


def format_errors(err: ValidationError) -> str:
    """A pydantic ValidationError as one line per problem: ``dotted.key: rule (got value)``."""
    lines = []
    for e in err.errors():
        if e["type"] == "missing" and e["loc"] and isinstance(e["loc"][-1], int):
            loc = ".".join(str(p) for p in e["loc"][:-1])  # a too-short list: one line, not one per slot
            line = f"{loc}: too few values (needs at least {e['loc'][-1] + 1})"
            if not any(x.startswith(f"{loc}: too few") for x in lines):
                lines.append(line)
            continue
        loc = ".".join(str(p) for p in e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        head, sep, rest = msg.partition(": ")
        if sep and " " not in head:  # a validator that names its own field
            if not loc.endswith(head):
                loc = f"{loc}.{head}" if loc else head
            msg = rest
        got = e.get("input")
        shown = "" if isinstance(got, dict) or e["type"] in ("value_error", "missing") else f" (got {got!r})"
        lines.append(f"{loc or '<top>'}: {msg}{shown}")
    return "\n".join(lines)


def set_dotted(tree: dict, key: str, value: Any) -> None:
    """``tree[a][b][c] = value`` for ``key`` 'a.b.c' (sections created as needed)."""
    parts = key.split(".")
    node = tree
    for p in parts[:-1]:
        node = node.setdefault(p, {})
        if not isinstance(node, dict):
            raise ConfigError(f"{key}: '{p}' is not a section")
    node[parts[-1]] = value


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """``['gains.epsilon=0.5', ...]`` -> ``{'gains.epsilon': 0.5}`` (values parsed as YAML)."""
    out = {}
    for item in items or []:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"override '{item}': expected KEY=VALUE, e.g. gains.epsilon=0.5")
        out[key.strip()] = parse_value(raw)
    return out


def validate(raw: dict, overrides: dict[str, Any] | None = None) -> ScenarioConfig:
    """Validate a raw mapping (plus dotted overrides) into a frozen ScenarioConfig."""
    raw = dict(raw or {})
    for k, v in (overrides or {}).items():
        set_dotted(raw, k, v)
    try:
        cfg = ScenarioConfig.model_validate(raw)
    except ValidationError as err:
        raise ConfigError(format_errors(err)) from None
    check_grasp(cfg)  # the layout needs the validated numbers
    return cfg


# Keys that mark a sweep file (configs/sweeps/) rather than a scenario.
SWEEP_KEYS = frozenset({"base", "samples", "grid", "random", "lanes", "chunk", "mode", "timeseries", "time_limit"})


def read_scenario(path: str | Path) -> dict[str, Any]:
    """A scenario file's raw mapping: refused with one line if it is not a readable YAML
    mapping, or if it is a sweep file."""
    raw = read_yaml(path, "scenario")
    sweep_keys = sorted(SWEEP_KEYS & set(raw))
    if "base" in raw or "samples" in raw:
        raise ConfigError(f"{path}: this is a sweep file (it has {', '.join(sweep_keys)}), not a scenario; "
                          "run it with `cooptele sweep`")
    return raw


def load_config(path: str | Path, overrides: dict[str, Any] | None = None) -> ScenarioConfig:
    """Read a YAML scenario; raise ConfigError (one line per problem) if it is not flyable."""
    return validate(read_scenario(path), overrides)


def read_base(parent: Path, base: str) -> dict[str, Any]:
    """The raw scenario a sweep or tune file names as ``base:`` (a path relative to the
    file's folder ``parent``), checked valid; a one-line ConfigError otherwise."""
    path = (Path(parent) / base).resolve()
    if not path.is_file():
        raise ConfigError(f"base: no such scenario file {base!r} (relative to {parent})")
    try:
        raw = read_scenario(path)
        validate(raw)
    except ConfigError as e:
        raise ConfigError(f"base ({base}): {str(e).splitlines()[0]}") from None
    return raw

