"""
The ``main()`` every node executable shares, in the Jazzy form of demo_nodes_py.

The executor is chosen by the node's ``executor`` parameter: ``single_threaded``
(rclpy's SingleThreadedExecutor) or ``events`` (rclpy.experimental.EventsExecutor).
"""

from __future__ import annotations

import os
import sys
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from gantry_sim.interface import EXECUTORS
from gantry_sim.spec import ConfigError


SECURITY_MESSAGE = (
    'ROS_SECURITY_ENABLE is set, but the pip route\'s Fast DDS is built without '
    'DDS-Security, so the graph cannot run secured here. Unset ROS_SECURITY_ENABLE, or '
    'use the Docker image (stock ROS 2 Jazzy) for SROS2.')


def make_executor(kind: str, context=None):
    """Return a new executor of the given kind, on ``context`` (default: the global one)."""
    if kind == 'single_threaded':
        return SingleThreadedExecutor(context=context)
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    raise ConfigError(f'executor = {kind!r}: must be one of {", ".join(EXECUTORS)}')


def check_security_environment() -> None:
    """Fail fast if DDS-Security is requested, which the pip Fast DDS cannot provide."""
    if os.environ.get('ROS_SECURITY_ENABLE', '').lower() == 'true':
        raise ConfigError(SECURITY_MESSAGE)


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """Create a node with ``factory``, spin it, and shut down cleanly; return exit status."""
    try:
        check_security_environment()
    except ConfigError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        executor = make_executor(node.get_parameter('executor').value)
        executor.add_node(node)
        executor.spin()
    except ConfigError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
