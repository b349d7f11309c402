"""
The ``gantry_sim`` node: the simulated H-gantry, stepped in lock-step with its commands.

For sample k it publishes the carriage states and /clock, stamped t_k; it integrates one
period only once it holds a valid command of every axis stamped t_k, and when the trial is
done it publishes its record of the trial once. The attempt is announced on /gantry/trial,
prepared by ``~/reset`` (which wins over any other attempt still running) and started by
``~/start_trial`` once every controller is matched; its state is reported on
/gantry/trial_status. A wall-clock watchdog aborts a trial whose commands stop coming; it
never changes the numbers of a trial that completes. A refused command during a trial
(non-finite, mis-stamped, conflicting) aborts it at once: a trial that saw one is never
stored, so running it on would be wasted. A controller or the manager that finds the
trial's data corrupt asks for the same abort on /gantry/abort_request.
"""

from __future__ import annotations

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
from gantry_common.cdr import CdrError, decode_joint_state, encode_clock
from gantry_common.messages import (plant_record_message, take_announcement,
                                    status_to_message)
from gantry_common.node_main import declare_node_options, node_instance, run_node
from gantry_common.sample_messages import COMMAND_LAYOUTS, STATE_LAYOUT
from gantry_common.qos import clock_qos, latched_qos, sample_qos
from gantry_common.ros_params import declare_record, read_record
from gantry_common.timing import Timing
from gantry_sim.plant import GantryPlant, PlantParams
from gantry_sim.session import ENDED, STEPPED, PlantSession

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
        declare_record(self, Timing, '')
        declare_record(self, PlantParams, 'plant')
        self.timing = read_record(self, Timing, '')
        self._expected_controllers = int(self.get_parameter('expected_controllers').value)
        watchdog = float(self.get_parameter('watchdog_timeout').value)
        # The instance id is not part of any result: it only tells a restarted plant from
        # the one it replaced.
        self.session = PlantSession(GantryPlant(read_record(self, PlantParams, 'plant'),
                                                self.timing),
                                    self.timing, watchdog, node_instance(self))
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
        self.create_timer(min(0.05, watchdog / 5.0), self._on_watchdog)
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
        take_announcement(msg, self.session.announce, self.get_logger())

    def _on_abort_request(self, msg: String) -> None:
        self._after(self.session.request_abort(msg.data))

    def _on_reset(self, request: Reset.Request, response: Reset.Response):
        superseding = self.session.state == api.STATE_RUNNING
        try:
            requested = AttemptId(request.trial, request.attempt)
        except ValueError as exc:
            response.success, response.message = False, f'reset refused: {exc}'
        else:
            response.success, response.message = self.session.reset(requested)
        response.instance = self.instance
        held = self.session.attempt
        response.trial, response.attempt = (held.trial, held.attempt) if held else (0, 0)
        if response.success:
            if superseding:  # the manager gave up on the attempt this plant still ran
                self.get_logger().warning(response.message)
            self._publish_status()
        return response

    def _on_start(self, request: StartTrial.Request, response: StartTrial.Response):
        # A restarted plant may be asked to start before DDS has matched it with every
        # controller: sample 0 would then be lost. The manager asks again.
        response.instance = self.instance
        missing = self.unmatched()
        if missing is not None:
            response.success, response.message = False, f'not yet connected: {missing}; retry'
            return response
        try:
            requested = AttemptId(request.trial, request.attempt)
        except ValueError as exc:
            response.success, response.message = False, f'start refused: {exc}'
            return response
        was_running = self.session.state == api.STATE_RUNNING
        response.success, response.message = self.session.start(requested, time.monotonic())
        if response.success and not was_running:
            self._publish_status()
            self._publish_sample()
        return response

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
        response.status = self._status_message()
        return response

    def _on_command(self, data: bytes) -> None:
        for axis, layout in zip(api.AXES, COMMAND_LAYOUTS):
            decoded = layout.decode(data)
            if decoded is not None:
                event = self.session.offer(decoded[0], (axis,), decoded[3], time.monotonic())
                break
        else:
            try:
                stamp_ns, names, _, _, effort = decode_joint_state(data)
            except CdrError as exc:
                event = self.session.malformed(str(exc))
            else:
                event = self.session.offer(stamp_ns, names, effort, time.monotonic())
        self._after(event)

    def _on_watchdog(self) -> None:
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
                    self.timing.stamp_ns(record.data.shape[0] - 1)))
            self._publish_status()

    def _publish_sample(self) -> None:
        """Publish state and clock of the current sample."""
        stamp = self.timing.stamp_ns(self.session.sample)
        meas, force = self.session.measure()
        self._state_pub.publish(STATE_LAYOUT.encode(stamp, meas.position, meas.velocity, force))
        self._clock_pub.publish(encode_clock(stamp))

    def _status_message(self) -> TrialStatusMsg:
        status = self.session.status()
        return status_to_message(status, self.timing.stamp_ns(status.samples_done))

    def _publish_status(self) -> None:
        self._status_pub.publish(self._status_message())


def main(args: list[str] | None = None) -> int:
    """Run the plant node."""
    return run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
