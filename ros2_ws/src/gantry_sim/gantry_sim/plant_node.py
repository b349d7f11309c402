"""
The ``gantry_sim`` node: the simulated H-gantry, stepped in lock-step with its commands.

For sample k it publishes the reference, the carriage states and /clock, all stamped
t_k; it integrates one period only once it holds a valid command of every axis stamped
t_k. The trial is announced on /gantry/trial, prepared by ``~/reset`` and started by
``~/start_trial``; its state is reported on /gantry/trial_status. A wall-clock watchdog
aborts a trial whose commands stop coming; it never changes the numbers of a trial that
completes. A refused command during a trial (non-finite, mis-stamped, conflicting) aborts
it at once: a trial that saw one is never stored, so running it on would be wasted. A
controller or the manager that finds the trial's data corrupt asks for the same abort on
/gantry/abort_request.
"""

from __future__ import annotations

import json
import time
import uuid

from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String, UInt32
from std_srvs.srv import Trigger

from gantry_common import interface as api
from gantry_common.cdr import CdrError, JointStateLayout, decode_joint_state, encode_clock
from gantry_sim.lockstep import MALFORMED, NOT_RUNNING, REJECTION_REASONS, CommandGate
from gantry_common.messages import status_message
from gantry_common.node_main import declare_node_options, run_node
from gantry_sim.plant import GantryPlant, PlantParams
from gantry_common.qos import clock_qos, latched_qos, sample_qos
from gantry_sim.reference import ReferenceParams, reference_sample
from gantry_common.ros_params import declare_record, read_record
from gantry_common.timing import Timing

LEVELS = {api.STATE_IDLE: DiagnosticStatus.OK, api.STATE_READY: DiagnosticStatus.OK,
          api.STATE_RUNNING: DiagnosticStatus.OK, api.STATE_DONE: DiagnosticStatus.OK,
          api.STATE_ABORTED: DiagnosticStatus.ERROR}


WATCHDOG_TIMEOUT = 0.5
"""Default of ``watchdog_timeout``: a command missing this long aborts the trial [s]."""


class PlantNode(Node):
    """Thin ROS wrapper around :class:`gantry_sim.plant.GantryPlant`."""

    def __init__(self, **kwargs) -> None:
        """Declare parameters, build the plant, and open topics and services."""
        super().__init__(api.PLANT_NODE, **kwargs)
        declare_node_options(self)
        self.declare_parameter('watchdog_timeout', WATCHDOG_TIMEOUT, ParameterDescriptor(
            description='Abort a trial when a command is missing this long [s, wall clock]',
            read_only=True))
        declare_record(self, Timing, '')
        declare_record(self, ReferenceParams, 'reference')
        declare_record(self, PlantParams, 'plant')
        self.timing = read_record(self, Timing, '')
        self.reference = read_record(self, ReferenceParams, 'reference')
        self.plant = GantryPlant(read_record(self, PlantParams, 'plant'), self.timing)
        self.watchdog_timeout = float(self.get_parameter('watchdog_timeout').value)
        self.gate = CommandGate(self.timing)
        self.state = api.STATE_IDLE
        self.announced_trial: int | None = None
        self.trial: int | None = None
        self.reason = ''
        # Not part of any result: only tells a restarted plant from the one it replaced.
        self.instance = uuid.uuid4().hex[:12]
        self._last_progress = time.monotonic()

        self._state_pub = self.create_publisher(JointState, api.JOINT_STATES, sample_qos())
        self._reference_pub = self.create_publisher(JointState, api.REFERENCE, sample_qos())
        self._clock_pub = self.create_publisher(Clock, api.CLOCK, clock_qos())
        self._status_pub = self.create_publisher(DiagnosticStatus, api.TRIAL_STATUS,
                                                 latched_qos())
        self._state_layout = JointStateLayout(api.AXES, 3, 3, 3)
        self._reference_layout = JointStateLayout(api.AXES, 3, 3)
        self._command_layouts = [JointStateLayout((a,), 0, 0, 1) for a in api.AXES]
        # Raw (CDR) in and out on the hot path: see gantry_common.cdr.
        self.create_subscription(JointState, api.COMMAND, self._on_command, sample_qos(),
                                 raw=True)
        self.create_subscription(UInt32, api.TRIAL, self._on_trial, latched_qos())
        self.create_subscription(String, api.ABORT_REQUEST, self._on_abort_request,
                                 sample_qos())
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(Trigger, '~/start_trial', self._on_start)
        self.create_service(Trigger, '~/status', self._on_status_request)
        self.create_timer(min(0.05, self.watchdog_timeout / 5.0), self._on_watchdog)
        self._publish_status()

    # Services and subscriptions -------------------------------------------------------

    def _on_trial(self, msg: UInt32) -> None:
        self.announced_trial = int(msg.data)

    def _on_abort_request(self, msg: String) -> None:
        if self.state == api.STATE_RUNNING:
            self.abort(f'abort requested: {msg.data}; zero force applied')

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        if self.state == api.STATE_RUNNING:
            response.success = False
            response.message = (f'trial {self.trial} is running (sample '
                                f'{self.plant.sample}); reset refused')
            return response
        if self.announced_trial is None or self.announced_trial < 1:
            response.success = False
            response.message = f'no trial announced on {api.TRIAL}; reset refused'
            return response
        self.trial = self.announced_trial
        self.plant.reset(self.trial)
        self.gate = CommandGate(self.timing)
        self.state = api.STATE_READY
        self.reason = ''
        self._publish_status()
        response.success = True
        response.message = f'reset for trial {self.trial}'
        return response

    def _on_start(self, request: Trigger.Request, response: Trigger.Response):
        if self.state != api.STATE_READY:
            response.success = False
            response.message = f'cannot start: the plant is {self.state}; call reset first'
            return response
        if self.announced_trial != self.trial:
            response.success = False
            response.message = (f'cannot start: reset was for trial {self.trial}, but trial '
                                f'{self.announced_trial} is announced; reset again')
            return response
        self.state = api.STATE_RUNNING
        self._publish_status()
        self._begin_sample(0)
        response.success = True
        response.message = f'trial {self.trial} started'
        return response

    def _on_status_request(self, request: Trigger.Request, response: Trigger.Response):
        # Read-only: the trial status as JSON, for a caller that cannot wait for the topic.
        response.success = True
        response.message = json.dumps({**self._status_values(), 'reason': self.reason})
        return response

    def _on_command(self, data: bytes) -> None:
        if self.state != api.STATE_RUNNING:
            self.gate.reject(NOT_RUNNING)
            return
        for axis, layout in zip(api.AXES, self._command_layouts):
            decoded = layout.decode(data)
            if decoded is not None:
                stamp_ns, names, effort = decoded[0], (axis,), decoded[3]
                break
        else:
            try:
                stamp_ns, names, _, _, effort = decode_joint_state(data)
            except CdrError as exc:
                self.gate.reject(MALFORMED)
                self.abort(f'command rejected: {exc}; zero force applied')
                return
        reason = self.gate.offer(stamp_ns, names, effort)
        if reason is not None:
            self.abort(f'command rejected: {reason}; zero force applied')
            return
        if not self.gate.complete():
            return
        currents = self.gate.currents()
        violation = self.plant.envelope_violation(currents)
        if violation is None:
            self.plant.step(currents)
            violation = self.plant.envelope_violation()
        if violation is not None:
            self.abort(violation + '; zero force applied')
            return
        self._last_progress = time.monotonic()
        k = self.plant.sample
        if k == self.timing.samples_per_trial:
            self.state = api.STATE_DONE
            self._publish_status()
        else:
            self._begin_sample(k)

    def _on_watchdog(self) -> None:
        if self.state != api.STATE_RUNNING:
            return
        silent = time.monotonic() - self._last_progress
        if silent > self.watchdog_timeout:
            missing = ', '.join(self.gate.missing())
            self.abort(f'no command from {missing} for sample {self.gate.sample} within '
                       f'{self.watchdog_timeout} s; zero force applied')

    # Helpers --------------------------------------------------------------------------

    def abort(self, reason: str) -> None:
        """Stop the trial in the safe state: zero force, and report why."""
        self.plant.applied_force = (0.0, 0.0, 0.0)
        self.state = api.STATE_ABORTED
        self.reason = reason
        self.get_logger().error(f'trial {self.trial} aborted: {reason}')
        self._publish_status()

    def _begin_sample(self, k: int) -> None:
        """Publish reference, state and clock of sample k and wait for its commands."""
        self.gate.begin(k)
        stamp = self.timing.stamp_ns(k)
        r, r_dot = reference_sample(self.timing.time_of(k), self.reference)
        self._reference_pub.publish(self._reference_layout.encode(stamp, (r, r, r),
                                                                  (r_dot, r_dot, r_dot)))
        meas = self.plant.measure()
        self._state_pub.publish(self._state_layout.encode(stamp, meas.position, meas.velocity,
                                                          self.plant.applied_force))
        self._clock_pub.publish(encode_clock(stamp))
        self._last_progress = time.monotonic()

    def _status_values(self) -> dict[str, object]:
        values = {'state': self.state, 'trial': self.trial or 0,
                  'samples_done': self.plant.sample,
                  api.STATE_KEY_INSTANCE: self.instance,
                  'rejected_commands': sum(self.gate.rejected.values()),
                  'redelivered_commands': self.gate.redeliveries}
        values.update({f'rejected.{r}': self.gate.rejected[r] for r in REJECTION_REASONS})
        return values

    def _publish_status(self) -> None:
        self._status_pub.publish(status_message(api.PLANT_NODE, LEVELS[self.state],
                                                self.reason or self.state,
                                                self._status_values()))


def main(args: list[str] | None = None) -> int:
    """Run the plant node."""
    return run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
