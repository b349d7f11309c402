"""
The manager node's calls to the graph: announce, reset, start, statuses, records, pauses.

:class:`GraphCalls` is a part of :class:`ilc_manager.manager_node.ManagerNode` (its base):
the methods the graph backend calls, on the node's own endpoints, options and received
messages. They are driven from outside any callback, spinning the manager's executor until
what they wait for holds; every service call is ``call_async`` with a deadline.

Recovery: a reset always wins over what a node still runs, so a node that missed an
abort catches up; every request and answer names its attempt (``gantry_interfaces``
Reset and StartTrial), and an answer for another attempt is stale: ignored and counted.
An unanswered request is sent again every RESEND_PERIOD, a refusal asked again after
RETRY_PERIOD. A node that does not answer for ``service_timeout`` is stalled: the run fails
naming it, or, with ``respawn``, gantry-experiment is told (``ilc_manager stalled:``) to kill
and restart it, and the manager waits for the new one. Fault injection (``fault_pause_at``) holds a trial's first
attempt at a phase until ``~/fault_continue`` is called.
"""

from __future__ import annotations

import time
from typing import Callable

from gantry_interfaces.msg import TrialStatus as TrialStatusMsg
from gantry_interfaces.srv import GetStatus
from rclpy.task import Future
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from gantry_common import interface as api
from gantry_common.attempt import AttemptId
from gantry_common.health import Health, manager_health
from gantry_common.integrity import Publisher, foreign_publishers
from gantry_common.messages import announcement_message, status_from_message
from gantry_common.records import RecordTable
from gantry_common.spec import ConfigError
from gantry_common.status import TrialStatus
from gantry_common.wall_figures import WallClockFigures
from gist_controller.memory import LearningMemory, encode_memory
from ilc_core.experiment import AttemptAborted, TrialFailed

POLL_PERIOD = 0.1
"""Longest spin slice between two checks of what the backend waits for [s]."""
PLANT_UNANSWERED_ASKS = 2
"""Asks of the plant's status service in a row without an answer before it counts as gone:
one missed answer is a loaded machine as often as a dead plant."""
RETRY_PERIOD = 0.02
"""Pause before asking again after a refusal, while latched data travels [s]."""
RESEND_PERIOD = 1.0
"""Send an unanswered request again this often: a request or its answer can be lost while a
(re)started node's endpoints are being matched [s]."""
PHASES = ('announce', 'reset', 'start', 'records')
"""Where fault injection (``fault_pause_at``) can hold the manager in a trial: before the
announcement, after the plant's reset, before the start, before the records."""


def answered_for(response, asked: AttemptId) -> AttemptId | None:
    """
    Return the attempt a Reset or StartTrial answer is for (None if it names none).

    A Reset answer names the attempt the node is now reset for; a StartTrial answer is for
    the attempt asked (its request named it, and the plant starts no other).
    """
    if not hasattr(response, 'trial'):
        return asked
    try:
        return AttemptId(response.trial, response.attempt)
    except ValueError:
        return None


class NodeStalled(TrialFailed):
    """A node whose services are there stopped answering (stalled, overloaded, cut off)."""


def parse_pauses(text: str) -> set[tuple[str, int]]:
    """Return the ``(phase, trial)`` pairs of a ``fault_pause_at`` value like 'reset:3,start:4'."""
    pauses = set()
    for item in filter(None, (part.strip() for part in text.split(','))):
        phase, _, trial = item.partition(':')
        if phase not in PHASES or not trial.isdigit() or int(trial) < 1:
            raise ConfigError(f'fault_pause_at: {item!r} is not PHASE:TRIAL with PHASE one of '
                              f'{", ".join(PHASES)} and TRIAL >= 1')
        pauses.add((phase, int(trial)))
    return pauses


class GraphCalls:
    """
    What the graph backend calls on the manager node (a base of ManagerNode).

    The methods are the node's surface for the graph backend; they use the endpoints the
    node opens (its publishers ``_trial_pub``, ``_memory_pub``, ``_trajectory_pub``,
    ``_summary_pub``, its clients ``_plant_reset``, ``_plant_start``, ``_plant_status_client``
    and ``_controller_resets``), its run options ``options`` (a
    :class:`~ilc_manager.run_options.RunOptions`), and what its callbacks keep
    (``records``, ``plant_timing``, ``skipped``, ``record_problems``, ``stale``, ``_plant_status``,
    ``_continue_requested``, ``instances``, the instance each node last answered as, and
    ``participants``, the nodes each DDS participant was seen to host;
    :meth:`wake` ends a spin slice). :meth:`attach` before use.
    """

    def health(self) -> Health:
        """Return the manager's health (/diagnostics): its attempt, records and failure."""
        attempt = self.expected
        return manager_health(attempt and attempt.trial, attempt and attempt.attempt,
                              self.options.trials, len(self.records),
                              sum(self.stale.values()), self.record_problems, self.failure)

    def announce(self, attempt: AttemptId, memory: LearningMemory,
                 trajectory: JointTrajectory) -> None:
        """Expect ``attempt``'s messages, and latch its number, m_i and the reference."""
        self.begin_attempt(attempt)
        self._trial_pub.publish(announcement_message(attempt))
        self._memory_pub.publish(String(data=encode_memory(memory)))
        self._trajectory_pub.publish(trajectory)

    def plant_status(self) -> TrialStatus | None:
        """Return the newest status from /gantry/trial_status, if any arrived."""
        msg = self._plant_status
        return None if msg is None else status_from_message(msg)

    def plant_status_message(self) -> TrialStatusMsg | None:
        """Return that status as it came (the bag keeps it)."""
        return self._plant_status

    def stale_counts(self) -> dict[str, int]:
        """Return how many messages of earlier attempts this one ignored, by kind."""
        return dict(self.stale)

    def publish_summary(self, msg: String) -> None:
        """Publish a committed trial's summary (latched)."""
        self._summary_pub.publish(msg)

    def attach(self, executor, stop_requested: Callable[[], bool] = lambda: False,
               say: Callable[[str], None] = print) -> None:
        """
        Drive the graph from ``executor`` (which spins this node), outside any callback.

        ``stop_requested`` ends a wait with KeyboardInterrupt; ``say`` gets the lines for
        gantry-experiment (a stalled node, a fault-injection pause).
        """
        self._graph_executor = executor
        self._stop_requested = stop_requested
        self._say = say
        self._respawn = self.options.respawn
        self._pauses = parse_pauses(self.options.fault_pause_at)

    def remember_instance(self, node_name: str, instance: str) -> None:
        """Note the instance that ``node_name`` runs as now (its status said so)."""
        self.instances[node_name] = instance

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
            if self._stop_requested():
                raise KeyboardInterrupt
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TrialFailed(f'timed out after {timeout} s waiting for {what}')
            self.wakeup = Future()
            self._graph_executor.spin_until_future_complete(self.wakeup,
                                                            timeout_sec=min(poll, remaining))

    def wait_for_graph(self) -> None:
        """Wait for every service and for every node to subscribe to the manager's topics."""
        timeout = self.options.startup_timeout
        clients = [self._plant_reset, self._plant_start, self._plant_status_client,
                   *self._controller_resets]
        self.spin_until(lambda: all(c.service_is_ready() for c in clients), timeout,
                        'the reset and start services of the plant and the controllers')
        expected_subscribers = {api.TRIAL: 4, api.MEMORY: 3, api.REFERENCE_TRAJECTORY: 3,
                                api.JOINT_STATES: 3, api.COMMAND: 1}
        expected_publishers = {api.JOINT_STATES: 1, api.COMMAND: 3, api.PLANT_RECORD: 1,
                               **{api.record_topic(a): 1 for a in api.AXES}}

        def matched() -> bool:
            return (all(self.count_subscribers(t) >= n for t, n in expected_subscribers.items())
                    and all(self.count_publishers(t) >= n
                            for t, n in expected_publishers.items()))

        self.spin_until(matched, timeout, 'every node to join the topics of the graph')

    def request(self, client, node_name: str, what: str, verb: str, attempt: AttemptId,
                retry_timeout: float, final: Callable[[str], bool] = lambda why: False):
        """
        Ask ``client`` (a node's Reset or StartTrial) for ``attempt`` until it answers yes.

        The request names the attempt; a node that has not yet had its announcement
        refuses, and is asked again. An unanswered request is sent again every
        RESEND_PERIOD; a refusal is asked again after RETRY_PERIOD, and so is a yes that
        names another attempt (a stale answer, counted). It fails with TrialFailed naming the
        node at once on a refusal that ``final(message)`` says asking again cannot change,
        or when it keeps refusing for ``retry_timeout`` seconds, and with NodeStalled when
        no answer at all comes for ``service_timeout`` (its server there but mute, or gone).
        A server that comes back (its service available again after it was not: a node
        continued after a stall past its DDS lease, or restarted) is asked again at once,
        and both clocks start again from then.
        With ``respawn`` a stalled node is reported (gantry-experiment kills and restarts
        it) and waited for up to ``recovery_timeout`` more.
        """
        options = self.options
        service_timeout = options.service_timeout
        deadline = time.monotonic() + retry_timeout
        pending: list[Future] = []
        send_at = silent_since = time.monotonic()
        why = f'its {verb} service is not available'
        reported = False
        was_ready = client.service_is_ready()
        try:
            while True:
                if self._stop_requested():
                    raise KeyboardInterrupt
                for future in [f for f in pending if f.done()]:
                    pending.remove(future)
                    silent_since = send_at = time.monotonic()  # it answers: alive
                    send_at += RETRY_PERIOD
                    if future.exception() is not None:
                        why = f'the {verb} failed: {future.exception()}'
                        continue
                    response = future.result()
                    if response.success and answered_for(response, attempt) == attempt:
                        self.note_instance(node_name, response.instance)
                        return response
                    if response.success:
                        self.count_stale(f'{verb} answer')
                        why = f'it answered for another attempt ({response.message})'
                    elif final(response.message):
                        raise TrialFailed(f'{what} refused the {verb} of {attempt}: '
                                          f'{response.message}')
                    else:
                        why = response.message
                now = time.monotonic()
                ready = client.service_is_ready()
                if ready and not was_ready:
                    # Back: from a stall past its DDS lease, or restarted. What it missed
                    # is asked again at once, and it has the whole deadline to answer.
                    silent_since = send_at = now
                    deadline = max(deadline, now + retry_timeout)
                was_ready = ready
                if not ready:
                    why = f'its {verb} service is not available'
                elif now >= send_at:
                    future = client.call_async(client.srv_type.Request(
                        trial=attempt.trial, attempt=attempt.attempt))
                    future.add_done_callback(lambda _: self.wake())
                    pending.append(future)
                    send_at = now + RESEND_PERIOD
                silent = now - silent_since
                if silent > service_timeout and not reported:
                    # Gone (no server) or there but mute: from here the same; the
                    # supervisor knows whether its process still lives.
                    reason = (f'{what} did not answer the {verb} of {attempt} for '
                              f'{silent:.1f} s (stalled or overloaded'
                              + ('' if client.service_is_ready() else
                                 f'; {why}') + ')')
                    if not self._respawn:
                        raise NodeStalled(reason)
                    self.report_stall(node_name, silent, reason)
                    reported = True
                    deadline = max(deadline, now + options.recovery_timeout)
                if now > deadline:
                    if reported:
                        raise NodeStalled(f'{what} stalled and did not answer the {verb} of '
                                          f'{attempt} after it was restarted')
                    raise TrialFailed(f'{what} refused the {verb} of {attempt}: {why}')
                self.spin_until(lambda: any(f.done() for f in pending)
                                or time.monotonic() - now >= RETRY_PERIOD, 1.0,
                                f'the {verb} of {what}', poll=RETRY_PERIOD)
        finally:
            for future in pending:  # abandoned: an answer that still comes is dropped
                client.remove_pending_request(future)

    def note_instance(self, node_name: str, instance: str) -> None:
        """Log a node that answers as another instance than before (it was restarted)."""
        if not instance:
            return
        previous = self.instances.get(node_name)
        self.instances[node_name] = instance
        if previous is not None and previous != instance:
            self.get_logger().warning(f'{node_name} is a new instance ({previous} -> '
                                      f'{instance}): it was restarted')

    def report_stall(self, node_name: str, silent: float, reason: str) -> None:
        """
        Tell gantry-experiment (its --respawn) that ``node_name`` stopped answering.

        The line names the instance last heard from ('-' if none), so that a node the
        supervisor has already replaced is not killed for its predecessor's silence.
        """
        self.get_logger().error(reason + '; asking for it to be restarted')
        instance = self.instances.get(node_name) or '-'
        self._say(f'{api.MANAGER_STALL_PREFIX}{node_name} {instance} {silent:.3f}')

    def reset_graph(self, attempt: AttemptId, retry_timeout: float) -> None:
        """Reset the plant, then each controller, for ``attempt`` (see :meth:`request`)."""
        self.request(self._plant_reset, api.PLANT_NODE, 'the plant', 'reset', attempt,
                     retry_timeout)
        self.pause('reset', attempt)
        for axis, client in zip(api.AXES, self._controller_resets):
            self.request(client, api.controller_node(axis), f'controller {axis}', 'reset',
                         attempt, retry_timeout)

    def pause(self, phase: str, attempt: AttemptId) -> None:
        """Hold at ``phase`` of a trial's first attempt if fault injection asks for it."""
        if attempt.attempt != 1 or (phase, attempt.trial) not in self._pauses:
            return
        self._continue_requested = False
        self._say(f'{api.MANAGER_PAUSE_PREFIX}{phase} {attempt.trial}')
        self.get_logger().warning(f'fault injection: paused before {phase} of '
                                  f'{attempt}; call {api.FAULT_CONTINUE}')
        self.spin_until(lambda: self._continue_requested, float('inf'),
                        f'{api.FAULT_CONTINUE}')

    def start_trial(self, attempt: AttemptId) -> None:
        """
        Start ``attempt`` on the plant (see :meth:`request`); AttemptAborted if it cannot.

        Only the refusal "not yet connected; retry" can change by asking again; a plant
        that stalls at the start is restarted (with ``respawn``) and the attempt run again.
        """
        try:
            self.request(self._plant_start, api.PLANT_NODE, 'the plant', 'start', attempt,
                         self.options.service_timeout,
                         final=lambda why: not why.endswith('retry'))
        except NodeStalled:
            if not self._respawn:
                raise
            raise AttemptAborted(f'{attempt}: the plant stalled at the start; it is '
                                 'restarted') from None
        except TrialFailed as exc:
            raise AttemptAborted(f'{attempt}: {exc}') from None

    def collect_records(self, attempt: AttemptId) -> tuple[dict[str, RecordTable], list[str]]:
        """
        Wait for the records of ``attempt`` (plant and controllers); return them and problems.

        The records are sent as the trial completes, so they may trail the status;
        AttemptAborted names the nodes whose record did not come within ``service_timeout``.
        """
        names = ('plant', *api.AXES)
        try:
            self.spin_until(lambda: len(self.records) == len(names) or self.record_problems,
                            self.options.service_timeout,
                            f'the records of {attempt}')
        except TrialFailed:
            missing = [n for n in names if n not in self.records]
            raise AttemptAborted(f'{attempt}: no record from {", ".join(missing)}') from None
        return dict(self.records), list(self.record_problems)

    def plant_wall_clock(self) -> tuple[WallClockFigures, dict[str, tuple[int, ...]]]:
        """Return the kept plant record's wall-clock figures and each axis's held samples."""
        if self.plant_timing is None:
            raise RuntimeError('no plant record was kept')
        return self.plant_timing

    def skipped_samples(self) -> dict[str, tuple[int, ...]]:
        """Return each controller's skipped samples in its kept record (wall clock)."""
        return {axis: self.skipped.get(axis, ()) for axis in api.AXES}

    def ask_plant(self, timeout: float) -> TrialStatus | None:
        """Return the plant's status from its status service, or None without an answer."""
        future = self._plant_status_client.call_async(GetStatus.Request())
        future.add_done_callback(lambda _: self.wake())
        try:
            self.spin_until(future.done, timeout, 'the plant status')
        except TrialFailed:
            return None
        if future.result() is None:
            return TrialStatus(state='unknown')
        return status_from_message(future.result().status)

    def settle(self, since: float | None = None) -> None:
        """Spin until ``discovery_settle`` seconds have passed since ``since`` (start-up)."""
        since = self.started if since is None else since
        until = since + self.options.discovery_settle
        self.spin_until(lambda: time.monotonic() >= until, until - time.monotonic() + 1.0,
                        'discovery to settle')

    def foreign_publishers(self) -> list[str]:
        """
        Return the foreign publishers on the guarded topics (graph introspection).

        Every look teaches ``participants`` (a ParticipantBook) which nodes each DDS
        participant hosts, so a node that comes back from a stall past its lease without
        its node information is still recognised by its writers' GUID prefix.
        """
        observed = {topic: [Publisher(i.node_name, i.node_namespace, bytes(i.endpoint_gid))
                            for i in self.get_publishers_info_by_topic(topic)]
                    for topic in api.expected_publishers()}
        self.participants.learn(observed)
        return foreign_publishers(observed, book=self.participants)
