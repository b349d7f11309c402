"""
The graph backend: one attempt of one trial, run on the ROS 2 nodes from the manager.

The trial's sequence, through the manager node's methods (:class:`ManagerNode`, its calls
in :mod:`ilc_manager.graph_calls`): check the graph for foreign publishers, announce the
attempt (trial i and its attempt number), m_i and the reference trajectory (latched), reset
the plant and the three controllers, wait for the plant to be ready, start the trial, wait
for its end and for the whole-trial records of the plant and the controllers, check them
(:mod:`ilc_core.trial_records`), and after the commit write the trial's bag.

Integrity: before each attempt the graph is checked for foreign publishers on the
guarded topics; during it the plant and the controllers check every sample (a
redelivery is dropped, a conflict stops the attempt); after it the records must be
complete, finite and consistent with each other, the plant must have refused no command,
and the graph must still be clean. An attempt that fails any of these raises AttemptAborted, and
:func:`ilc_core.experiment.run_experiment` runs it again; nothing of it is stored.
A plant is told from the one it replaced by the instance id in its status, so a trial that
no live plant runs is never waited out.
"""

from __future__ import annotations

import json
import time

import numpy as np
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from gantry_common import interface as api
from gantry_common.attempt import AttemptId
from gantry_common.files import describe_os_error
from gantry_common.messages import trajectory_message
from gantry_common.qos import latched_qos, sample_qos
from gantry_common.records import RecordTable
from gantry_common.sample_messages import trial_messages
from gantry_common.status import TrialStatus
from gantry_common.wall_figures import summary_fields
from gantry_sim.reference import reference_profile
from gist_controller.memory import LearningMemory
from ilc_core.experiment import Attempt, AttemptAborted, StorageFailed, TrialFailed
from ilc_core.results import BAGS_DIR, ResultsFolder, bag_name
from ilc_core.trial_records import assemble, fill_skipped
from ilc_manager.bag_writer import BagError, TrialBagWriter, partial_path
from ilc_manager.graph_calls import PLANT_UNANSWERED_ASKS, GraphCalls

BAG_TOPICS = (
    (api.JOINT_STATES, 'sensor_msgs/msg/JointState', sample_qos()),
    (api.REFERENCE, 'sensor_msgs/msg/JointState', sample_qos()),
    (api.COMMAND, 'sensor_msgs/msg/JointState', sample_qos()),
    *((api.diagnostics_topic(a), 'gantry_interfaces/msg/AxisDiagnostics', sample_qos())
      for a in api.AXES),
    (api.TRIAL_STATUS, 'gantry_interfaces/msg/TrialStatus', latched_qos()),
    (api.TRIAL_SUMMARY, 'std_msgs/msg/String', latched_qos()),
)
"""The topics of a trial's bag, with their types and the QoS their publishers offer."""


class ForeignPublishers(TrialFailed):
    """Nodes outside the expected graph publish on its topics; no trial may run."""


class GraphBackend:
    """The :class:`~ilc_core.experiment.TrialBackend` of the node graph."""

    def __init__(self, node: GraphCalls) -> None:
        """Run the trials through ``node``, a ManagerNode attached to its executor."""
        self.node = node
        self.scenario = node.scenario
        self.options = node.options
        self.max_attempts = node.options.max_attempts
        self.final_status = None
        self.summary_msg = String()
        self._retrying = False
        self.records: dict[str, RecordTable] = {}
        self.skipped: dict[str, tuple[int, ...]] = {}  # the kept records' skipped samples
        timing = self.scenario.timing
        self.stamps = np.array([timing.stamp_ns(k) for k in range(timing.samples_per_trial)],
                               dtype=np.int64)
        self.r, self.r_dot = reference_profile(self.scenario.reference, timing)
        self.trajectory = trajectory_message(self.stamps, self.r, self.r_dot)

    def prepare(self) -> None:
        """Wait for the other nodes, then give discovery time to show any foreign one."""
        self.node.wait_for_graph()
        self.node.settle()

    def guard(self, trial: int, wait: float) -> None:
        """Raise ForeignPublishers unless the graph is clean within ``wait`` seconds."""
        found: list[str] = []

        def clean() -> bool:
            found[:] = self.node.foreign_publishers()
            return not found

        try:
            self.node.spin_until(clean, wait, 'foreign publishers to leave')
        except TrialFailed:
            raise ForeignPublishers(
                f'trial {trial} not started: nodes outside the expected graph publish on '
                f'its topics (for {wait} s): ' + '; '.join(found)) from None

    def run_attempt(self, memory: LearningMemory, attempt: AttemptId) -> Attempt:
        """
        Run ``attempt`` of trial ``memory.trial`` with feedforward m_i.

        Raise ForeignPublishers if the graph is not clean, AttemptAborted if the attempt
        was aborted or its data is unfit to keep, NodeStalled (or TrialFailed) if a node
        stopped answering (or refused) for longer than its deadline.
        """
        node = self.node
        node.pause('announce', attempt)
        self.guard(attempt.trial, self.options.foreign_timeout)
        # After an abort, or where the supervisor restarts nodes, a node may be coming up:
        # allow it the recovery time.
        retry_timeout = (self.options.recovery_timeout if self._retrying or self.options.respawn
                         else self.options.service_timeout)
        self._retrying = False
        node.announce(attempt, memory, self.trajectory)
        node.reset_graph(attempt, retry_timeout)

        def plant_ready() -> bool:
            status = node.plant_status()
            return status is not None and status.is_for(attempt) and \
                status.state == api.STATE_READY

        # The status topic is ordered: once READY of this reset is in, no status of an
        # earlier attempt can still arrive and be taken for this one.
        try:
            node.spin_until(plant_ready, self.options.service_timeout,
                            f'the plant to report ready for {attempt}')
        except TrialFailed as exc:  # restarted after its reset, say: run the attempt again
            raise AttemptAborted(f'{attempt}: {exc}') from None
        instance = node.plant_status().instance
        node.remember_instance(api.PLANT_NODE, instance)
        node.pause('start', attempt)
        node.start_trial(attempt)
        final = self.wait_for_end(attempt, instance)
        node.pause('records', attempt)
        records, problems = node.collect_records(attempt)
        wall = self.scenario.clock.wall
        if not problems:
            figures, held = node.plant_wall_clock()
            skipped = node.skipped_samples()
            records, problems = fill_skipped(records['plant'], records, self.r, self.r_dot,
                                             held, skipped)
        if not problems:
            recorder, problems = assemble(attempt, self.scenario.timing, self.r, self.r_dot,
                                          records['plant'], records, held if wall else None)
        # A command that came while the plant was not running belongs to no sample of
        # this attempt: an earlier attempt's, late (stale), not a refusal of this one.
        not_running = final.rejected.get('not_running', 0)
        refused = final.rejected_commands - not_running
        if refused:
            problems.append(f'the plant refused {refused} commands')
        problems += node.foreign_publishers()
        if problems:
            raise AttemptAborted(f'{attempt}: not kept: ' + '; '.join(problems))
        self.final_status = node.plant_status_message()
        self.records, self.skipped = records, skipped
        stale = node.stale_counts()
        if not_running:
            stale['command'] = not_running
        counts = {'missed_samples': recorder.missing(),
                  'duplicated_samples': final.redelivered_commands,
                  'rejected_commands': refused}
        if wall:
            counts.update(summary_fields(figures, skipped))
        return Attempt(recorder.finish(), counts, stale)

    def wait_for_end(self, attempt: AttemptId, instance: str) -> TrialStatus:
        """
        Spin until plant ``instance`` reports ``attempt`` done; return that status.

        Raise AttemptAborted when it aborts the attempt, when another plant instance
        reports, or when the plant, asked every ``plant_timeout`` seconds, does not run this
        attempt or leaves :data:`PLANT_UNANSWERED_ASKS` asks in a row unanswered (each
        waited for ``plant_timeout``): a trial that no live plant runs is never waited out.
        """
        node = self.node
        plant_timeout = self.options.plant_timeout
        asked = [time.monotonic()]
        unanswered: list[float] = []  # when each ask in a row without an answer was sent
        final: list[TrialStatus] = []

        def ended(status: TrialStatus) -> bool:
            if status.instance != instance:
                raise AttemptAborted(
                    f'{attempt}: the plant was restarted during the trial (instance '
                    f'{instance} -> {status.instance}); nothing of this attempt is stored')
            if not status.is_for(attempt):
                return False
            if status.state == api.STATE_ABORTED:
                raise AttemptAborted(f'{attempt} aborted by the plant: {status.reason}')
            if status.state == api.STATE_DONE:
                final.append(status)
                return True
            return False

        def finished() -> bool:
            status = node.plant_status()
            if status is not None and ended(status):
                return True
            if time.monotonic() - asked[0] > plant_timeout:
                # No per-sample message comes here, and the status topic can lag when a
                # dead reader is still matched: ask the plant itself, once a period.
                sent = time.monotonic()
                status = node.ask_plant(plant_timeout)
                if status is None:
                    unanswered.append(sent)
                    if len(unanswered) >= PLANT_UNANSWERED_ASKS:
                        silent = time.monotonic() - unanswered[0]
                        raise AttemptAborted(
                            f'{attempt}: the plant {api.PLANT_NODE} left {len(unanswered)} '
                            f'status requests unanswered for {silent:.1f} s (stopped, or too '
                            'loaded to answer); nothing of this attempt is stored')
                    asked[0] = time.monotonic()
                    return False
                unanswered.clear()
                if ended(status):
                    return True
                if not status.is_for(attempt) or status.state != api.STATE_RUNNING:
                    raise AttemptAborted(
                        f'{attempt}: the plant is not running it (it reports '
                        f'{status.state} for trial {status.trial} attempt {status.attempt})')
                asked[0] = time.monotonic()
            return False

        node.spin_until(finished, self.options.trial_timeout, f'{attempt} to finish')
        return final[0]

    def recover(self) -> None:
        """After an aborted attempt: let discovery show who is there before the next one."""
        self._retrying = True
        self.node.settle(time.monotonic())

    def before_commit(self, attempt: Attempt, entry: dict, folder: ResultsFolder) -> None:
        """Write the trial's rosbag from the recorded messages, stamped in sim time."""
        self.summary_msg = String(data=json.dumps(entry))
        storage = self.options.bag_storage
        if storage == 'none':
            return
        record = attempt.record
        bag_dir = folder.root / BAGS_DIR
        end_ns = self.scenario.timing.stamp_ns(self.scenario.timing.samples_per_trial)
        path = bag_dir / bag_name(record.trial)
        controllers = {axis: self.records[axis] for axis in api.AXES}
        try:
            bag_dir.mkdir(mode=0o750, exist_ok=True)
            with TrialBagWriter(path, storage) as bag:
                for topic, msgtype, qos in BAG_TOPICS:
                    bag.add_topic(topic, msgtype, qos)
                for topic, meaning in api.EFFORT_MEANING.items():  # A on commands, N on states
                    bag.note(f'{topic}.effort', meaning)
                for topic, stamp_ns, data in trial_messages(self.records['plant'], controllers,
                                                            self.stamps.tolist(), self.skipped):
                    bag.write(topic, stamp_ns, data, canonical=True)
                if self.final_status is not None:
                    bag.write(api.TRIAL_STATUS, end_ns, serialize_message(self.final_status))
                bag.write(api.TRIAL_SUMMARY, end_ns, serialize_message(self.summary_msg))
        except (OSError, BagError) as exc:
            # The unfinished bag stays in its .partial folder, as a crash would leave it.
            raise StorageFailed(describe_os_error(exc, partial_path(path))) from exc

    def after_commit(self, entry: dict) -> None:
        """Publish the committed trial's summary (latched)."""
        self.node.publish_summary(self.summary_msg)
