"""
Declare a config dataclass as ROS parameters, and read it back, validated.

The descriptors (description, unit, range, read-only) come from the fields' specs, so
the nodes and the YAML validation share one definition of every value.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

from gantry_common.spec import ConfigError, Spec, spec_of

T = TypeVar('T')

_TYPES = {
    'float': Parameter.Type.DOUBLE,
    'int': Parameter.Type.INTEGER,
    'str': Parameter.Type.STRING,
    'bool': Parameter.Type.BOOL,
    'tuple[float, ...]': Parameter.Type.DOUBLE_ARRAY,
}

PARAMS_HINT = ('pass the scenario with --ros-args --params-file '
               '$(ros2 pkg prefix --share ilc_core)/config/experiment.yaml')


def descriptor_for(name: str, field_type: str, spec: Spec) -> ParameterDescriptor:
    """Return the ParameterDescriptor of one spec'd field."""
    unit = f' [{spec.unit}]' if spec.unit else ''
    descriptor = ParameterDescriptor(name=name, description=spec.description + unit,
                                     read_only=spec.read_only)
    if field_type in ('float', 'tuple[float, ...]') and (spec.low is not None
                                                         or spec.high is not None):
        low = -sys.float_info.max if spec.low is None else float(spec.low)
        high = sys.float_info.max if spec.high is None else float(spec.high)
        descriptor.floating_point_range = [FloatingPointRange(from_value=low, to_value=high,
                                                              step=0.0)]
    elif field_type == 'int' and (spec.low is not None or spec.high is not None):
        low = -2**63 if spec.low is None else int(math.ceil(spec.low))
        high = 2**63 - 1 if spec.high is None else int(math.floor(spec.high))
        descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
    if spec.choices:
        descriptor.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    return descriptor


def declare_record(node: Node, cls: type, prefix: str) -> list[str]:
    """
    Declare every spec'd field of ``cls`` as ``prefix.field``; return the names.

    A field with a default (a run option) is declared with it; one without (a scenario
    value) is declared by type only, and must come from the parameters file.
    """
    names = []
    for field in dataclasses.fields(cls):
        if 'spec' not in field.metadata:
            continue
        name = f'{prefix}.{field.name}' if prefix else field.name
        field_type = str(field.type)
        value = _TYPES[field_type] if field.default is dataclasses.MISSING else field.default
        node.declare_parameter(name, value, descriptor_for(name, field_type, spec_of(field)))
        names.append(name)
    return names


def read_record(node: Node, cls: type[T], prefix: str,
                overrides: dict[str, Any] | None = None) -> T:
    """
    Build ``cls`` from the node's parameters ``prefix.*``, validated.

    ``overrides`` (plain field names) replace current values, to validate a change
    before it is accepted. Raises :class:`ConfigError` naming any missing parameter.
    """
    values: dict[str, Any] = {}
    for field in dataclasses.fields(cls):
        if 'spec' not in field.metadata:
            continue
        name = f'{prefix}.{field.name}' if prefix else field.name
        if overrides and field.name in overrides:
            values[field.name] = overrides[field.name]
            continue
        try:
            value = node.get_parameter(name).value
        except ParameterUninitializedException:
            raise ConfigError(f'parameter {name} is not set; {PARAMS_HINT}') from None
        values[field.name] = tuple(value) if field.type == 'tuple[float, ...]' else value
    return cls(**values)
