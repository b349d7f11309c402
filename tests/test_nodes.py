"""
Node tests with rclpy executors: services, lock-step, watchdog, refusals.

Each test runs the node under test and a probe node on a fresh Context and executor in
its own ROS domain; every wait has a deadline.
"""

import json
import math
import os
import threading

import numpy as np
import pytest
from gantry_interfaces.msg import (AxisDiagnostics, ControllerRecord, PlantRecord,
                                   TrialAnnouncement, TrialStatus as TrialStatusMsg)
from gantry_interfaces.srv import GetStatus, Reset, StartTrial
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from gantry_common import interface as api
from gantry_common.attempt import AttemptId
from gantry_common.cdr import JointStateLayout, encode_joint_state
from gantry_common.messages import (announcement_message, controller_record_from_message,
                                    plant_record_from_message, status_from_message,
                                    trajectory_message)
from gantry_common.status import TrialStatus
from gantry_sim.plant import GantryPlant
from gantry_sim.plant_node import PlantNode
from gantry_common.qos import latched_qos, sample_qos
from gist_controller.controller_node import ControllerNode
from gist_controller.laws.gist import LAW as GIST
from gist_controller.memory import LearningMemory, encode_memory
from ilc_core.scenario_file import load_scenario

pytestmark = pytest.mark.graph

SHORT = ['samples_per_trial:=5', 'timing.allow_short_trial:=true']
STATE = JointStateLayout(api.AXES, 3, 3, 3)
REFERENCE = JointStateLayout(api.AXES, 3, 3)


class Probe(Node):
    """Plays the manager and the other nodes: announces, commands, and records."""

    def __init__(self, **kwargs) -> None:
        """Open the publishers, subscriptions and clients a test needs."""
        super().__init__('probe', **kwargs)
        self.trial_pub = self.create_publisher(TrialAnnouncement, api.TRIAL, latched_qos())
        self.memory_pub = self.create_publisher(String, api.MEMORY, latched_qos())
        self.command_pub = self.create_publisher(JointState, api.COMMAND, sample_qos())
        self.state_pub = self.create_publisher(JointState, api.JOINT_STATES, sample_qos())
        self.trajectory_pub = self.create_publisher(JointTrajectory, api.REFERENCE_TRAJECTORY,
                                                    latched_qos())
        self.records = []
        self.create_subscription(ControllerRecord, api.record_topic('x1'),
                                 self.records.append, latched_qos())
        self.plant_records = []
        self.create_subscription(PlantRecord, api.PLANT_RECORD,
                                 self.plant_records.append, latched_qos())
        self.status_pub = self.create_publisher(TrialStatusMsg, api.TRIAL_STATUS,
                                                latched_qos())
        self.states = []
        self.commands = []
        self.diagnostics = []
        self.status = None
        self.create_subscription(JointState, api.JOINT_STATES, self.states.append,
                                 sample_qos())
        self.create_subscription(JointState, api.COMMAND, self.commands.append, sample_qos())
        self.create_subscription(AxisDiagnostics, api.diagnostics_topic('x1'),
                                 self.diagnostics.append, sample_qos())
        self.create_subscription(TrialStatusMsg, api.TRIAL_STATUS, self._on_status,
                                 latched_qos())
        self.plant_reset = self.create_client(Reset, api.reset_service(api.PLANT_NODE))
        self.plant_start = self.create_client(StartTrial, api.START_TRIAL)
        self.plant_status = self.create_client(GetStatus, api.PLANT_STATUS)
        self.x1_reset = self.create_client(Reset,
                                           api.reset_service(api.controller_node('x1')))

    def _on_status(self, msg) -> None:
        self.status = status_from_message(msg)

    def state(self) -> str | None:
        """Return the plant's reported trial state, if any arrived."""
        return None if self.status is None else self.status.state

    def command(self, stamp_ns: int, names, efforts) -> None:
        """Publish one command message with arbitrary content."""
        self.command_pub.publish(bytes(encode_joint_state(stamp_ns, names, effort=efforts)))


ONE_CONTROLLER = ['expected_controllers:=1']
"""The probe plays the three controllers: one reader of the states, one writer of commands."""


def own(records, instance: str) -> list:
    """Return the records that the node of ``instance`` sent."""
    return [record for record in records if record.instance == instance]


def start_plant(ros, overrides=ONE_CONTROLLER):
    """Return (harness, plant node, probe) with the plant's topics matched."""
    harness = ros(SHORT + list(overrides))
    plant = harness.add(PlantNode(context=harness.context))
    probe = harness.add(Probe(context=harness.context))
    harness.spin_until(lambda: probe.command_pub.get_subscription_count() >= 1
                       and probe.trial_pub.get_subscription_count() >= 1
                       and plant._state_pub.get_subscription_count() >= 1,
                       what='plant and probe to match')
    return harness, plant, probe


def announce(harness, probe, trial: int, plant, attempt: int = 1) -> None:
    """Announce an attempt of a trial and wait until the plant has it."""
    probe.trial_pub.publish(announcement_message(AttemptId(trial, attempt)))
    harness.spin_until(lambda: plant.session.announced == AttemptId(trial, attempt),
                       what='the trial announcement')


def reset(harness, client, trial: int = 1, attempt: int = 1):
    """Ask a node's reset service for an attempt; return the answer."""
    return harness.call(client, Reset.Request(trial=trial, attempt=attempt))


def start(harness, client, trial: int = 1, attempt: int = 1):
    """Ask the plant's start service for an attempt; return the answer."""
    return harness.call(client, StartTrial.Request(trial=trial, attempt=attempt))


def test_plant_reset_and_start_refusals(ros):
    """Reset needs an announcement, start a reset; the running attempt's own reset is refused."""
    harness, plant, probe = start_plant(ros)
    answer = reset(harness, probe.plant_reset)
    assert not answer.success
    assert 'trial 1 attempt 1 asked for, but no trial is announced here' in answer.message
    answer = start(harness, probe.plant_start)
    assert not answer.success and 'reset for no trial; reset first' in answer.message
    announce(harness, probe, 1, plant)
    answer = reset(harness, probe.plant_reset)
    assert answer.success and answer.message.startswith('trial 1 attempt 1: reset')
    answer = start(harness, probe.plant_start)
    assert answer.success and answer.message == 'trial 1 attempt 1: started'
    harness.spin_until(lambda: len(probe.states) >= 1, what='state of sample 0')
    status = status_from_message(harness.call(probe.plant_status).status)  # read-only
    assert status.state == api.STATE_RUNNING and status.attempt_id == AttemptId(1, 1)
    assert status.instance == plant.instance
    # A start asked again (its answer was lost) changes nothing: no second sample 0.
    answer = start(harness, probe.plant_start)
    assert answer.success and 'already running' in answer.message
    for _ in range(20):
        harness.executor.spin_once(timeout_sec=0.005)
    assert len(probe.states) == 1
    answer = reset(harness, probe.plant_reset)
    assert not answer.success and 'running' in answer.message
    # A start or reset for an attempt not announced is refused, to be asked again.
    answer = start(harness, probe.plant_start, attempt=2)
    assert not answer.success and 'reset for trial 1 attempt 1; reset first' in answer.message
    answer = reset(harness, probe.plant_reset, attempt=2)
    assert not answer.success
    assert 'but trial 1 attempt 1 is announced here; retry once' in answer.message
    assert plant.session.state == api.STATE_RUNNING
    # The manager's reset for another attempt wins over the running one.
    announce(harness, probe, 1, plant, attempt=2)
    answer = reset(harness, probe.plant_reset, attempt=2)
    assert answer.success, answer.message
    assert (answer.trial, answer.attempt, answer.instance) == (1, 2, plant.instance)
    assert 'trial 1 attempt 1 (sample 0) was stopped' in answer.message
    assert plant.session.state == api.STATE_READY
    assert plant.session.attempt == AttemptId(1, 2)
    harness.spin_until(lambda: probe.status is not None
                       and probe.status.attempt == 2, what='the status')


def test_plant_start_waits_for_every_controller(ros):
    """A plant that does not see three controllers' topics refuses to start, saying so."""
    harness, plant, probe = start_plant(ros, overrides=())
    announce(harness, probe, 1, plant)
    assert reset(harness, probe.plant_reset).success
    answer = start(harness, probe.plant_start)
    assert not answer.success and 'not yet connected' in answer.message
    assert f'readers of {api.JOINT_STATES} 1 of 3' in answer.message
    assert f'writers of {api.COMMAND} 1 of 3' in answer.message
    assert plant.session.state == api.STATE_READY and not probe.states


def test_plant_steps_in_lock_step_and_matches_the_core(ros):
    """The node integrates a sample only with all three commands, like the core."""
    harness, plant, probe = start_plant(ros)
    announce(harness, probe, 1, plant)
    assert reset(harness, probe.plant_reset).success
    assert start(harness, probe.plant_start).success
    scenario = load_scenario(overrides=SHORT)
    currents = [(0.1 * (k + 1), -0.05 * k, 0.2) for k in range(5)]
    for k, u in enumerate(currents):
        harness.spin_until(lambda: len(probe.states) == k + 1, what=f'state {k}')
        stamp = scenario.timing.stamp_ns(k)
        probe.command(stamp, ['x1'], [u[0]])
        probe.command(stamp, ['x2'], [u[1]])
        # Two commands in: the plant must still wait for the third.
        for _ in range(20):
            harness.executor.spin_once(timeout_sec=0.005)
        assert len(probe.states) == k + 1
        probe.command(stamp, ['y'], [u[2]])
    harness.spin_until(lambda: probe.state() == api.STATE_DONE, what='the trial to end')
    core = GantryPlant(scenario.plant, scenario.timing)
    core.reset(1)
    for k, msg in enumerate(probe.states):
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == \
            scenario.timing.stamp_ns(k)
        assert list(msg.name) == list(api.AXES)
        meas = core.measure()
        assert tuple(msg.position) == meas.position  # bit-identical to the core
        assert tuple(msg.velocity) == meas.velocity
        core.step(currents[k])
    assert tuple(plant.plant.state) == core.state
    # Done: one record of the trial, row k = what the plant published and applied.
    # This plant's record: a domain is claimed per test, but a latched record of another
    # graph on the machine once reached this probe while the fault loop ran beside the suite.
    harness.spin_until(lambda: own(probe.plant_records, plant.instance), what='the plant record')
    record = own(probe.plant_records, plant.instance)[0]
    assert (record.trial, record.attempt, record.instance) == (1, 1, plant.instance)
    table = plant_record_from_message(record, 'test')
    assert table.fields == api.PLANT_RECORD_FIELDS
    for k, msg in enumerate(probe.states):
        assert table.data[k].tolist() == [1.0, 1.0, k, *msg.position, *msg.velocity,
                                          *msg.effort, *currents[k]]


def running_plant(ros):
    """Return (harness, plant, probe, Ts in ns) with trial 1 running at sample 0."""
    harness, plant, probe = start_plant(ros)
    announce(harness, probe, 1, plant)
    assert reset(harness, probe.plant_reset).success
    assert start(harness, probe.plant_start).success
    harness.spin_until(lambda: len(probe.states) == 1, what='state 0')
    return harness, plant, probe, load_scenario(overrides=SHORT).timing.sample_time_ns


@pytest.mark.parametrize('stamp_in_ts, names, efforts, reason', [
    (0, ['x1'], [math.nan], 'non_finite'),
    (0, ['x2'], [math.inf], 'non_finite'),
    (0, ['z'], [0.0], 'unknown_axis'),
    (1.0, ['x1'], [0.0], 'future_stamp'),
    (0.5, ['x1'], [0.0], 'off_grid_stamp'),
    (0, ['x1', 'x2'], [0.0, 0.0], 'malformed'),
])
def test_a_refused_command_aborts_the_trial_with_zero_force(ros, stamp_in_ts, names, efforts,
                                                            reason):
    """NaN, unknown axis, bad stamps, malformed arrays: refused, counted, trial aborted."""
    harness, plant, probe, ts = running_plant(ros)
    probe.command(int(stamp_in_ts * ts), names, efforts)
    harness.spin_until(lambda: probe.state() == api.STATE_ABORTED, what='the abort')
    assert {k: v for k, v in plant.gate.rejected.items() if v} == {reason: 1}
    assert probe.status.rejected_commands == 1 and probe.status.rejected[reason] == 1
    assert 'command rejected' in probe.status.reason
    assert plant.plant.applied_force == (0.0, 0.0, 0.0) and plant.plant.sample == 0


def test_a_conflicting_command_aborts_and_a_redelivery_is_dropped(ros):
    """The same command twice is a counted redelivery; another value for it aborts."""
    harness, plant, probe, ts = running_plant(ros)
    probe.command(0, ['x1'], [0.5])
    probe.command(0, ['x1'], [0.5])
    harness.spin_until(lambda: plant.gate.redeliveries == 1, what='the redelivery')
    assert probe.state() == api.STATE_RUNNING and sum(plant.gate.rejected.values()) == 0
    probe.command(0, ['x1'], [0.7])
    harness.spin_until(lambda: probe.state() == api.STATE_ABORTED, what='the abort')
    assert plant.gate.rejected['conflict'] == 1
    assert 'conflicting command for sample 0: 0.7 after 0.5' in probe.status.reason


def test_an_abort_request_stops_the_running_trial_only(ros):
    """A request on /gantry/abort_request aborts a running trial, with its reason."""
    harness, plant, probe = start_plant(ros)
    abort_pub = probe.create_publisher(String, api.ABORT_REQUEST, sample_qos())
    harness.spin_until(lambda: abort_pub.get_subscription_count() >= 1, what='abort topic')
    abort_pub.publish(String(data='probe: not running yet'))
    announce(harness, probe, 1, plant)
    assert reset(harness, probe.plant_reset).success
    harness.spin_until(lambda: probe.state() == api.STATE_READY, what='ready')
    assert start(harness, probe.plant_start).success
    abort_pub.publish(String(data='probe: corrupt data'))
    harness.spin_until(lambda: probe.state() == api.STATE_ABORTED, what='the abort')
    assert 'abort requested: probe: corrupt data' in probe.status.reason


def test_the_plant_reports_an_instance_id_of_its_own(ros):
    """Two plant nodes report different instance ids (a restart is told apart)."""
    harness, plant, probe = start_plant(ros)
    harness.spin_until(lambda: probe.status is not None, what='the status')
    first = probe.status.instance
    assert first == plant.instance and len(first) == 12
    other = PlantNode(context=harness.context)
    try:
        assert other.instance != first
    finally:
        other.destroy_node()


def test_plant_watchdog_aborts_with_zero_force(ros):
    """No command for longer than the watchdog: zero force, aborted, reason given."""
    harness, plant, probe = start_plant(ros, ONE_CONTROLLER + ['watchdog_timeout:=0.2'])
    announce(harness, probe, 1, plant)
    assert reset(harness, probe.plant_reset).success
    assert start(harness, probe.plant_start).success
    harness.spin_until(lambda: len(probe.states) == 1, what='state 0')
    probe.command(0, ['x1'], [1.0])
    harness.spin_until(lambda: probe.state() == api.STATE_ABORTED, timeout=5.0,
                       what='the watchdog abort')
    assert 'x2, y' in probe.status.reason and 'sample 0' in probe.status.reason
    assert plant.plant.applied_force == (0.0, 0.0, 0.0)
    # After an abort the plant can be reset for the next attempt.
    announce(harness, probe, 1, plant, attempt=2)
    assert reset(harness, probe.plant_reset, attempt=2).success


def start_controller(ros, overrides=(), live_diagnostics=False):
    """Return (harness, x1 controller node, probe) with topics matched."""
    harness = ros(SHORT + list(overrides))
    node = harness.add(ControllerNode(
        api.controller_node('x1'), context=harness.context,
        parameter_overrides=[Parameter('live_diagnostics', value=live_diagnostics)]))
    probe = harness.add(Probe(context=harness.context))
    harness.spin_until(lambda: probe.memory_pub.get_subscription_count() >= 1
                       and node.connected() is None, what='controller and probe to match')
    return harness, node, probe


TRAJECTORY_R = [0.001 * (k + 1) for k in range(5)]
TRAJECTORY_R_DOT = [0.01 * (k + 2) for k in range(5)]
"""The test's reference: distinct values per sample, so a mixed-up k shows."""


def offer(harness, probe, node, memory: LearningMemory, text: str | None = None,
          attempt: int = 1) -> None:
    """Announce the memory's trial, publish the reference and the memory document."""
    probe.trajectory_pub.publish(trajectory_message(
        np.arange(5, dtype=np.int64) * 10**6, np.array(TRAJECTORY_R),
        np.array(TRAJECTORY_R_DOT)))
    probe.trial_pub.publish(announcement_message(AttemptId(memory.trial, attempt)))
    probe.memory_pub.publish(String(data=text if text is not None else encode_memory(memory)))
    harness.spin_until(lambda: node.runtime.announced == AttemptId(memory.trial, attempt)
                       and node.runtime.reference is not None
                       and (node.runtime.offered is not None
                            or node.runtime.offer_error is not None), what='the offer')


def test_controller_reset_refused_until_connected_to_the_plant(ros):
    """A controller that does not yet see the plant's topics refuses reset, saying so."""
    harness = ros(SHORT)
    node = harness.add(ControllerNode(api.controller_node('x1'), context=harness.context))
    answer = node._on_reset(Reset.Request(trial=1, attempt=1), Reset.Response())
    assert not answer.success and 'not yet connected' in answer.message
    assert api.JOINT_STATES in answer.message and api.COMMAND in answer.message


def test_controller_reset_refusals_and_success(ros):
    """Reset refuses without a trial, without memory, with a bad or mismatched one."""
    harness, node, probe = start_controller(ros)
    scenario = load_scenario(overrides=SHORT)
    fingerprint = scenario.learning_fingerprint()
    answer = reset(harness, probe.x1_reset)
    assert not answer.success and 'but no trial is announced here' in answer.message
    good = LearningMemory(2, np.full((5, 3), 0.25), fingerprint)
    document = json.loads(encode_memory(good))
    document['axes']['x1'][3] = 9.0  # tampered: the checksum no longer matches
    offer(harness, probe, node, good, json.dumps(document))
    answer = reset(harness, probe.x1_reset, trial=2)
    assert not answer.success and 'checksum' in answer.message
    offer(harness, probe, node, LearningMemory(2, np.zeros((4, 3)), fingerprint))
    answer = reset(harness, probe.x1_reset, trial=2)
    assert not answer.success and '4 samples, expected 5' in answer.message
    probe.trial_pub.publish(announcement_message(AttemptId(3)))
    harness.spin_until(lambda: node.runtime.announced == AttemptId(3), what='trial 3')
    answer = reset(harness, probe.x1_reset, trial=3)
    assert not answer.success and 'for trial 2, not 3' in answer.message
    offer(harness, probe, node, good)
    answer = reset(harness, probe.x1_reset, trial=2)
    assert answer.success, answer.message
    assert (answer.trial, answer.attempt, answer.instance) == (2, 1, node.runtime.instance)


def test_controller_publishes_the_law_output_for_each_sample(ros):
    """A state of sample 0 gives one command, the law's u with the trajectory's r(0)."""
    harness, node, probe = start_controller(ros, live_diagnostics=True)
    scenario = load_scenario(overrides=SHORT)
    memory = LearningMemory(1, np.full((5, 3), 0.125), scenario.learning_fingerprint())
    offer(harness, probe, node, memory)
    assert reset(harness, probe.x1_reset).success
    probe.state_pub.publish(STATE.encode(0, (0.01, 0.5, 0.5), (0.02, 0.0, 0.0), (0.0,) * 3))
    harness.spin_until(lambda: probe.commands and probe.diagnostics, what='the command')
    law = GIST.axis_controller(scenario.law_gains, 0, scenario.timing.sample_time)
    expected = law.step(0.01, 0.02, TRAJECTORY_R[0], TRAJECTORY_R_DOT[0], 0.125)
    assert list(probe.commands[0].name) == ['x1']
    assert probe.commands[0].effort[0] == expected.u
    diagnostics = probe.diagnostics[0]
    assert diagnostics.axis == 'x1' and diagnostics.header.stamp.sec == 0
    assert tuple(getattr(diagnostics, f) for f in api.DIAGNOSTIC_FIELDS) == tuple(expected)
    # A sample beyond the trial produces nothing.
    probe.state_pub.publish(STATE.encode(5 * 10**6, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3))
    harness.spin_until(lambda: node.runtime.ignored >= 1, what='the ignored sample')
    assert len(probe.commands) == 1


def test_controller_sends_its_record_once_the_trial_is_complete(ros):
    """After sample N-1 one record: what it measured, used and sent at every sample."""
    harness, node, probe = start_controller(ros)
    scenario = load_scenario(overrides=SHORT)
    memory = LearningMemory(1, np.full((5, 3), -0.25), scenario.learning_fingerprint())
    offer(harness, probe, node, memory)
    assert reset(harness, probe.x1_reset).success
    law = GIST.axis_controller(scenario.law_gains, 0, scenario.timing.sample_time)
    expected = []
    for k in range(5):
        y, y_dot = 0.001 * k, 0.003 * k
        probe.state_pub.publish(STATE.encode(k * 10**6, (y, 0.0, 0.0), (y_dot, 0.0, 0.0),
                                             (0.0,) * 3))
        expected.append((1.0, 1.0, k, y, y_dot, TRAJECTORY_R[k], TRAJECTORY_R_DOT[k],
                         *law.step(y, y_dot, TRAJECTORY_R[k], TRAJECTORY_R_DOT[k], -0.25)))
        harness.spin_until(lambda: len(probe.commands) == k + 1, what=f'command {k}')
    harness.spin_until(lambda: own(probe.records, node.runtime.instance), what='the record')
    record = own(probe.records, node.runtime.instance)[0]
    assert (record.axis, record.trial, record.attempt) == ('x1', 1, 1)
    assert record.law == GIST.name and record.instance == node.runtime.instance
    table = controller_record_from_message(record, 'test')
    assert table.fields == api.CONTROLLER_RECORD_FIELDS
    assert table.data.tolist() == [list(map(float, row)) for row in expected]
    assert not probe.diagnostics  # live_diagnostics is off by default


def test_controller_gains_change_between_trials_only(ros):
    """A gain change is validated at once, but applied at the next reset."""
    harness, node, probe = start_controller(ros)
    results = node.set_parameters([Parameter('controller.k1', value=0.5)])
    assert results[0].successful
    assert node.runtime.gains.k1 == 0.1 and node.runtime.pending_gains.k1 == 0.5
    for bad in (-1.0, 0.0):  # -1 is outside the descriptor's range, 0 fails lam > 0
        results = node.set_parameters([Parameter('controller.lam', value=bad)])
        assert not results[0].successful, bad
    assert node.runtime.pending_gains.lam == 5.0
    scenario = load_scenario(overrides=SHORT)
    offer(harness, probe, node, LearningMemory.zeros(5, scenario.learning_fingerprint()))
    assert reset(harness, probe.x1_reset).success
    assert node.runtime.gains.k1 == 0.5


def publish_status(probe, state: str, trial: int, attempt: int) -> None:
    """Publish a plant status for an attempt, as the plant does."""
    from gantry_common.messages import status_to_message
    probe.status_pub.publish(status_to_message(TrialStatus(
        state=state, trial=trial, attempt=attempt, instance='a', reason='test')))


def test_controller_stops_when_the_plant_aborts(ros):
    """An aborted status of its attempt ends the controller's trial; a stale one does not."""
    harness, node, probe = start_controller(ros)
    scenario = load_scenario(overrides=SHORT)
    memory = LearningMemory.zeros(5, scenario.learning_fingerprint())
    offer(harness, probe, node, memory, attempt=2)
    assert reset(harness, probe.x1_reset, attempt=2).success
    assert reset(harness, probe.x1_reset, attempt=2).success  # again before sample 0: fresh
    probe.state_pub.publish(STATE.encode(0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3))
    harness.spin_until(lambda: probe.commands, what='the command of sample 0')
    answer = reset(harness, probe.x1_reset, attempt=2)
    assert not answer.success and 'running' in answer.message
    publish_status(probe, api.STATE_ABORTED, 1, 1)  # an earlier attempt's, arriving late
    harness.spin_until(lambda: node.runtime.stale == 1, what='the stale status')
    assert node.runtime.running
    publish_status(probe, api.STATE_ABORTED, 1, 2)
    harness.spin_until(lambda: not node.runtime.running, what='the controller to stop')
    assert reset(harness, probe.x1_reset, attempt=2).success


def test_a_reset_for_another_attempt_wins_over_a_stale_trial(ros):
    """A controller that missed the abort catches up: the new attempt's reset is accepted."""
    harness, node, probe = start_controller(ros)
    scenario = load_scenario(overrides=SHORT)
    memory = LearningMemory.zeros(5, scenario.learning_fingerprint())
    offer(harness, probe, node, memory)
    assert reset(harness, probe.x1_reset).success
    probe.state_pub.publish(STATE.encode(0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3))
    harness.spin_until(lambda: probe.commands, what='the command of sample 0')
    offer(harness, probe, node, memory, attempt=2)
    answer = reset(harness, probe.x1_reset, attempt=2)
    assert answer.success and answer.message.startswith('trial 1 attempt 2: x1 ready')
    assert 'trial 1 attempt 1 (sample 1) was stopped' in answer.message
    assert node.runtime.running and node.runtime.next_sample == 0


def test_controller_refuses_a_boolean_axis(ros):
    """An unquoted y reaches the node as a boolean; the error says how to quote it."""
    from gantry_common.spec import ConfigError
    harness = ros(SHORT)
    with pytest.raises(ConfigError, match='quote'):
        ControllerNode('gist_controller_bad', context=harness.context,
                       parameter_overrides=[Parameter('axis', value=True)])


def test_controller_runs_the_law_it_is_given(ros):
    """controller.law picks the law and its gain block; an unknown law names the known ones."""
    from gantry_common.spec import ConfigError
    harness = ros(SHORT)
    node = harness.add(ControllerNode(
        'gist_controller_pid', context=harness.context,
        parameter_overrides=[Parameter('axis', value='x2'),
                             Parameter('controller.law', value='pid')]))
    assert node.runtime.law.name == 'pid' and node.has_parameter('pid.bandwidth')
    assert not node.has_parameter('controller.k1')  # the GIST block is not this law's
    assert node.set_parameters([Parameter('pid.bandwidth', value=40.0)])[0].successful
    assert node.runtime.pending_gains.bandwidth == 40.0
    assert not node.set_parameters([Parameter('pid.bandwidth', value=0.0)])[0].successful
    assert not node.set_parameters([Parameter('controller.law', value='st')])[0].successful
    with pytest.raises(ConfigError, match="'nope': unknown law; known: gist, st"):
        ControllerNode('gist_controller_bad', context=harness.context,
                       parameter_overrides=[Parameter('axis', value='x1'),
                                            Parameter('controller.law', value='nope')])


REALTIME = ['timing.mode:=wall', 'timing.realtime:=true', 'timing.realtime_priority:=42']


def test_the_realtime_parameters_reach_the_plant_and_the_controllers(ros):
    """The request comes from timing.realtime*; lock-step and the one-process executor ask none."""
    from gantry_common.realtime import RealtimeRequest
    cpu = min(os.sched_getaffinity(0))
    harness = ros(SHORT + REALTIME + [f"timing.realtime_cpus:='{cpu}'"])
    asked = RealtimeRequest(42, frozenset({cpu}))
    plant = harness.add(PlantNode(context=harness.context))
    controller = harness.add(ControllerNode('gist_controller_rt', context=harness.context,
                                            parameter_overrides=[Parameter('axis', value='x1')]))
    shared = harness.add(ControllerNode('gist_controller_shared', realtime_thread=False,
                                        context=harness.context,
                                        parameter_overrides=[Parameter('axis', value='x2')]))
    assert plant._realtime.request == asked and controller._realtime.request == asked
    assert shared._realtime.request is None
    lockstep = ros(SHORT + ['timing.realtime:=true'])
    assert PlantNode(context=lockstep.context)._realtime.request is None


def test_the_pacer_thread_asks_for_real_time_for_itself(ros):
    """A wall-clock trial's pacer applies the request in its own thread, not the executor's."""
    harness, plant, probe = start_plant(ros, ONE_CONTROLLER + REALTIME)
    seen = []
    apply = plant._realtime.apply

    def apply_and_read() -> list:
        refusals = apply()
        seen.append((threading.get_native_id(), os.sched_getscheduler(0), refusals))
        return refusals

    plant._realtime.apply = apply_and_read
    announce(harness, probe, 1, plant)
    assert reset(harness, probe.plant_reset).success
    assert start(harness, probe.plant_start).success
    harness.spin_until(lambda: seen, what='the pacer to ask for real time')
    ((thread, policy, refusals),) = seen
    assert thread != threading.get_native_id()
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # the executor's thread keeps its own
    assert policy == (os.SCHED_FIFO if not refusals else os.SCHED_OTHER)
    assert not any('SCHED_FIFO' in r for r in refusals) or 'rtprio limit' in refusals[0]
