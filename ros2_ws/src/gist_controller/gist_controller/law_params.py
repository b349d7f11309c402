"""
The law's ROS parameters: ``controller.law`` and the gain block of the law it names; and
the controller's fault injection (``fault.*``, off by default).

The controller nodes and the manager declare them through :func:`declare_law`, so both
read the same law with the same validated gains (see :mod:`gist_controller.laws`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from gantry_common.ros_params import declare_record, descriptor_for, read_record
from gantry_common.spec import ConfigError, spec_of
from gist_controller.laws import DEFAULT_LAW, LAW_PARAMETER, Law, law_named, law_names
from gist_controller.runtime import FAULT_PREFIX, NO_DELAY, ComputeDelay


def declare_compute_delay(node: Node) -> ComputeDelay:
    """Declare the fault injection ``fault.*`` with its defaults (off); return it, validated."""
    for field in dataclasses.fields(ComputeDelay):
        name = f'{FAULT_PREFIX}.{field.name}'
        node.declare_parameter(name, getattr(NO_DELAY, field.name),
                               descriptor_for(name, str(field.type), spec_of(field)))
    return read_record(node, ComputeDelay, FAULT_PREFIX)


def declare_law(node: Node) -> tuple[Law, Any]:
    """Declare ``controller.law`` and its law's gain block; return (law, gains), validated."""
    node.declare_parameter(LAW_PARAMETER, DEFAULT_LAW, ParameterDescriptor(
        description='The control law every controller runs (built in, or a plugin of the '
        'entry-point group gantry.laws)', read_only=True,
        additional_constraints='one of: ' + ', '.join(law_names())))
    name = node.get_parameter(LAW_PARAMETER).value
    if not isinstance(name, str):
        raise ConfigError(f'{LAW_PARAMETER}: expected a law name, got {name!r}')
    law = law_named(name)
    declare_record(node, law.gains_type, law.block)
    return law, read_record(node, law.gains_type, law.block)
