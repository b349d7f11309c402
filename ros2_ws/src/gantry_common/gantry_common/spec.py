"""
Typed, validated configuration records shared by every core and node.

Each configuration value is a dataclass field whose metadata holds a :class:`Spec`:
its description, unit and admissible range. The same spec validates a YAML file
in the offline runner and builds the ROS parameter descriptors in the nodes, so a
range is written once.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass
from typing import Any, Mapping, TypeVar


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""


@dataclass(frozen=True)
class Spec:
    """
    Describe one configuration value.

    ``low``/``high`` bound numbers; ``low_open`` makes the lower bound exclusive.
    ``choices`` restricts strings. ``length`` fixes the size of an array value.
    ``read_only`` marks structural values that may not change while a node runs.
    """

    description: str
    unit: str = ''
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    choices: tuple[str, ...] | None = None
    length: int | None = None
    read_only: bool = True


def param(description: str, unit: str = '', **kwargs: Any) -> Any:
    """Return a dataclass field (no default) that carries a :class:`Spec`."""
    return dataclasses.field(metadata={'spec': Spec(description, unit, **kwargs)})


def option(default: Any, description: str, unit: str = '', **kwargs: Any) -> Any:
    """Return a dataclass field with a default that carries a :class:`Spec` (a run option)."""
    return dataclasses.field(default=default,
                             metadata={'spec': Spec(description, unit, **kwargs)})


def spec_of(field: dataclasses.Field) -> Spec:
    """Return the :class:`Spec` attached to a dataclass field."""
    return field.metadata['spec']


def _check_number(name: str, value: Any, spec: Spec, integer: bool) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{name}: expected a number, got {value!r}')
    if integer:
        if isinstance(value, float):
            if not value.is_integer():
                raise ConfigError(f'{name}: expected a whole number, got {value!r}')
            value = int(value)
    else:
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f'{name}: must be finite, got {value!r}')
    if spec.low is not None:
        if spec.low_open and not value > spec.low:
            raise ConfigError(f'{name} = {value!r}: must be > {spec.low} ({spec.description})')
        if not spec.low_open and not value >= spec.low:
            raise ConfigError(f'{name} = {value!r}: must be >= {spec.low} ({spec.description})')
    if spec.high is not None and not value <= spec.high:
        raise ConfigError(f'{name} = {value!r}: must be <= {spec.high} ({spec.description})')
    return value


def check_value(name: str, value: Any, field_type: str, spec: Spec) -> Any:
    """
    Validate and normalise one value against its declared type and spec.

    ``field_type`` is the annotation string of the dataclass field: ``float``,
    ``int``, ``str``, ``bool`` or ``tuple[float, ...]``.
    """
    if field_type == 'bool':
        if not isinstance(value, bool):
            raise ConfigError(f'{name}: expected true or false, got {value!r}')
        return value
    if field_type == 'str':
        if not isinstance(value, str):
            raise ConfigError(f'{name}: expected a string, got {value!r}')
        if spec.choices is not None and value not in spec.choices:
            raise ConfigError(f'{name} = {value!r}: must be one of {", ".join(spec.choices)}')
        return value
    if field_type.startswith('tuple'):
        if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
            raise ConfigError(f'{name}: expected a list of numbers, got {value!r}')
        items = tuple(value)
        if spec.length is not None and len(items) != spec.length:
            raise ConfigError(
                f'{name}: expected {spec.length} values, got {len(items)} ({spec.description})')
        return tuple(_check_number(f'{name}[{i}]', v, spec, False) for i, v in enumerate(items))
    if field_type in ('int', 'float'):
        return _check_number(name, value, spec, field_type == 'int')
    raise TypeError(f'unsupported field type {field_type!r} for {name}')


T = TypeVar('T')


def validate_fields(record: Any, prefix: str) -> None:
    """
    Validate and normalise every spec'd field of a frozen dataclass in place.

    Called from ``__post_init__``; raises :class:`ConfigError` naming ``prefix.field``.
    """
    for field in dataclasses.fields(record):
        if 'spec' not in field.metadata:
            continue
        name = f'{prefix}.{field.name}' if prefix else field.name
        value = check_value(name, getattr(record, field.name), str(field.type), spec_of(field))
        object.__setattr__(record, field.name, value)


def from_mapping(cls: type[T], values: Mapping[str, Any], prefix: str) -> T:
    """
    Build a config dataclass from a flat mapping of its field names.

    Unknown or missing names raise :class:`ConfigError` with the dotted name.
    """
    names = [f.name for f in dataclasses.fields(cls) if 'spec' in f.metadata]
    dotted = (lambda n: f'{prefix}.{n}') if prefix else (lambda n: n)
    unknown = sorted(set(values) - set(names))
    if unknown:
        close = [dotted(c) for n in unknown for c in difflib.get_close_matches(n, names, 1)]
        hint = f' (did you mean {" or ".join(close)}?)' if close else ''
        raise ConfigError(f'unknown parameter(s): {", ".join(dotted(n) for n in unknown)}'
                          + hint)
    missing = [n for n in names if n not in values]
    if missing:
        raise ConfigError(f'missing parameter(s): {", ".join(dotted(n) for n in missing)}')
    return cls(**{n: values[n] for n in names})


def to_mapping(record: Any) -> dict[str, Any]:
    """Return the spec'd fields of a config dataclass as plain JSON-ready values."""
    out: dict[str, Any] = {}
    for field in dataclasses.fields(record):
        if 'spec' in field.metadata:
            value = getattr(record, field.name)
            out[field.name] = list(value) if isinstance(value, tuple) else value
    return out
