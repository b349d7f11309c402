"""
The ``main()`` every node executable shares, in the Jazzy form of demo_nodes_py.

The executor is chosen by the node's ``executor`` parameter: ``single_threaded``
(rclpy's SingleThreadedExecutor) or ``events`` (rclpy.experimental.EventsExecutor).

Stopping, measured on rclpy 7.1.6: an EventsExecutor blocked in ``spin()`` ignores
SIGINT and SIGTERM (it waits in C++ with nothing to wake it, and rclpy's signal guard
condition is not supported there), and its timers fire only when spin is given a
timeout. So every node spins with ``spin_until_future_complete(stop, timeout)``; our
own handlers only record the signal, and a 20 Hz timer on the node completes ``stop``.
Both executors stop within about 0.2 s this way.

Once its nodes are built, a process freezes what the start-up made
(:func:`gantry_common.collector.freeze_startup`), so that no collection scans it again.
"""

from __future__ import annotations

import os
import signal
import sys
import uuid
from typing import Callable

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from gantry_common.collector import freeze_startup
from gantry_common.interface import EXECUTORS
from gantry_common.spec import ConfigError


SECURITY_MESSAGE = (
    "ROS_SECURITY_ENABLE is set, but the pip route's Fast DDS is built without "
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


def declare_node_options(node: Node) -> None:
    """Declare the options every graph node has (not part of the scenario)."""
    node.declare_parameter('executor', 'events', ParameterDescriptor(
        description='Executor: ' + ' or '.join(EXECUTORS), read_only=True,
        additional_constraints='one of: ' + ', '.join(EXECUTORS)))
    node.declare_parameter('instance', '', ParameterDescriptor(
        description="An id of this node's lifetime, so that a restarted node is told apart; "
        'drawn at start-up when empty (gantry-experiment sets one per process it starts)',
        read_only=True))


def node_instance(node: Node) -> str:
    """Return the node's ``instance`` parameter, or a new random id when it is empty."""
    return str(node.get_parameter('instance').value) or uuid.uuid4().hex[:12]


SPIN_TIMEOUT = 1e9
"""Timeout of the top-level spin: any finite value makes EventsExecutor timers fire [s]."""


class StopSignals:
    """
    SIGINT, SIGTERM and SIGHUP, turned into a future that the executor can wait on.

    :meth:`attach` adds the 20 Hz check timer to a node (before the node is added to an
    executor); :meth:`install` replaces the signal handlers (after the executor exists).
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    """Ctrl-C; kill, docker stop, systemd and CI time-outs; a closed terminal."""

    def __init__(self) -> None:
        """Start with no signal received."""
        self.received: list[int] = []
        self.future = Future()

    @property
    def requested(self) -> bool:
        """Return True once one of :attr:`SIGNALS` has arrived."""
        return bool(self.received)

    def attach(self, node: Node) -> None:
        """Check for a signal 20 times a second on ``node``."""
        node.create_timer(0.05, self._check)

    def install(self) -> None:
        """Handle :attr:`SIGNALS` by recording them."""
        for sig in self.SIGNALS:
            signal.signal(sig, self._on_signal)

    def _on_signal(self, signum: int, frame: object) -> None:
        self.received.append(signum)

    def _check(self) -> None:
        if self.received and not self.future.done():
            self.future.set_result(self.received[0])


def init_without_signal_handlers(args: list[str] | None = None, **kwargs) -> None:
    """``rclpy.init`` without rclpy's own signal handlers (see the module docstring)."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO, **kwargs)


def spin_until_stopped(node: Node, executor, stop: StopSignals) -> int:
    """Spin until SIGINT or SIGTERM (the default body of :func:`run_node`); return 0."""
    executor.spin_until_future_complete(stop.future, timeout_sec=SPIN_TIMEOUT)
    return 0


def run_node(factory: Callable[[], Node], args: list[str] | None = None,
             body: Callable[[Node, object, StopSignals], int] = spin_until_stopped) -> int:
    """
    Create a node with ``factory``, run ``body`` on it, and shut down cleanly.

    Returns ``body``'s status, 2 for a configuration error and 130 for an interrupt
    outside the body. ``body(node, executor, stop)`` runs once the node is on its
    executor and the signal handlers are in place.
    """
    return run_nodes(lambda: [factory()], args,
                     lambda nodes, executor, stop: body(nodes[0], executor, stop))


def run_nodes(factory: Callable[[], list[Node]], args: list[str] | None = None,
              body: Callable[[list[Node], object, StopSignals], int] | None = None) -> int:
    """
    :func:`run_node` for several nodes in one process, on one executor (a composed layout).

    The executor is the first node's ``executor`` parameter; ``body(nodes, executor, stop)``
    defaults to spinning until a signal. Every node is destroyed on every way out.
    """
    try:
        check_security_environment()
    except ConfigError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    init_without_signal_handlers(args)
    nodes: list[Node] = []
    stop = StopSignals()
    try:
        nodes = factory()
        stop.attach(nodes[0])
        executor = make_executor(nodes[0].get_parameter('executor').value)
        for node in nodes:
            executor.add_node(node)
        stop.install()
        freeze_startup()
        if body is None:
            return spin_until_stopped(nodes[0], executor, stop)
        return body(nodes, executor, stop)
    except ConfigError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
