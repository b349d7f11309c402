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

A process stopped past the DDS lease (SIGSTOP, a long swap-in) is forgotten by every other
participant; when it continues, its writers are found again but without their ROS node
information (see :class:`gantry_common.integrity.ParticipantBook`). The same 20 Hz timer
notices the gap and announces the process's nodes again (:func:`announce_nodes`), so that
every observer, ``ros2 node list`` included, knows them again within a second.

Every timer of a graph node runs on the steady clock (:func:`steady_timer`), never on the
node's ROS clock: with ``use_sim_time`` the ROS clock follows the plant's /clock, which stands
still between trials and before the first, so a timer on it would stop the signal check, the
plant's watchdog and the health reports exactly when they are needed.

Once its nodes are built, a process freezes what the start-up made
(:func:`gantry_common.collector.freeze_startup`), so that no collection scans it again.
"""

from __future__ import annotations

import os
import signal
import sys
import time
import uuid
from typing import Callable

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.timer import Timer
from std_msgs.msg import Empty

from gantry_common.collector import freeze_startup
from gantry_common.health import HEALTH_PERIOD, Health
from gantry_common.interface import DIAGNOSTICS, EXECUTORS
from gantry_common.qos import diagnostics_qos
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


def steady_timer(node: Node, period: float, callback: Callable[[], None]) -> Timer:
    """Return a timer of ``node`` every ``period`` seconds of the steady (monotonic) clock."""
    return node.create_timer(period, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def health_message(health: Health, stamp) -> DiagnosticArray:
    """Return ``health`` as the one status of a DiagnosticArray stamped ``stamp`` (Time)."""
    status = DiagnosticStatus(level=bytes([health.level]), name=health.name,
                              message=health.message, hardware_id=health.hardware_id,
                              values=[KeyValue(key=k, value=v) for k, v in health.values])
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = stamp
    return msg


def start_health(node: Node, report: Callable[[], Health], lock=None) -> Timer:
    """
    Publish ``report()`` on /diagnostics every HEALTH_PERIOD (steady clock); return the timer.

    Stamped with the node's ROS clock: the plant's /clock with ``use_sim_time``. ``lock``,
    if given, is held while ``report`` reads the node's state.
    """
    publisher = node.create_publisher(DiagnosticArray, DIAGNOSTICS, diagnostics_qos())

    def publish() -> None:
        if lock is None:
            health = report()
        else:
            with lock:
                health = report()
        publisher.publish(health_message(health, node.get_clock().now().to_msg()))

    return steady_timer(node, HEALTH_PERIOD, publish)


SPIN_TIMEOUT = 1e9
"""Timeout of the top-level spin: any finite value makes EventsExecutor timers fire [s]."""


CHECK_PERIOD = 0.05
"""Period of the signal check, which also watches for a stopped process [s]."""
STOPPED_GAP = 2.0
"""Two checks this far apart mean the process was stopped: announce its nodes again. Below
the graph's 5 s DDS lease; a gap that only load made costs one needless announcement [s]."""
ANNOUNCE_TOPIC = '~/_announce'
"""A hidden topic whose publisher, created and destroyed, makes rmw announce the nodes."""


def announce_nodes(node: Node) -> None:
    """
    Make this process's DDS participant announce its ROS nodes again.

    rmw publishes the participant's node list (``ros_discovery_info``) whenever one of its
    entities is created or destroyed: a publisher that lives for one call does it.
    """
    node.destroy_publisher(node.create_publisher(Empty, ANNOUNCE_TOPIC, 1))


class StopSignals:
    """
    SIGINT, SIGTERM and SIGHUP, turned into a future that the executor can wait on.

    :meth:`attach` adds the 20 Hz check timer to a node (before the node is added to an
    executor); :meth:`install` replaces the signal handlers (after the executor exists).
    The timer also announces the nodes again after the process was stopped (a gap of
    :data:`STOPPED_GAP` between two checks); ``announcements`` counts those.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    """Ctrl-C; kill, docker stop, systemd and CI time-outs; a closed terminal."""

    def __init__(self) -> None:
        """Start with no signal received."""
        self.received: list[int] = []
        self.future = Future()
        self.announcements = 0
        self._node: Node | None = None
        self._last_check = 0.0

    @property
    def requested(self) -> bool:
        """Return True once one of :attr:`SIGNALS` has arrived."""
        return bool(self.received)

    def attach(self, node: Node) -> None:
        """Check for a signal 20 times a second (steady clock) on ``node``."""
        self._node = node
        self._last_check = time.monotonic()
        steady_timer(node, CHECK_PERIOD, self._check)

    def install(self) -> None:
        """Handle :attr:`SIGNALS` by recording them."""
        for sig in self.SIGNALS:
            signal.signal(sig, self._on_signal)

    def _on_signal(self, signum: int, frame: object) -> None:
        self.received.append(signum)

    def _check(self) -> None:
        if self.received and not self.future.done():
            self.future.set_result(self.received[0])
        now = time.monotonic()
        if now - self._last_check > STOPPED_GAP and self._node is not None:
            announce_nodes(self._node)
            self.announcements += 1
        self._last_check = now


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
