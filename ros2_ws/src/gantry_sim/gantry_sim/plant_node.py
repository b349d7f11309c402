"""
The ``gantry_sim`` node: the simulated H-gantry, in lock-step or on the wall clock.

For sample k it publishes the carriage states and /clock, stamped t_k. In lock-step
(:mod:`gantry_sim.session`) it integrates a period once it holds a valid command of every
axis stamped t_k; on the wall clock (``timing.mode: wall``, :mod:`gantry_sim.wall_session`)
a pacer thread steps sample k at t0 + k Ts, holding the last command of an axis that is
late. Done, it publishes the trial's record once. ``~/reset`` prepares the attempt announced
on /gantry/trial (winning over any other still running), ``~/start_trial`` starts it once
every controller is matched; /gantry/trial_status reports it. A watchdog, a refused command
(non-finite, mis-stamped, conflicting) or a request on /gantry/abort_request aborts it.
"""

from __future__ import annotations

import threading
import time

from gantry_interfaces.msg import PlantRecord, TrialAnnouncement
from gantry_interfaces.msg import TrialStatus as TrialStatusMsg
from gantry_interfaces.srv import GetStatus, Reset, StartTrial
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from gantry_common import interface as api
from gantry_common.attempt import AttemptId
from gantry_common.cdr import CdrError, encode_clock
from gantry_common.messages import (fill_answer, plant_record_message, requested_attempt,
                                    status_to_message, take_announcement)
from gantry_common.node_main import (declare_node_options, node_instance, run_node,
                                     start_health, steady_timer)
from gantry_common.sample_messages import STATE_LAYOUT, decode_command
from gantry_common.qos import clock_qos, latched_qos, sample_qos
from gantry_common.ros_params import declare_record, read_record
from gantry_common.realtime import RealtimeReport
from gantry_common.timing import ClockOptions, Timing
from gantry_sim.plant import GantryPlant, PlantParams
from gantry_sim.session import ENDED, STEPPED
from gantry_sim.wall_clock import PacerThread
from gantry_sim.wall_session import make_session

WATCHDOG_TIMEOUT = 0.5
"""Default of ``watchdog_timeout``: a command missing this long aborts the trial [s]."""


class PlantNode(Node):
    """Thin ROS wrapper around :class:`gantry_sim.session.PlantSession`."""

    def __init__(self, **kwargs) -> None:
        """Declare parameters, build the session, and open topics and services."""
        super().__init__(api.PLANT_NODE, **kwargs)
        declare_node_options(self)
        self.declare_parameter('watchdog_timeout', WATCHDOG_TIMEOUT, ParameterDescriptor(
            description='Abort a trial when a command is missing this long [s, wall clock]',
            read_only=True))
        self.declare_parameter('expected_controllers', len(api.AXES), ParameterDescriptor(
            description='Readers of the states and writers of commands that must be matched '
            'before a trial may start (one per controller)', read_only=True))
        for cls, prefix in ((Timing, ''), (PlantParams, 'plant'), (ClockOptions, 'timing')):
            declare_record(self, cls, prefix)
        self.timing = read_record(self, Timing, '')
        self.clock_options = read_record(self, ClockOptions, 'timing')
        self._expected_controllers = int(self.get_parameter('expected_controllers').value)
        watchdog = float(self.get_parameter('watchdog_timeout').value)
        # The instance id is not part of any result: it only tells a restarted plant from
        # the one it replaced.
        self.session = make_session(
            GantryPlant(read_record(self, PlantParams, 'plant'), self.timing), self.timing,
            watchdog, node_instance(self), self.clock_options)
        self._lock = threading.Lock()  # the pacer thread and the callbacks share the session
        self._pacer: PacerThread | None = None
        self._realtime = RealtimeReport.of(self, self.clock_options.realtime_request)
        self._state_pub = self.create_publisher(JointState, api.JOINT_STATES, sample_qos())
        self._record_pub = self.create_publisher(PlantRecord, api.PLANT_RECORD, latched_qos())
        self._clock_pub = self.create_publisher(Clock, api.CLOCK, clock_qos())
        self._status_pub = self.create_publisher(TrialStatusMsg, api.TRIAL_STATUS,
                                                 latched_qos())
        # Raw (CDR) in and out on the hot path: see gantry_common.cdr.
        self._command_sub = self.create_subscription(JointState, api.COMMAND, self._on_command,
                                                     sample_qos(), raw=True)
        self.create_subscription(TrialAnnouncement, api.TRIAL, self._on_trial, latched_qos())
        self.create_subscription(String, api.ABORT_REQUEST, self._on_abort_request,
                                 sample_qos())
        self.create_service(Reset, '~/reset', self._on_reset)
        self.create_service(StartTrial, '~/start_trial', self._on_start)
        self.create_service(GetStatus, '~/status', self._on_status_request)
        steady_timer(self, min(0.05, watchdog / 5.0), self._on_watchdog)
        start_health(self, self.session.health, self._lock)  # /diagnostics, 1 Hz
        self._publish_status()

    @property
    def plant(self) -> GantryPlant:
        """Return the simulated stage."""
        return self.session.plant

    @property
    def instance(self) -> str:
        """Return this plant's instance id."""
        return self.session.instance

    @property
    def gate(self):
        """Return the command gate of the current trial."""
        return self.session.gate

    def _on_trial(self, msg: TrialAnnouncement) -> None:
        with self._lock:
            take_announcement(msg, self.session.announce, self.get_logger())

    def _on_abort_request(self, msg: String) -> None:
        with self._lock:
            self._after(self.session.request_abort(msg.data))

    def _on_reset(self, request: Reset.Request, response: Reset.Response):
        with self._lock:
            superseding = self.session.state == api.STATE_RUNNING
            fill_answer(response, self.session.reset(requested_attempt(request)),
                        self.instance, self.session.attempt)
            if response.success:
                if superseding:  # the manager gave up on the attempt this plant still ran
                    self.get_logger().warning(response.message)
                self._publish_status()
        self._stop_pacer()  # a superseded attempt's pacer ends
        return response

    def _on_start(self, request: StartTrial.Request, response: StartTrial.Response):
        # A restarted plant may be asked to start before DDS has matched it with every
        # controller: sample 0 would then be lost. The manager asks again.
        missing = self.unmatched()
        if missing is not None:
            return fill_answer(response, (False, f'not yet connected: {missing}; retry'),
                               self.instance)
        requested = requested_attempt(request)
        with self._lock:
            was_running = self.session.state == api.STATE_RUNNING
            now_ns = time.monotonic_ns()
            fill_answer(response, self.session.start(requested, now_ns * 1e-9), self.instance)
            if response.success and not was_running:
                self._publish_status()
                self._publish_sample()
                if self.clock_options.wall:
                    self._pacer = PacerThread(self.timing.sample_time_ns, now_ns, self._lock,
                                              lambda now: self._tick(requested, now),
                                              self._realtime.apply)
        return response

    def _tick(self, attempt: AttemptId, now_ns: int) -> bool:
        """Step the wall-clock attempt at ``now_ns``; return False once it is over."""
        if self.session.attempt != attempt:
            return False
        event = self.session.tick(now_ns * 1e-9)
        self._after(event)
        return event == STEPPED

    def _stop_pacer(self) -> None:
        pacer, self._pacer = self._pacer, None
        if pacer is not None:
            pacer.stop()

    def destroy_node(self) -> None:
        """Stop the pacer thread (if one runs), then destroy the node."""
        self._stop_pacer()
        super().destroy_node()

    def unmatched(self) -> str | None:
        """Return what is not yet matched with the controllers, or None when all is."""
        needed = self._expected_controllers
        missing = [f'{what} {count} of {needed}' for what, count in (
            (f'readers of {api.JOINT_STATES}', self._state_pub.get_subscription_count()),
            (f'writers of {api.COMMAND}', self._command_sub.get_publisher_count()))
            if count < needed]
        return ', '.join(missing) or None

    def _on_status_request(self, request: GetStatus.Request, response: GetStatus.Response):
        # Read-only, for a caller that cannot wait for the topic.
        with self._lock:
            response.status = self._status_message()
        return response

    def _on_command(self, data: bytes) -> None:
        with self._lock:
            try:
                stamp_ns, names, effort = decode_command(data)
            except CdrError as exc:
                self._after(self.session.malformed(str(exc)))
            else:
                self._after(self.session.offer(stamp_ns, names, effort, time.monotonic()))

    def _on_watchdog(self) -> None:
        with self._lock:
            self._after(self.session.check_watchdog(time.monotonic()))

    def _after(self, event: str | None) -> None:
        if event == STEPPED:
            self._publish_sample()
        elif event == ENDED:
            if self.session.reason:
                self.get_logger().error(f'{self.session.attempt} aborted: '
                                        f'{self.session.reason}')
            record = self.session.record()
            if record is not None:  # done: the trial's record, once, before the status
                self._record_pub.publish(plant_record_message(
                    record, self.instance, self.timing.sample_time,
                    self.timing.stamp_ns(record.data.shape[0] - 1), *self.session.wall_clock()))
            self._publish_status()

    def _publish_sample(self) -> None:
        """Publish state and clock of the current sample."""
        stamp = self.timing.stamp_ns(self.session.sample)
        meas, force = self.session.measure()
        self._state_pub.publish(STATE_LAYOUT.encode(stamp, meas.position, meas.velocity, force))
        self._clock_pub.publish(encode_clock(stamp))

    def _status_message(self) -> TrialStatusMsg:
        status = self.session.status()
        return status_to_message(status, self.timing.stamp_ns(status.samples_done),
                                 self.session.wall_clock()[0])

    def _publish_status(self) -> None:
        self._status_pub.publish(self._status_message())


def main(args: list[str] | None = None) -> int:
    """Run the plant node."""
    return run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
