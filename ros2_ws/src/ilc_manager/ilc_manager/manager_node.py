"""
The ``ilc_manager`` node: owns the learning memory and runs the trials.

Per trial i it announces i on /gantry/trial and hands m_i to the controllers on
/gantry/memory (both reliable, transient-local), resets the plant and the three
controllers, starts the trial, records every sample, and afterwards stores m_{i+1},
scores the trial (Table II), writes the results folder and a rosbag, and publishes the
summary. The sequence is driven from outside the callbacks (:class:`ExperimentDriver`):
callbacks only record, and every service call is ``call_async`` with a deadline.

Integrity: before each attempt the graph is checked for foreign publishers on the
guarded topics; during it every sample is checked against what was recorded (a
redelivery is dropped, a conflict stops the attempt); after it the record must be
complete, finite and consistent, the plant must have refused no command, and the graph
must still be clean. An attempt that fails any of these is aborted, listed in
summary.json and run again from the same m_i; nothing of it is stored.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Callable

from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import String, UInt32
from std_srvs.srv import Trigger

from gantry_common import interface as api
from gantry_common.cdr import JointStateLayout
from gantry_common.integrity import CONFLICT, NEW, SampleLedger, foreign_publishers
from gantry_common.messages import status_values
from gantry_common.node_main import run_node
from gantry_sim.plant import PlantParams
from gantry_common.node_main import declare_node_options
from gantry_common.qos import latched_qos, sample_qos
from gantry_sim.reference import ReferenceParams
from gantry_common.ros_params import declare_record, read_record
from gantry_common.spec import ConfigError
from gantry_common.timing import Timing
from gist_controller.law import AxisOutput, ControllerGains
from gist_controller.memory import LearningMemory, encode_memory
from ilc_manager.scenario import Scenario
from gantry_experiments.supervisor import BAG_STORAGES
from ilc_manager.learning import LearningOptions
from ilc_manager.learning import next_memory as shape_next_memory
from ilc_manager.memory import InvalidMemory
from ilc_manager.results import ResultsError, open_results, progress_line, trial_entry
from ilc_manager.trial import TrialRecord, TrialRecorder


BAG_TOPICS = (
    (api.JOINT_STATES, 'sensor_msgs/msg/JointState', 'reliable'),
    (api.REFERENCE, 'sensor_msgs/msg/JointState', 'reliable'),
    (api.COMMAND, 'sensor_msgs/msg/JointState', 'reliable'),
    *((api.diagnostics_topic(a), 'sensor_msgs/msg/JointState', 'reliable') for a in api.AXES),
    (api.TRIAL_STATUS, 'diagnostic_msgs/msg/DiagnosticStatus', 'transient_local'),
    (api.TRIAL_SUMMARY, 'std_msgs/msg/String', 'transient_local'),
)


POLL_PERIOD = 0.1
"""Longest spin slice of the driver between two checks of what it waits for [s]."""
PLANT_ANSWER_TIMEOUT = 0.5
"""How long a silent plant has to answer its status service before it counts as gone [s]."""
RETRY_PERIOD = 0.02
"""Pause before retrying a refused reset while latched data travels [s]."""


MANAGER_OPTIONS = {
    'trials': (8, 'Number of trials to run, then exit'),
    'output_dir': ('', 'Results folder (new or empty); required'),
    'bag_storage': ('mcap', 'Rosbag per trial: ' + ', '.join(BAG_STORAGES)),
    'startup_timeout': (30.0, 'Wait this long for the other nodes [s]'),
    'service_timeout': (10.0, 'Deadline of each reset/start exchange [s]'),
    'trial_timeout': (120.0, 'Deadline of one trial [s, wall clock]'),
    'plant_timeout': (1.0, 'No new sample and no abort for this long during a trial: '
                      'ask the plant; no answer means it is gone [s, wall clock]'),
    'max_attempts': (3, 'Attempts per trial when the plant aborts it'),
    'recovery_timeout': (30.0, 'After an abort, wait this long for the graph to be '
                         'whole again [s]'),
    'foreign_timeout': (5.0, 'Before an attempt, wait this long for foreign '
                        'publishers to leave the graph, then fail [s]'),
    'discovery_settle': (3.0, 'Give DDS discovery this long to reveal every publisher '
                         'before the first attempt (counted from start-up) and after an '
                         'aborted one: a participant that was there first can take one '
                         'announcement period (3 s in Fast DDS) to be seen [s]'),
    'resume': (False, 'Complete an unfinished run in output_dir'),
}
"""The manager's run options: name -> (default, description); all read-only."""


class TrialFailed(RuntimeError):
    """A trial could not be run or completed; the message says why."""


class AttemptAborted(TrialFailed):
    """
    One attempt of a trial was aborted or found unfit to keep; it may be run again.

    The plant aborted it (watchdog, safety envelope, a refused command, an abort
    request), the plant stopped or was restarted, or its data failed the integrity
    checks.
    """


class ForeignPublishers(TrialFailed):
    """Nodes outside the expected graph publish on its topics; no trial may run."""


class ManagerNode(Node):
    """Topics, services and recording of the manager; the sequence is in the driver."""

    def __init__(self, **kwargs) -> None:
        """Declare parameters (the whole scenario and the run options) and open the API."""
        super().__init__(api.MANAGER_NODE, **kwargs)
        declare_node_options(self)
        for name, (default, text) in MANAGER_OPTIONS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=text,
                                                                      read_only=True))
        declare_record(self, Timing, '')
        declare_record(self, ReferenceParams, 'reference')
        declare_record(self, PlantParams, 'plant')
        declare_record(self, ControllerGains, 'controller')
        declare_record(self, LearningOptions, 'learning')
        self.scenario = Scenario(
            timing=read_record(self, Timing, ''),
            reference=read_record(self, ReferenceParams, 'reference'),
            plant=read_record(self, PlantParams, 'plant'),
            controller=read_record(self, ControllerGains, 'controller'),
            learning=read_record(self, LearningOptions, 'learning'))
        self.options = {name: self.get_parameter(name).value for name in MANAGER_OPTIONS}
        if self.options['bag_storage'] not in BAG_STORAGES:
            raise ConfigError(f'bag_storage = {self.options["bag_storage"]!r}: must be one '
                              f'of {", ".join(BAG_STORAGES)}')
        if int(self.options['trials']) < 1:
            raise ConfigError('trials must be at least 1')
        if not self.options['output_dir']:
            raise ConfigError('output_dir is not set (-p output_dir:=DIR)')

        self.trial_pub = self.create_publisher(UInt32, api.TRIAL, latched_qos())
        self.memory_pub = self.create_publisher(String, api.MEMORY, latched_qos())
        self.summary_pub = self.create_publisher(String, api.TRIAL_SUMMARY, latched_qos())
        self.abort_pub = self.create_publisher(String, api.ABORT_REQUEST, sample_qos())
        self.plant_reset = self.create_client(Trigger, api.reset_service(api.PLANT_NODE))
        self.plant_start = self.create_client(Trigger, api.START_TRIAL)
        self.plant_status_client = self.create_client(Trigger, api.PLANT_STATUS)
        self.controller_resets = [
            self.create_client(Trigger, api.reset_service(api.controller_node(a)))
            for a in api.AXES]
        self.started = time.monotonic()
        self.plant_status: DiagnosticStatus | None = None
        self.failure = ''
        """Why the experiment failed, once it has (empty while it has not)."""
        self.wakeup: Future | None = None
        self.samples_seen = 0
        self.recorder: TrialRecorder | None = None
        self.ledger = SampleLedger()
        self.bag_buffer: list[tuple[str, int, bytes]] = []
        self._state_layout = JointStateLayout(api.AXES, 3, 3, 3)
        self._reference_layout = JointStateLayout(api.AXES, 3, 3)
        self._command_layouts = [JointStateLayout((a,), 0, 0, 1) for a in api.AXES]
        self._diag_layout = JointStateLayout(api.DIAGNOSTIC_FIELDS, len(api.DIAGNOSTIC_FIELDS))
        self.create_subscription(JointState, api.JOINT_STATES, self._on_state, sample_qos(),
                                 raw=True)
        self.create_subscription(JointState, api.REFERENCE, self._on_reference, sample_qos(),
                                 raw=True)
        self.create_subscription(JointState, api.COMMAND, self._on_command, sample_qos(),
                                 raw=True)
        self.create_subscription(DiagnosticStatus, api.TRIAL_STATUS, self._on_status,
                                 latched_qos())
        for j, axis in enumerate(api.AXES):
            topic = api.diagnostics_topic(axis)
            self.create_subscription(
                JointState, topic, lambda data, j=j, topic=topic: self._on_diag(j, topic, data),
                sample_qos(), raw=True)

    # Recording callbacks: they only store, never call a service ------------------------
    # Samples arrive raw (CDR): decoded with fixed layouts, kept as bytes for the bag.

    def begin_recording(self, trial: int) -> None:
        """Record a new attempt of ``trial`` from its first sample, with nothing seen."""
        self.recorder = TrialRecorder(trial, self.scenario.timing.samples_per_trial)
        self.recorder.expect_commands()
        self.ledger = SampleLedger()
        self.bag_buffer = []

    def _fault(self, reason: str) -> None:
        """Note corrupt data and ask the plant to stop the attempt (once per reason)."""
        if self.recorder is None:
            return
        first = not self.recorder.conflicts
        self.recorder.add_conflict(reason)
        if first:
            self.get_logger().error(f'trial {self.recorder.trial}: {reason}')
            self.abort_pub.publish(String(data=f'{api.MANAGER_NODE}: {reason}'))
            self.wake()

    def _accept(self, topic: str, key: object, data: bytes, layout: JointStateLayout):
        """Return (k, decoded) for a sample seen the first time, else None."""
        if self.recorder is None:
            return None
        decoded = layout.decode(data)
        if decoded is None:
            self._fault(f'malformed message on {topic}')
            return None
        k = self.scenario.timing.sample_of(decoded[0])
        if k is None or not 0 <= k < self.recorder.samples:
            return None
        verdict = self.ledger.offer(key, k, bytes(data))
        if verdict == CONFLICT:
            self._fault(f'conflicting {topic} for sample {k}')
        if verdict != NEW:
            return None
        self.bag_buffer.append((topic, decoded[0], data))
        return k, decoded

    def _on_state(self, data: bytes) -> None:
        accepted = self._accept(api.JOINT_STATES, api.JOINT_STATES, data, self._state_layout)
        if accepted is not None:
            k, (_, position, velocity, _) = accepted
            self.samples_seen += 1
            self.recorder.add_state(k, self.scenario.timing.time_of(k), position, velocity)

    def _on_reference(self, data: bytes) -> None:
        accepted = self._accept(api.REFERENCE, api.REFERENCE, data, self._reference_layout)
        if accepted is not None:
            # Every axis has the same reference; take the first.
            k, (_, r, r_dot, _) = accepted
            if not r[0] == r[1] == r[2] or not r_dot[0] == r_dot[1] == r_dot[2]:
                self._fault(f'reference of sample {k} differs between the axes')
            self.recorder.add_reference(k, r[0], r_dot[0])

    def _on_command(self, data: bytes) -> None:
        if self.recorder is None:
            return
        for j, layout in enumerate(self._command_layouts):
            if layout.decode(data) is not None:
                accepted = self._accept(api.COMMAND, (api.COMMAND, j), data, layout)
                if accepted is not None:
                    k, (_, _, _, effort) = accepted
                    self.recorder.add_command(k, j, effort[0])
                return
        self._fault(f'malformed message on {api.COMMAND}')

    def _on_diag(self, axis: int, topic: str, data: bytes) -> None:
        accepted = self._accept(topic, topic, data, self._diag_layout)
        if accepted is not None:
            k, (_, values, _, _) = accepted
            self.recorder.add_output(k, axis, AxisOutput(*values))

    def foreign(self) -> list[str]:
        """Return the foreign publishers on the guarded topics (graph introspection)."""
        observed = {topic: [(i.node_name, i.node_namespace)
                            for i in self.get_publishers_info_by_topic(topic)]
                    for topic in api.expected_publishers()}
        return foreign_publishers(observed)

    def _on_status(self, msg: DiagnosticStatus) -> None:
        self.plant_status = msg
        self.wake()

    def wake(self) -> None:
        """End the driver's current spin slice: something it waits for may have changed."""
        if self.wakeup is not None and not self.wakeup.done():
            self.wakeup.set_result(True)


class ExperimentDriver:
    """Run the trials of a :class:`ManagerNode` by spinning an executor from outside."""

    def __init__(self, node: ManagerNode, executor, out: Path,
                 log: Callable[[str], None] = print,
                 stop_requested: Callable[[], bool] = lambda: False) -> None:
        """Prepare the results folder; the node must already be added to ``executor``."""
        self.stop_requested = stop_requested
        self.node = node
        self.executor = executor
        self.scenario = node.scenario
        self.trials = int(node.options['trials'])
        self.folder, self.first_memory = open_results(out, self.scenario, 'graph', self.trials,
                                                      bool(node.options['resume']))
        self.log = log
        self.fingerprint = self.scenario.learning_fingerprint()

    def spin_until(self, condition: Callable[[], bool], timeout: float, what: str,
                   poll: float = POLL_PERIOD) -> None:
        """
        Spin until ``condition()`` holds; raise TrialFailed after ``timeout`` seconds.

        The executor spins in slices of at most ``poll`` seconds, ended early when a
        callback completes the node's wake-up future, so it runs its own loop (fast with
        the EventsExecutor) instead of returning to Python after every callback.
        """
        deadline = time.monotonic() + timeout
        while not condition():
            if self.stop_requested():
                raise KeyboardInterrupt
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TrialFailed(f'timed out after {timeout} s waiting for {what}')
            self.node.wakeup = Future()
            self.executor.spin_until_future_complete(self.node.wakeup,
                                                     timeout_sec=min(poll, remaining))

    def call(self, client, what: str) -> Trigger.Response:
        """Call a Trigger service asynchronously and wait for the answer with a deadline."""
        timeout = float(self.node.options['service_timeout'])
        future = client.call_async(Trigger.Request())
        future.add_done_callback(lambda _: self.node.wake())
        self.spin_until(future.done, timeout, f'the answer of {what}')
        if future.exception() is not None:
            raise TrialFailed(f'{what} failed: {future.exception()}')
        return future.result()

    def wait_for_graph(self) -> None:
        """Wait for every service and for every node to subscribe to the manager's topics."""
        timeout = float(self.node.options['startup_timeout'])
        clients = [self.node.plant_reset, self.node.plant_start, self.node.plant_status_client,
                   *self.node.controller_resets]
        self.spin_until(lambda: all(c.service_is_ready() for c in clients), timeout,
                        'the reset and start services of the plant and the controllers')
        node = self.node
        expected_subscribers = {api.TRIAL: 4, api.MEMORY: 3, api.JOINT_STATES: 4,
                                api.REFERENCE: 4, api.COMMAND: 2}
        expected_publishers = {api.JOINT_STATES: 1, api.REFERENCE: 1, api.COMMAND: 3,
                               **{api.diagnostics_topic(a): 1 for a in api.AXES}}

        def matched() -> bool:
            return (all(node.count_subscribers(t) >= n for t, n in expected_subscribers.items())
                    and all(node.count_publishers(t) >= n
                            for t, n in expected_publishers.items()))

        self.spin_until(matched, timeout, 'every node to join the topics of the graph')

    def reset_all(self, trial: int, timeout: float | None = None) -> None:
        """
        Reset plant and controllers for ``trial``; retry until ``timeout``.

        A refusal is retried while the latched trial and memory may still be in flight,
        and a missing or unanswered server while a restarted node may still be coming up.
        """
        if timeout is None:
            timeout = float(self.node.options['service_timeout'])
        pending = [('plant', self.node.plant_reset)] + [
            (f'controller {a}', c) for a, c in zip(api.AXES, self.node.controller_resets)]
        deadline = time.monotonic() + timeout
        while pending:
            name, client = pending[0]
            response, why = None, 'its reset service is not available'
            if client.service_is_ready():
                try:
                    response = self.call(client, f'{name} reset')
                    why = response.message
                except TrialFailed as exc:  # no answer: the server may be restarting
                    why = str(exc)
            retry_at = time.monotonic() + RETRY_PERIOD
            if response is not None and response.success:
                pending.pop(0)
                continue
            if time.monotonic() > deadline:
                raise TrialFailed(f'{name} refused reset for trial {trial}: {why}')
            self.spin_until(lambda: time.monotonic() >= retry_at, timeout, 'a reset retry',
                            poll=RETRY_PERIOD)

    def ask_plant(self, trial: int, silent_for: float) -> dict:
        """Return the plant's status from its status service; AttemptAborted if it is gone."""
        timeout = PLANT_ANSWER_TIMEOUT
        future = self.node.plant_status_client.call_async(Trigger.Request())
        future.add_done_callback(lambda _: self.node.wake())
        try:
            self.spin_until(future.done, timeout, 'the plant status')
        except TrialFailed:
            raise AttemptAborted(
                f'trial {trial}: the plant {api.PLANT_NODE} stopped (no sample for '
                f'{silent_for} s, no abort reported, no answer within {timeout} s); nothing '
                'of this attempt is stored') from None
        try:
            return {k: str(v) for k, v in json.loads(future.result().message).items()}
        except (ValueError, AttributeError):
            return {}

    def settle(self, since: float) -> None:
        """Spin until ``discovery_settle`` seconds have passed since ``since``."""
        until = since + float(self.node.options['discovery_settle'])
        self.spin_until(lambda: time.monotonic() >= until, until - time.monotonic() + 1.0,
                        'discovery to settle')

    def guard(self, trial: int, wait: float) -> None:
        """Raise ForeignPublishers unless the graph is clean within ``wait`` seconds."""
        found: list[str] = []

        def clean() -> bool:
            found[:] = self.node.foreign()
            return not found

        try:
            self.spin_until(clean, wait, 'foreign publishers to leave')
        except TrialFailed:
            raise ForeignPublishers(
                f'trial {trial} not started: nodes outside the expected graph publish on '
                f'its topics (for {wait} s): ' + '; '.join(found)) from None

    def run_trial(self, memory: LearningMemory, reset_timeout: float | None = None
                  ) -> tuple[TrialRecord, dict[str, str]]:
        """
        Run one attempt of trial ``memory.trial`` with feedforward m_i.

        Return its record and the plant's final status values; raise AttemptAborted if
        the attempt was aborted or its data is unfit to keep.
        """
        node = self.node
        trial = memory.trial
        node.recorder = None
        node.trial_pub.publish(UInt32(data=trial))
        node.memory_pub.publish(String(data=encode_memory(memory)))
        self.reset_all(trial, reset_timeout)

        def plant_ready() -> bool:
            values = status_values(node.plant_status) if node.plant_status else {}
            return values.get('trial') == str(trial) and values.get('state') == api.STATE_READY

        # The status topic is ordered: once READY of this reset is in, no status of an
        # earlier attempt can still arrive and be taken for this one.
        self.spin_until(plant_ready, float(node.options['service_timeout']),
                        f'the plant to report ready for trial {trial}')
        instance = status_values(node.plant_status).get(api.STATE_KEY_INSTANCE)
        node.begin_recording(trial)
        response = self.call(node.plant_start, 'plant start_trial')
        if not response.success:
            raise TrialFailed(f'plant refused to start trial {trial}: {response.message}')

        plant_timeout = float(node.options['plant_timeout'])
        progress = [node.samples_seen, time.monotonic()]
        final: dict[str, str] = {}

        def ended(values: dict[str, str]) -> bool:
            if values.get(api.STATE_KEY_INSTANCE) != instance:
                raise AttemptAborted(
                    f'trial {trial}: the plant was restarted during the trial (instance '
                    f'{instance} -> {values.get(api.STATE_KEY_INSTANCE)}); nothing of this '
                    'attempt is stored')
            if values.get('trial') != str(trial):
                return False
            if values.get('state') == api.STATE_ABORTED:
                raise AttemptAborted(f'trial {trial} aborted by the plant: '
                                     f'{values.get("reason", "")}')
            if values.get('state') == api.STATE_DONE:
                final.update(values)
                return True
            return False

        def finished() -> bool:
            if node.recorder.conflicts:
                raise AttemptAborted(f'trial {trial}: ' + '; '.join(node.recorder.problems()))
            if node.plant_status is not None:
                values = status_values(node.plant_status)
                if ended({**values, 'reason': node.plant_status.message}):
                    return True
            now = time.monotonic()
            if node.samples_seen != progress[0]:
                progress[:] = [node.samples_seen, now]
            elif now - progress[1] > plant_timeout:
                # Silent: the status topic can lag when a dead reader is still matched, so
                # ask the plant itself. No answer, another instance, or a plant that is not
                # running this trial all end the attempt; it is never waited out.
                values = self.ask_plant(trial, plant_timeout)
                if ended(values):
                    return True
                if values.get('trial') != str(trial) or values.get('state') != api.STATE_RUNNING:
                    raise AttemptAborted(
                        f'trial {trial}: the plant is not running it (it reports '
                        f'{values.get("state")} for trial {values.get("trial")})')
                progress[:] = [node.samples_seen, time.monotonic()]
            return False

        self.spin_until(finished, float(node.options['trial_timeout']),
                        f'trial {trial} to finish')
        # The manager is not part of the lock-step: let its queues drain.
        try:
            self.spin_until(lambda: node.recorder.missing() == 0, max(plant_timeout, 1.0),
                            f'the last samples of trial {trial}')
        except TrialFailed:
            pass
        problems = node.recorder.problems()
        refused = (int(final.get('rejected_commands', 0))
                   - int(final.get('rejected.not_running', 0)))
        if refused:
            problems.append(f'the plant refused {refused} commands')
        problems += node.foreign()
        if problems:
            raise AttemptAborted(f'trial {trial}: not kept: ' + '; '.join(problems))
        return node.recorder.finish(), final

    def write_bag(self, record: TrialRecord, summary_msg: String) -> None:
        """Write the trial's rosbag from the recorded messages, stamped in sim time."""
        storage = self.node.options['bag_storage']
        if storage == 'none':
            return
        from ilc_manager.bag import TrialBagWriter
        bag_dir = self.folder.root / 'bags'
        bag_dir.mkdir(mode=0o750, exist_ok=True)
        end_ns = self.scenario.timing.stamp_ns(self.scenario.timing.samples_per_trial)
        with TrialBagWriter(bag_dir / f'trial_{record.trial:04d}', storage) as bag:
            for topic, msgtype, qos in BAG_TOPICS:
                bag.add_topic(topic, msgtype, qos)
            # In sample order: the manager's callbacks may have run in another order.
            for topic, stamp_ns, data in sorted(self.node.bag_buffer, key=lambda m: m[1]):
                bag.write(topic, stamp_ns, data, canonical=True)
            if self.node.plant_status is not None:
                bag.write(api.TRIAL_STATUS, end_ns, serialize_message(self.node.plant_status))
            bag.write(api.TRIAL_SUMMARY, end_ns, serialize_message(summary_msg))

    def run(self) -> None:
        """Run every trial, persisting each; raise TrialFailed when a trial cannot be done."""
        self.wait_for_graph()
        self.settle(self.node.started)
        memory = self.first_memory
        attempts = int(self.node.options['max_attempts'])
        start = time.perf_counter()
        while self.folder.trials_done < self.trials:
            trial = memory.trial
            for attempt in range(1, attempts + 1):
                # After an abort a node may be restarting, or a foreign one leaving.
                self.guard(trial, float(self.node.options['foreign_timeout']))
                try:
                    record, final = self.run_trial(
                        memory, None if attempt == 1 else
                        float(self.node.options['recovery_timeout']))
                    break
                except AttemptAborted as exc:
                    self.folder.note_abort(trial, attempt, str(exc))
                    self.log(f'{exc} (attempt {attempt} of {attempts})')
                    if attempt == attempts:
                        raise TrialFailed(f'{exc}; gave up after {attempts} attempts') from None
                    self.settle(time.monotonic())
            next_memory = shape_next_memory(record, memory, self.scenario.learning,
                                            self.scenario.timing, self.fingerprint)
            entry = trial_entry(record, {
                'missed_samples': self.node.recorder.missing(),
                'duplicated_samples': (self.node.recorder.duplicates
                                       + self.node.ledger.redeliveries),
                'rejected_commands': int(final.get('rejected_commands', 0)),
            })
            summary_msg = String(data=json.dumps(entry))
            self.write_bag(record, summary_msg)
            self.folder.add_trial(record, next_memory, entry)  # the trial's commit point
            self.node.summary_pub.publish(summary_msg)
            self.log(progress_line(entry, self.trials, time.perf_counter() - start))
            memory = next_memory
        self.folder.finish()


def run_manager(node: ManagerNode, executor, log: Callable[[str], None] = print,
                stop_requested: Callable[[], bool] = lambda: False) -> int:
    """
    Drive the experiment on an executor that holds ``node``; return the exit status.

    A failure is logged and printed as one line, ``ilc_manager failed: <reason>``, on
    stdout, where gantry-experiment relays it to its console; ``node.failure`` keeps it.
    """
    driver = None

    def fail(status: int, reason: str) -> int:
        node.failure = reason
        node.get_logger().error(reason)
        log(f'{api.MANAGER_FAILURE_PREFIX}{reason}')
        return status

    try:
        driver = ExperimentDriver(node, executor, Path(node.options['output_dir']), log,
                                  stop_requested)
        driver.run()
    except (ResultsError, InvalidMemory) as exc:
        return fail(2, str(exc))
    except TrialFailed as exc:
        if driver is not None:
            driver.folder.finish('failed', str(exc))
        return fail(1, str(exc))
    except KeyboardInterrupt:
        if driver is not None:
            driver.folder.finish('interrupted', 'interrupted')
        raise
    return 0


def main(args: list[str] | None = None) -> int:
    """Run the manager node: the experiment, then exit 0, or non-zero with a reason."""
    return run_node(ManagerNode, args, lambda node, executor, stop: run_manager(
        node, executor, stop_requested=lambda: stop.requested))


if __name__ == '__main__':
    raise SystemExit(main())
