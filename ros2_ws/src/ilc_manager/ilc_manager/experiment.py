"""
The one experiment loop: attempts, learning between trials, the per-trial commit.

:func:`run_experiment` runs the trials of a scenario over a :class:`TrialBackend`, which
runs one attempt of one trial: the offline backend (:mod:`gantry_experiments.offline`)
in one loop, the graph backend (:mod:`ilc_manager.graph_backend`) on the ROS 2 nodes.
Whatever the backend, the loop is the same: an aborted attempt is listed in summary.json
and run again from the same m_i up to the backend's ``max_attempts``; a completed one is
scored, its next memory is learned, and it is committed (series, memory, the backend's
extras such as the bag, then the summary); a progress line is logged; the run ends
``complete``, ``failed`` (with the reason) or ``interrupted``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Protocol

from gist_controller.memory import LearningMemory
from ilc_manager.learning import next_memory as shape_next_memory
from ilc_manager.results import ResultsFolder, progress_line, trial_entry
from ilc_manager.scenario import Scenario
from ilc_manager.trial import TrialRecord


class TrialFailed(RuntimeError):
    """A trial could not be run or completed; the message says why."""


class AttemptAborted(TrialFailed):
    """
    One attempt of a trial was aborted or found unfit to keep; it may be run again.

    The plant aborted it (watchdog, safety envelope, a refused command, an abort
    request), the plant stopped or was restarted, or its data failed the integrity
    checks.
    """


@dataclass
class Attempt:
    """A completed attempt: its record and the counts its summary entry carries."""

    record: TrialRecord
    counts: dict[str, int] = field(default_factory=lambda: {
        'missed_samples': 0, 'duplicated_samples': 0, 'rejected_commands': 0})


class TrialBackend(Protocol):
    """What runs the attempts: the offline loop or the ROS 2 graph."""

    max_attempts: int
    """Attempts per trial (1 where a retry can only repeat the same result)."""

    def prepare(self) -> None:
        """Get ready for the first trial (for the graph: wait for the nodes)."""

    def run_attempt(self, memory: LearningMemory) -> Attempt:
        """Run trial ``memory.trial`` once with m_i; raise AttemptAborted if it is not kept."""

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


def run_experiment(scenario: Scenario, backend: TrialBackend, folder: ResultsFolder,
                   first: LearningMemory, trials: int,
                   log: Callable[[str], None] | None = print,
                   update: MemoryUpdate | None = None) -> None:
    """
    Run trials until ``folder`` holds ``trials`` of them, starting from memory ``first``.

    Raises TrialFailed (the folder is marked ``failed`` with the reason) when a trial
    cannot be completed within the backend's attempts; on KeyboardInterrupt the folder is
    marked ``interrupted``. ``log`` receives the progress lines (None: quiet).
    """
    update = scenario_update(scenario) if update is None else update
    say = log or (lambda line: None)
    memory = first
    try:
        backend.prepare()
        start = time.perf_counter()  # progress times count the trials, not the start-up
        while folder.trials_done < trials:
            attempt = run_attempts(backend, memory, folder, say)
            next_memory = update(attempt.record, memory)
            entry = trial_entry(attempt.record, attempt.counts)
            backend.before_commit(attempt, entry, folder)
            folder.add_trial(attempt.record, next_memory, entry)  # the trial's commit point
            backend.after_commit(entry)
            say(progress_line(entry, trials, time.perf_counter() - start))
            memory = next_memory
    except TrialFailed as exc:
        folder.finish('failed', str(exc))
        raise
    except KeyboardInterrupt:
        folder.finish('interrupted', 'interrupted')
        raise
    folder.finish()


def run_attempts(backend: TrialBackend, memory: LearningMemory, folder: ResultsFolder,
                 say: Callable[[str], None]) -> Attempt:
    """Run one trial until an attempt is kept; list every aborted one in the summary."""
    attempts = backend.max_attempts
    for number in range(1, attempts + 1):
        try:
            return backend.run_attempt(memory)
        except AttemptAborted as exc:
            folder.note_abort(memory.trial, number, str(exc))
            say(f'{exc} (attempt {number} of {attempts})')
            if number == attempts:
                raise TrialFailed(f'{exc}; gave up after {attempts} attempts') from None
            backend.recover()
    raise AssertionError('max_attempts must be at least 1')
