"""
The one experiment loop: attempts, learning between trials, the per-trial commit.

:func:`run_experiment` runs the trials of a scenario over a :class:`TrialBackend`, which
runs one attempt of one trial: the offline backend (:mod:`ilc_core.offline`) in one loop,
the graph backend (:mod:`ilc_manager.graph_backend`) on the ROS 2 nodes. It is the only
loop: the studies run it too, without a results folder (:func:`ilc_core.offline.run_offline`).
Whatever the backend, the loop is the same: an aborted attempt is listed in summary.json
and run again from the same m_i up to the backend's ``max_attempts``; a completed one is
scored, its next memory is learned, and it is committed (series, memory, the backend's
extras such as the bag, then the summary); a progress line is logged; the run ends
``complete``, ``failed`` (with the reason) or ``interrupted``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

from gantry_common.attempt import AttemptId
from gantry_common.files import describe_os_error
from gist_controller.memory import LearningMemory
from ilc_core.learning import next_memory as shape_next_memory
from ilc_core.results import ResultsFolder, progress_line, trial_entry
from ilc_core.scenario import Scenario
from ilc_core.trial import TrialRecord


class TrialFailed(RuntimeError):
    """A trial could not be run or completed; the message says why."""


class StorageFailed(TrialFailed):
    """Writing the results folder failed (a full disk, say); the message names the path."""


class GaveUp(TrialFailed):
    """Every attempt of a trial was aborted; ``abort`` is the last one's AttemptAborted."""

    def __init__(self, message: str, abort: AttemptAborted) -> None:
        """Hold the message and the last abort."""
        super().__init__(message)
        self.abort = abort


class AttemptAborted(TrialFailed):
    """
    One attempt of a trial was aborted or found unfit to keep; it may be run again.

    The plant aborted it (watchdog, safety envelope, a refused command, an abort
    request), the plant stopped or was restarted, or its data failed the integrity
    checks.
    """


@dataclass
class Attempt:
    """
    A completed attempt: its record, the counts its summary entry carries, and the
    messages of earlier attempts it ignored (by kind; listed in the summary if any).
    """

    record: TrialRecord
    counts: dict[str, Any] = field(default_factory=lambda: {
        'missed_samples': 0, 'duplicated_samples': 0, 'rejected_commands': 0})
    stale: dict[str, int] = field(default_factory=dict)


class TrialBackend(Protocol):
    """What runs the attempts: the offline loop or the ROS 2 graph."""

    max_attempts: int
    """Attempts per trial (1 where a retry can only repeat the same result)."""

    def prepare(self) -> None:
        """Get ready for the first trial (for the graph: wait for the nodes)."""

    def run_attempt(self, memory: LearningMemory, attempt: AttemptId) -> Attempt:
        """Run ``attempt`` of trial ``memory.trial`` with m_i; AttemptAborted if not kept."""

    def recover(self) -> None:
        """Prepare to run an aborted trial again."""

    def before_commit(self, attempt: Attempt, entry: dict, folder: ResultsFolder) -> None:
        """Store what the backend adds to a trial (the graph: its bag) before the commit."""

    def after_commit(self, entry: dict) -> None:
        """Announce a committed trial (the graph: the summary topic)."""


MemoryUpdate = Callable[[TrialRecord, LearningMemory], LearningMemory]
"""``update(record, memory) -> next memory``: how learning goes from trial i to i + 1."""


def scenario_update(scenario: Scenario) -> MemoryUpdate:
    """Return the scenario's memory update: its law's, shaped by its ``learning`` options."""
    fingerprint = scenario.learning_fingerprint()
    law, gains = scenario.law_definition, scenario.law_gains

    def update(record: TrialRecord, memory: LearningMemory) -> LearningMemory:
        return shape_next_memory(record, memory, scenario.learning, scenario.timing,
                                 fingerprint, law, gains)
    return update


def run_experiment(scenario: Scenario, backend: TrialBackend, folder: ResultsFolder | None,
                   first: LearningMemory, trials: int,
                   log: Callable[[str], None] | None = print,
                   update: MemoryUpdate | None = None,
                   on_trial: Callable[[TrialRecord, LearningMemory], None] | None = None
                   ) -> None:
    """
    Run trials until ``trials`` of them are done, starting from memory ``first``.

    With a results ``folder`` each trial is committed to it (a resumed folder counts the
    trials it holds) and its progress line logged; ``on_trial(record, next_memory)`` is
    called after each trial either way (a study without a folder keeps what it needs).
    Raises TrialFailed (the folder is marked ``failed`` with the reason) when a trial
    cannot be completed within the backend's attempts (:class:`GaveUp`, carrying the last
    abort), and StorageFailed, naming the OS error and the path, when the folder cannot be
    written (nothing stored is damaged: a trial counts once its summary is written, and
    ``--resume`` continues); on KeyboardInterrupt the folder is marked ``interrupted``.
    ``log`` receives the progress lines (None: quiet).
    """
    update = scenario_update(scenario) if update is None else update
    say = log or (lambda line: None)
    memory = first
    done = 0 if folder is None else folder.trials_done
    try:
        backend.prepare()
        start = time.perf_counter()  # progress times count the trials, not the start-up
        while done < trials:
            attempt = run_attempts(backend, memory, folder, say)
            next_memory = update(attempt.record, memory)
            if folder is not None:
                entry = commit(backend, attempt, next_memory, folder)
                say(progress_line(entry, trials, time.perf_counter() - start))
            if on_trial is not None:
                on_trial(attempt.record, next_memory)
            memory = next_memory
            done += 1
    except TrialFailed as exc:
        note = '' if folder is None else finish_quietly(folder, 'failed', str(exc))
        if note:
            raise type(exc)(f'{exc}{note}') from exc
        raise
    except KeyboardInterrupt:
        if folder is not None:
            finish_quietly(folder, 'interrupted', 'interrupted')
        raise
    if folder is None:
        return
    try:
        folder.finish()
    except OSError as exc:
        raise StorageFailed(describe_os_error(exc)) from exc


def commit(backend: TrialBackend, attempt: Attempt, next_memory: LearningMemory,
           folder: ResultsFolder) -> dict:
    """Store a kept attempt (the backend's extras, then the folder's commit); return its entry."""
    entry = trial_entry(attempt.record, attempt.counts)
    try:
        backend.before_commit(attempt, entry, folder)
        # The trial's commit point.
        folder.add_trial(attempt.record, next_memory, entry, attempt.stale)
    except OSError as exc:
        raise StorageFailed(describe_os_error(exc)) from exc
    backend.after_commit(entry)
    return entry


def finish_quietly(folder: ResultsFolder, status: str, reason: str) -> str:
    """Mark the folder finished; return '' or why summary.json could not say so."""
    try:
        folder.finish(status, reason)
    except OSError as exc:
        return f' (summary.json still says running: {describe_os_error(exc)})'
    return ''


def run_attempts(backend: TrialBackend, memory: LearningMemory, folder: ResultsFolder | None,
                 say: Callable[[str], None]) -> Attempt:
    """Run one trial until an attempt is kept; list every aborted one in the summary."""
    attempts = backend.max_attempts
    for number in range(1, attempts + 1):
        try:
            return backend.run_attempt(memory, AttemptId(memory.trial, number))
        except AttemptAborted as exc:
            try:
                if folder is not None:
                    folder.note_abort(memory.trial, number, str(exc))
            except OSError as error:
                raise StorageFailed(describe_os_error(error)) from error
            say(f'{exc} (attempt {number} of {attempts})')
            if number == attempts:
                raise GaveUp(f'{exc}; gave up after {attempts} attempts', exc) from None
            backend.recover()
    raise AssertionError('max_attempts must be at least 1')
