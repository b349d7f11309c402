"""
``ros2 run gantry_experiments live``: watch the running graph in Foxglove.

A node outside the lock-step that serves the Foxglove WebSocket protocol (foxglove-sdk,
subprotocol ``foxglove.sdk.v1``) on ``host``:``port`` (127.0.0.1:8765 by default). It
serves the graph's messages, CDR bytes unchanged, under their ROS topic names
(:data:`gantry_experiments.live.channels.FORWARDED`), and at each trial's end adds the
series derived from the whole-trial records and the Table II indices
(:mod:`gantry_experiments.live.channels`) and the stage in 3D on /gantry/scene
(:mod:`gantry_experiments.live.scene`). Time is sim time: the latest state's stamp
is broadcast as the server time, and every per-sample message is logged at its stamp.

Why it cannot slow the loop: it publishes nothing on ROS (so the manager's guard is
untouched). By default (``states:=trial``) it takes no per-sample message at all: each
trial's states and commands are rebuilt from the records at the trial's end, the same
bytes the nodes sent, so no write on the loop's critical path gains a reader
(``states:=sample`` forwards every state as published, best-effort so that no DDS writer
waits for it, but the plant's state write gains a reader). Its callbacks only hand bytes
to the SDK, which queues per viewer and drops the oldest for one that does not read. And
every thread of the process runs at SCHED_IDLE (parameter ``nice``), so on a loaded
machine it runs in the loop's idle time and loses messages rather than take the loop's.
"""

from __future__ import annotations

import os
import sys
import threading
from typing import Callable

import foxglove
from foxglove.websocket import Capability
from gantry_interfaces.msg import AxisDiagnostics, ControllerRecord, PlantRecord, TrialStatus
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from gantry_common import interface as api
from gantry_common.cdr import CdrError, stamp_of
from gantry_common.messages import controller_record_from_message, plant_record_from_message
from gantry_common.node_main import declare_node_options, make_executor
from gantry_common.qos import SAMPLE_DEPTH, latched_qos
from gantry_common.records import RecordError, RecordTable
from gantry_common.sample_messages import command_messages, state_messages
from gantry_common.spec import ConfigError
from gantry_experiments.live.channels import (FORWARDED, LIVE_TABLE2, LIVE_TRIAL, REBUILT,
                                              SAMPLE, TABLE2_SCHEMA, TRIAL_SCHEMA,
                                              TrialAssembler, effort_metadata,
                                              ros2msg_definition, table2_row, trial_series)
from gantry_experiments.live.scene import SCENE, SCENE_TYPE, scene_messages

NODE_NAME = 'gantry_live'
"""Not a name of :func:`gantry_common.interface.expected_graph`; it publishes nothing."""
DEFAULT_PORT = 8765
DEFAULT_HOST = '127.0.0.1'
DEFAULT_NICE = 10
STATES = ('trial', 'sample')
"""``states``: rebuilt at the trial's end (no per-sample reader), or forwarded per sample."""
SUBPROTOCOL = 'foxglove.sdk.v1'
MESSAGE_TYPES = {'sensor_msgs/msg/JointState': JointState,
                 'trajectory_msgs/msg/JointTrajectory': JointTrajectory,
                 'std_msgs/msg/String': String,
                 'gantry_interfaces/msg/AxisDiagnostics': AxisDiagnostics,
                 'gantry_interfaces/msg/TrialStatus': TrialStatus,
                 'gantry_interfaces/msg/PlantRecord': PlantRecord,
                 'gantry_interfaces/msg/ControllerRecord': ControllerRecord}
"""The ROS type of every forwarded type name (the pip route has no rosidl_runtime_py)."""
BACKLOG = 32768
"""Messages queued per viewer (the SDK drops the oldest beyond): a trial's rebuilt burst."""
READY_LINE = 'live view: serving'
"""The log line (stdout) once the server listens: ``live view: serving ws://HOST:PORT``."""


def packaged_cross_arm_length() -> float:
    """Return ``plant.cross_arm_length`` of the packaged scenario [m]."""
    from ilc_core.scenario_file import load_scenario
    return float(load_scenario().plant.cross_arm_length)


def live_sample_qos() -> QoSProfile:
    """Return the QoS of the per-sample subscriptions: best effort, matches reliable writers."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SAMPLE_DEPTH,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


class LiveNode(Node):
    """The live view: ROS subscriptions in, Foxglove channels out."""

    def __init__(self, **kwargs) -> None:
        """Declare the parameters, start the server, open the channels and subscriptions."""
        super().__init__(NODE_NAME, **kwargs)
        declare_node_options(self)
        self.declare_parameter('port', DEFAULT_PORT, ParameterDescriptor(
            description='TCP port of the Foxglove WebSocket server (0: any free port)',
            read_only=True, integer_range=[IntegerRange(from_value=0, to_value=65535, step=1)]))
        self.declare_parameter('host', DEFAULT_HOST, ParameterDescriptor(
            description='Address to listen on; 127.0.0.1 keeps it on this machine, 0.0.0.0 '
            'opens every topic to anyone on the network, without authentication',
            read_only=True))
        self.declare_parameter('nice', DEFAULT_NICE, ParameterDescriptor(
            description='Above 0: every thread at SCHED_IDLE (in the one-process layout: '
            "its thread at this niceness), so it never takes the lock-step's CPU time; "
            '0: priority unchanged', read_only=True,
            integer_range=[IntegerRange(from_value=0, to_value=19, step=1)]))
        self.declare_parameter('states', STATES[0], ParameterDescriptor(
            description="trial: take no per-sample message, rebuild the trial's states from "
            "the plant's record at its end; sample: forward every state as the plant "
            'publishes it (one more reader of /gantry/joint_states)', read_only=True,
            additional_constraints='one of: ' + ', '.join(STATES)))
        length = ParameterDescriptor(
            description="Distance L between the X rails in the 3D scene [m]: the run's "
            'plant.cross_arm_length (gantry-experiment passes it; default: the packaged one)',
            read_only=True, floating_point_range=[FloatingPointRange(
                from_value=1e-3, to_value=100.0, step=0.0)])
        self.declare_parameter('cross_arm_length', packaged_cross_arm_length(), length)
        self.cross_arm_length = float(self.get_parameter('cross_arm_length').value)
        self.states = str(self.get_parameter('states').value)
        if self.states not in STATES:
            raise ConfigError(f'states = {self.states!r}: must be one of {", ".join(STATES)}')
        self.host = str(self.get_parameter('host').value)
        self.nice = int(self.get_parameter('nice').value)
        self.now_ns = 0
        self.sample_time: float | None = None
        self.stamps: list[int] = []
        self.assembler = TrialAssembler()
        self.fox = foxglove.Context()
        # Channels before the server: a viewer's first advertisement then lists them all.
        self.channels: dict[str, foxglove.Channel] = {}
        for spec in FORWARDED:
            self.channels[spec.topic] = foxglove.Channel(
                spec.topic, message_encoding='cdr', context=self.fox,
                metadata=effort_metadata(spec.topic),
                schema=foxglove.Schema(name=spec.msgtype, encoding='ros2msg',
                                       data=ros2msg_definition(spec.msgtype)))
        self.channels[SCENE] = foxglove.Channel(
            SCENE, message_encoding='cdr', context=self.fox, schema=foxglove.Schema(
                name=SCENE_TYPE, encoding='ros2msg', data=ros2msg_definition(SCENE_TYPE)))
        self.trial_channel = foxglove.Channel(LIVE_TRIAL, schema=TRIAL_SCHEMA, context=self.fox)
        self.table2_channel = foxglove.Channel(LIVE_TABLE2, schema=TABLE2_SCHEMA,
                                               context=self.fox)
        self.forwarded = {spec.topic: 0 for spec in FORWARDED} | {SCENE: 0}
        try:
            self.server = foxglove.start_server(
                name='gantry-ilc', host=self.host, port=int(self.get_parameter('port').value),
                capabilities=[Capability.Time], context=self.fox,
                message_backlog_size=BACKLOG)
        except Exception as exc:  # the SDK raises a RuntimeError of its own
            raise ConfigError(f'live view: cannot listen on {self.host}:'
                              f'{self.get_parameter("port").value}: {exc}') from exc
        self.port = self.server.port
        for spec in FORWARDED:
            if spec.kind != REBUILT and not (spec.topic == api.JOINT_STATES
                                             and self.states == 'trial'):
                self._subscribe(spec.topic, spec.msgtype, spec.kind)
        print(f'{READY_LINE} ws://{self.host}:{self.port}', flush=True)

    def _subscribe(self, topic: str, msgtype: str, kind: str) -> None:
        callback = self._sample_callback(topic) if kind == SAMPLE else \
            self._latched_callback(topic)
        self.create_subscription(MESSAGE_TYPES[msgtype], topic, callback,
                                 live_sample_qos() if kind == SAMPLE else latched_qos(),
                                 raw=True)

    def _sample_callback(self, topic: str) -> Callable[[bytes], None]:
        # The hot path: parse the stamp, hand the bytes over. The SDK copies and queues.
        log = self.channels[topic].base.log
        server = self.server
        is_state = topic == api.JOINT_STATES
        forwarded = self.forwarded

        def on_sample(data: bytes) -> None:
            try:
                stamp = stamp_of(data)
            except CdrError:
                return  # not ours to judge; the nodes of the loop refuse it
            log(data, stamp, None)
            forwarded[topic] += 1
            if is_state:
                self.now_ns = stamp
                server.broadcast_time(stamp)

        return on_sample

    def _latched_callback(self, topic: str) -> Callable[[bytes], None]:
        log = self.channels[topic].base.log

        def on_latched(data: bytes) -> None:
            log(data, self.now_ns, None)
            self.forwarded[topic] += 1
            try:
                self._derive(topic, data)
            except (RecordError, ValueError, TypeError) as exc:
                self.get_logger().warning(f'{topic}: not shown ({exc})')

        return on_latched

    def _derive(self, topic: str, data: bytes) -> None:
        """Add the derived channels from a per-trial message."""
        if topic == api.TRIAL_SUMMARY:
            row = table2_row(deserialize_message(data, String).data)
            if row is not None:
                self.table2_channel.log(row, log_time=self.now_ns)
        elif topic == api.REFERENCE_TRAJECTORY:
            points = deserialize_message(data, JointTrajectory).points
            self.stamps = [p.time_from_start.sec * 10**9 + p.time_from_start.nanosec
                           for p in points]
            if len(points) > 1:
                self.sample_time = self.stamps[1] * 1e-9
        elif topic == api.PLANT_RECORD:
            table = plant_record_from_message(deserialize_message(data, PlantRecord), topic)
            self._assemble('plant', table)
        elif topic.startswith(api.PLANT_RECORD.rsplit('/', 1)[0]):
            table = controller_record_from_message(
                deserialize_message(data, ControllerRecord), topic)
            self._assemble(topic.rsplit('/', 1)[1], table)

    def _assemble(self, source: str, table: RecordTable) -> None:
        """Keep one record; at the last of a trial's four, serve what they rebuild."""
        done = self.assembler.add(source, table)
        if done is not None:
            self._replay(api.COMMAND, command_messages(done[1], self.stamps))
            if self.states == 'trial':
                self._replay(api.JOINT_STATES, state_messages(done[0], self.stamps))
            if self.sample_time is not None:  # the stage in 3D, frame by frame
                plant = done[0]
                self._replay(SCENE, scene_messages(
                    self.stamps, *(plant.column(f'pos_{a}') for a in api.AXES),
                    done[1][api.AXES[0]].column('r'), self.sample_time,
                    self.cross_arm_length))
            self.trial_channel.log(trial_series(*done, self.sample_time),
                                   log_time=self.now_ns)

    def _replay(self, topic: str, messages: list[tuple[int, bytes]]) -> None:
        """Serve a trial's rebuilt per-sample messages, each at its own stamp."""
        log = self.channels[topic].base.log
        for stamp, cdr in messages:
            log(cdr, stamp, None)
        if messages and topic == api.JOINT_STATES:
            self.now_ns = messages[-1][0]
            self.server.broadcast_time(self.now_ns)
        self.forwarded[topic] += len(messages)

    def destroy_node(self) -> None:
        """Say what was forwarded, stop the server, then the node."""
        print('live view: forwarded ' + ', '.join(f'{t} {n}' for t, n in self.forwarded.items()),
              flush=True)
        self.server.stop()
        super().destroy_node()


def lower_priority(nice: int, tasks: list[int] | None = None, idle: bool = True) -> None:
    """
    Run ``tasks`` (thread ids; default: every thread of this process) at a low priority.

    With ``nice`` > 0 and ``idle``, SCHED_IDLE: the scheduler runs them only on a core that
    nothing else wants, and a waking live view never preempts a node of the loop; Linux
    keeps this per thread, so every thread is set, DDS's and the server's included, and
    threads started later inherit it. Without ``idle`` (or if refused) the niceness is
    raised by ``nice``: a thread that shares the GIL with the loop must not starve holding it.
    """
    if nice <= 0:
        return
    if tasks is None:
        try:
            tasks = [int(t) for t in os.listdir('/proc/self/task')]
        except OSError:
            tasks = [0]
    for tid in tasks:
        try:
            if not idle:
                raise OSError('niceness only')
            os.sched_setscheduler(tid, os.SCHED_IDLE, os.sched_param(0))
        except (OSError, AttributeError):
            try:
                os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + nice)
            except (OSError, AttributeError):
                pass  # a priority we may not change is no reason not to serve


def spin_live(node: LiveNode, executor, stop) -> int:
    """Spin at idle priority until a stop signal (the body of :func:`main`)."""
    lower_priority(node.nice)
    executor.spin_until_future_complete(stop.future, timeout_sec=1e9)
    return 0


class LiveThread:
    """The live node on its own executor and thread: how it joins the one-process layout."""

    def __init__(self, context, parameter_overrides=(), executor_kind: str = 'events') -> None:
        """Create the node on ``context`` and spin it in a daemon thread."""
        self.node = LiveNode(context=context, parameter_overrides=list(parameter_overrides))
        self.executor = make_executor(executor_kind, context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, name='live-view', daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        lower_priority(self.node.nice, [threading.get_native_id()], idle=False)
        try:
            while not self._stop.is_set():
                self.executor.spin_once(timeout_sec=0.05)
        except Exception as exc:  # the supervisor sees the thread end and stops the run
            print(f'{NODE_NAME} failed: {exc!r}', file=sys.stderr, flush=True)

    def close(self) -> None:
        """Stop spinning and destroy the node (which stops the server)."""
        self._stop.set()
        self.thread.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()
