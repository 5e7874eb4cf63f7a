"""What every config file obeys: strict sections, finite numbers, and a strict YAML reader.

- ``Strict``: the base of every schema section. Unknown keys are refused, numbers must be
  finite (NaN and inf refused), and a number field takes numbers only: a string ("0.7")
  or a boolean where a number belongs is refused instead of coerced.
- ``read_yaml``: a file's mapping, refusing with one line what is not a readable YAML
  mapping: a missing file, bytes that are not UTF-8 text, a syntax error, a duplicate
  key (with both lines), an empty file, a top level that is not a mapping.
"""

from __future__ import annotations

import re
import typing
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, model_validator

from cooptele.errors import ConfigError


def _numeric(annotation) -> bool:
    """Whether a field's annotation holds numbers (float / int, alone or in tuples, unions)."""
    if annotation in (float, int):
        return True
    if annotation is bool or annotation is str:
        return False
    origin = typing.get_origin(annotation)
    if origin is typing.Literal:
        return False
    return any(_numeric(a) for a in typing.get_args(annotation) if a is not Ellipsis and a is not type(None))


def _not_a_number(value):
    """The first string or boolean in ``value`` (a scalar or nested list), else None."""
    if isinstance(value, (str, bool)):
        return value
    if isinstance(value, (list, tuple)):
        for v in value:
            bad = _not_a_number(v)
            if bad is not None:
                return bad
    return None


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _numbers_are_numbers(cls, data):
        if isinstance(data, dict):
            for name, field in cls.model_fields.items():
                if name in data and _numeric(field.annotation):
                    bad = _not_a_number(data[name])
                    if bad is not None:
                        raise ValueError(f"{name}: expected a number, not {type(bad).__name__} {bad!r}")
        return data


class _UniqueKeys(yaml.SafeLoader):
    """A SafeLoader that refuses a key repeated in one mapping (YAML would keep the last)."""


def _mapping(loader: _UniqueKeys, node: yaml.MappingNode, deep: bool = False):
    seen = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        line = key_node.start_mark.line + 1
        if key in seen:
            raise _Duplicate(f"duplicate key {key!r} at line {line} (first at line {seen[key]})")
        seen[key] = line
    return loader.construct_mapping(node, deep=deep)


class _Duplicate(Exception):
    pass


_UniqueKeys.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping)
# YAML 1.2 numbers that PyYAML's 1.1 rules would read as strings: 1e6, 2E-3 (no dot).
_UniqueKeys.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
                                  list("-+0123456789."))


def parse_value(text: str):
    """One YAML value (a ``--set KEY=VALUE`` override), read by the same rules as the files."""
    return yaml.load(text, Loader=_UniqueKeys)  # noqa: S506 (a SafeLoader)


def read_yaml(path: str | Path, what: str = "config") -> dict[str, Any]:
    """The top-level mapping of a YAML file; ConfigError (one line naming the file) otherwise."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such {what} file")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not a text file (byte {e.start} is not UTF-8); expected a YAML {what}") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot be read ({e.strerror})") from None
    try:
        raw = yaml.load(text, Loader=_UniqueKeys)  # noqa: S506 (a SafeLoader)
    except _Duplicate as e:
        raise ConfigError(f"{path}: {e}") from None
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML ({str(err).splitlines()[0]})") from None
    if raw is None:
        raise ConfigError(f"{path}: empty {what} file (expected a mapping of sections)")
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of sections, not a {type(raw).__name__}")
    return raw

