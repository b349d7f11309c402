"""
The ``gist_controller`` node: the law of one carriage (parameters ``axis``, ``controller.law``).

It takes the whole trial's reference once (the manager's latched trajectory) and its
carriage's state of each sample, and publishes the stamped command u (A) of that sample;
the law's internals (s, phi, rho, v, u_st, u_ilc, u) go into the trial record, sent once
when the trial completes, and per sample on its diagnostics topic only with
``live_diagnostics``. ``~/reset`` starts the announced trial with the memory received on
/gantry/memory and refuses, with the reason, if that memory is not valid for it.
Gain changes are accepted at any time but take effect at the next reset. When the
runtime finds the trial's data corrupt (a conflicting or unexpected sample), the node
asks the plant to abort the trial on /gantry/abort_request, with the reason.
"""

from __future__ import annotations

import time

from gantry_interfaces.msg import (AxisDiagnostics, ControllerRecord, TrialAnnouncement,
                                   TrialStatus)
from gantry_interfaces.srv import Reset
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from gantry_common import interface as api
from gantry_common.cdr import CdrError, JointStateLayout, decode_joint_state
from gantry_common.messages import (controller_record_message, fill_answer,
                                    requested_attempt, status_from_message, take_announcement,
                                    trajectory_arrays)
from gantry_common.node_main import declare_node_options, node_instance, run_node, start_health
from gantry_common.qos import latched_qos, sample_qos, state_reader_qos
from gantry_common.ros_params import declare_record, read_record
from gantry_common.sample_messages import (COMMAND_LAYOUTS, STATE_LAYOUT,
                                           encode_axis_diagnostics)
from gantry_common.realtime import RealtimeReport
from gantry_common.timing import ClockOptions, Timing
from gist_controller.law_params import LAW_PARAMETER, declare_compute_delay, declare_law
from gist_controller.runtime import AxisRuntime, axis_named


class ControllerNode(Node):
    """Thin ROS wrapper around :class:`gist_controller.runtime.AxisRuntime`."""

    def __init__(self, node_name: str = 'gist_controller', realtime_thread: bool = True,
                 **kwargs) -> None:
        """Build the node; with ``realtime_thread`` False its thread asks for no real time."""
        super().__init__(node_name, **kwargs)
        declare_node_options(self)
        # Dynamic typing, so that an unquoted y (a YAML boolean) gets a helpful error.
        self.declare_parameter('axis', '', ParameterDescriptor(
            description='Carriage this controller drives: ' + ', '.join(api.AXES),
            read_only=True, dynamic_typing=True,
            additional_constraints='one of: ' + ', '.join(api.AXES)))
        declare_record(self, Timing, '')
        declare_record(self, ClockOptions, 'timing')
        law, gains = declare_law(self)
        axis = axis_named(self.get_parameter('axis').value)
        timing = read_record(self, Timing, '')
        clock = read_record(self, ClockOptions, 'timing')
        self._realtime = RealtimeReport.of(self, clock.realtime_request, realtime_thread)
        # The instance id is not part of any result: it tells a restarted controller apart.
        self.runtime = AxisRuntime(axis, law, gains, timing, node_instance(self), clock.wall)
        self._gain_prefix = law.block + '.'
        self.timing = timing
        self.axis = axis
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._reported_fault: str | None = None
        self.declare_parameter('live_diagnostics', False, ParameterDescriptor(
            description='Also publish the law internals of every sample on '
            '/gantry/<axis>/diagnostics (2 more DDS operations per sample and axis)',
            read_only=True))
        self._delay = declare_compute_delay(self)
        self._command_pub = self.create_publisher(JointState, api.COMMAND, sample_qos())
        self._diag_pub = (self.create_publisher(AxisDiagnostics, api.diagnostics_topic(axis),
                                                sample_qos())
                          if self.get_parameter('live_diagnostics').value else None)
        self._record_pub = self.create_publisher(ControllerRecord, api.record_topic(axis),
                                                 latched_qos())
        self._abort_pub = self.create_publisher(String, api.ABORT_REQUEST, sample_qos())
        self._command_layout = COMMAND_LAYOUTS[self.runtime.index]
        # Raw (CDR) in and out on the hot path: see gantry_common.cdr.
        self._state_sub = self.create_subscription(
            JointState, api.JOINT_STATES, self._on_state, state_reader_qos(clock.wall), raw=True)
        self.create_subscription(JointTrajectory, api.REFERENCE_TRAJECTORY,
                                 self._on_trajectory, latched_qos())
        self.create_subscription(TrialAnnouncement, api.TRIAL, self._on_trial, latched_qos())
        self.create_subscription(String, api.MEMORY, self._on_memory, latched_qos())
        self.create_subscription(TrialStatus, api.TRIAL_STATUS, self._on_status,
                                 latched_qos())
        self.create_service(Reset, '~/reset', self._on_reset)
        start_health(self, self.runtime.health)  # /diagnostics, 1 Hz

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = {}
        for p in params:
            if p.name.startswith(self._gain_prefix) and p.name != LAW_PARAMETER:
                changes[p.name[len(self._gain_prefix):]] = p.value
        why = self.runtime.change_gains(changes) if changes else None
        if why is not None:
            return SetParametersResult(successful=False, reason=why)
        if changes:
            self.get_logger().info(f'gains {changes} take effect at the next reset')
        return SetParametersResult(successful=True)

    def _on_trial(self, msg: TrialAnnouncement) -> None:
        take_announcement(msg, self.runtime.announce, self.get_logger())

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        try:
            stamps, r, r_dot = trajectory_arrays(msg, self.axis)
        except ValueError as exc:
            stamps, r, r_dot = [], [], []
            self.get_logger().error(f'reference trajectory refused: {exc}')
        self.runtime.offer_reference(stamps, r, r_dot, f'topic {api.REFERENCE_TRAJECTORY}')
        if self.runtime.reference_error:
            self.get_logger().error(self.runtime.reference_error)

    def _on_memory(self, msg: String) -> None:
        self.runtime.offer_memory(msg.data, f'topic {api.MEMORY}')
        if self.runtime.offer_error:
            self.get_logger().error(f'memory refused: {self.runtime.offer_error}')

    def _on_status(self, msg: TrialStatus) -> None:
        status = status_from_message(msg)
        why = self.runtime.on_plant_status(status.state, status.instance, status.attempt_id)
        if why is not None:
            self.get_logger().warning(f'trial stopped: {why}: {status.reason or status.state}')

    def connected(self) -> str | None:
        """Return what is not yet matched with the plant, or None when all is."""
        missing = [what for what, count in (
            (api.JOINT_STATES, self._state_sub.get_publisher_count()),
            (api.COMMAND, self._command_pub.get_subscription_count())) if count < 1]
        return ', '.join(missing) or None

    def _on_reset(self, request: Reset.Request, response: Reset.Response):
        # A (re)started controller may answer before DDS has matched it with the plant;
        # a trial started then would lose sample 0. The manager retries a refusal.
        missing = self.connected()
        if missing is not None:
            return fill_answer(response, (False, f'not yet connected to the plant on '
                                          f'{missing}; retry'), self.runtime.instance,
                               self.runtime.attempt)
        superseding = self.runtime.running and self.runtime.attempt != self.runtime.announced
        fill_answer(response, self.runtime.reset(requested_attempt(request)),
                    self.runtime.instance, self.runtime.attempt)
        if response.success:
            if superseding:  # the manager gave up on the attempt this controller still ran
                self.get_logger().warning(response.message)
            self._reported_fault = None
        return response

    def _decode(self, data: bytes, layout: JointStateLayout, what: str):
        decoded = layout.decode(data)
        if decoded is None:
            try:
                _, names, pos, vel, eff = decode_joint_state(data)
                why = (f'names {list(names)}, {len(pos)} positions, {len(vel)} velocities, '
                       f'{len(eff)} efforts')
            except CdrError as exc:
                why = str(exc)
            self.get_logger().warning(f'malformed {what} ignored: {why}',
                                      throttle_duration_sec=1.0)
        return decoded

    def _on_state(self, data: bytes) -> None:
        self._realtime.once()  # real time asked by the thread that computes, at its first state
        decoded = self._decode(data, STATE_LAYOUT, 'joint state')
        if decoded is not None:
            stamp_ns, position, velocity, _ = decoded
            j = self.runtime.index
            out = self.runtime.on_state(stamp_ns, position[j], velocity[j], bytes(data))
            if out is not None and self._delay.at(self.timing.sample_of(stamp_ns)):
                time.sleep(self._delay.at(self.timing.sample_of(stamp_ns)))  # on purpose
            self._publish(stamp_ns, out)

    def _publish(self, stamp_ns: int, out) -> None:
        if out is None:
            fault = self.runtime.fault
            if fault is not None and fault != self._reported_fault:
                self._reported_fault = fault
                self.get_logger().error(fault)
                self._abort_pub.publish(String(data=f'{self.get_name()}: {fault}'))
            return
        self._command_pub.publish(self._command_layout.encode(stamp_ns, effort=(out.u,)))
        if self._diag_pub is not None:
            self._diag_pub.publish(encode_axis_diagnostics(stamp_ns, self.axis, out))
        record = self.runtime.record()
        if record is not None:  # the trial's last sample: its record, once
            self._record_pub.publish(controller_record_message(
                record, self.axis, self.runtime.instance, self.runtime.law.name,
                self.timing.sample_time, stamp_ns, self.runtime.skipped))


def main(args: list[str] | None = None) -> int:
    """Run one controller node."""
    return run_node(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
