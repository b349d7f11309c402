"""
One axis controller's trial protocol, free of ROS.

It takes the reference of the whole trial once (the manager's latched trajectory) and
the memory offered for the next trial, checks both at reset, steps the law once per
state sample in order, applies gain changes only between trials, and keeps the trial's
record (what it measured, used and sent at every sample) for the manager. The node only
translates messages to these calls.

It also guards the trial's data: a sample seen again with the same content is dropped
and counted; one with other content (a conflict), a sample that is not due, or a
non-finite measurement stops the trial and sets :attr:`AxisRuntime.fault`, which the
node reports so that the plant aborts the trial. On the wall clock a state newer than the
one due is taken, and the samples before it are skipped (:attr:`AxisRuntime.skipped`): the
plant stepped them on time and held this axis's command there.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from gantry_common.attempt import AttemptId, not_announced
from gantry_common.collector import TRIALS
from gantry_common.health import Health, controller_health
from gantry_common.integrity import CONFLICT, REDELIVERY, SampleLedger
from gantry_common.interface import (AXES, CONTROLLER_RECORD_FIELDS, JOINT_STATES,
                                     STATE_ABORTED)
from gantry_common.records import RecordBuilder, RecordTable
from gantry_common.spec import ConfigError, param, validate_fields
from gantry_common.timing import Timing
from gist_controller.laws import AxisOutput, Law
from gist_controller.memory import InvalidMemory, LearningMemory, decode_memory


@dataclass(frozen=True)
class ComputeDelay:
    """Fault injection: a law that overruns on purpose, for the wall-clock tests (off: 0)."""

    compute_delay: float = param(
        'Wait this long before sending the command of every compute_every-th sample, as a '
        'law that overran would (fault injection; 0 = off)', 's', low=0.0, high=10.0)
    compute_every: int = param('Delay the samples k with k % compute_every == 0', '', low=1)

    def __post_init__(self) -> None:
        """Validate every field."""
        validate_fields(self, FAULT_PREFIX)

    def at(self, k: int) -> float:
        """Return how long to hold the command of sample ``k`` back [s]."""
        return self.compute_delay if self.compute_delay and k % self.compute_every == 0 \
            else 0.0


FAULT_PREFIX = 'fault'
"""The parameter block of :class:`ComputeDelay` (``fault.compute_delay``, ...)."""
NO_DELAY = ComputeDelay(compute_delay=0.0, compute_every=1)


NO_REFERENCE = 'no reference trajectory received'
"""Why a controller that has not yet had the manager's trajectory cannot start (no fault)."""


class AxisRuntime:
    """The law of one axis plus the bookkeeping of trials, memory and samples."""

    def __init__(self, axis: str, law: Law, gains: object, timing: Timing,
                 instance: str = '', newest_only: bool = False) -> None:
        """
        Prepare ``law`` with ``gains`` on ``axis``; it is idle until :meth:`reset`.

        ``instance`` names this controller's lifetime (a restarted one has another).
        ``newest_only`` (the wall clock): a state newer than the next sample due skips the
        samples before it, as a real-time loop skips missed cycles; in lock-step (False)
        such a state is not the plant's and stops the trial.
        """
        if axis not in AXES:
            raise ValueError(f'axis = {axis!r}: must be one of {", ".join(AXES)}')
        self.axis = axis
        self.index = AXES.index(axis)
        self.timing = timing
        self.law = law
        self.gains = gains
        self.controller = law.axis_controller(gains, self.index, timing.sample_time)
        self.instance = instance
        self.pending_gains: object | None = None
        self.announced: AttemptId | None = None
        self.attempt: AttemptId | None = None
        self.stale = 0
        self.offered: LearningMemory | None = None
        self.offer_error: str | None = None
        self._memory: list[float] = []
        self.next_sample = 0
        self.newest_only = newest_only
        self._skipped: list[int] = []
        self.running = False
        self.reference: tuple[list[float], list[float]] | None = None
        self.reference_error: str | None = NO_REFERENCE
        self._record: RecordBuilder | None = None
        self.ignored = 0
        self._ledger = SampleLedger()
        self.fault: str | None = None
        self.plant_instance: str | None = None

    @property
    def skipped(self) -> tuple[int, ...]:
        """Return the samples of this attempt whose state came after a newer one's (skipped)."""
        return tuple(self._skipped)

    def health(self) -> Health:
        """Return this controller's health (/diagnostics); no reference yet is no fault."""
        attempt = self.attempt
        refused = self.offer_error or (None if self.reference_error == NO_REFERENCE
                                       else self.reference_error)
        return controller_health(
            self.axis, self.law.name, self.running, attempt and attempt.trial,
            attempt and attempt.attempt, self.next_sample, len(self._skipped),
            self.redeliveries, self.fault, refused, self.instance)

    @property
    def redeliveries(self) -> int:
        """Return how many identical repeats of samples of this trial were dropped."""
        return self._ledger.redeliveries

    def offer_memory(self, document: str, source: str) -> None:
        """Take a memory document for a coming trial; an invalid one is remembered as such."""
        try:
            self.offered = decode_memory(document, source)
            self.offer_error = None
        except InvalidMemory as exc:
            self.offered = None
            self.offer_error = str(exc)

    def offer_reference(self, stamps_ns: Sequence[int], r: Sequence[float],
                        r_dot: Sequence[float], source: str) -> None:
        """Take the reference of a whole trial; an unfit one is remembered as such."""
        n = self.timing.samples_per_trial
        expected = [self.timing.stamp_ns(k) for k in range(n)]
        if len(stamps_ns) != n or len(r) != n or len(r_dot) != n:
            why = f'{len(stamps_ns)} points, expected {n}'
        elif list(stamps_ns) != expected:
            why = 'its points are not at t = k Ts'
        elif not (np.all(np.isfinite(r)) and np.all(np.isfinite(r_dot))):
            why = 'non-finite values'
        else:
            self.reference = (list(map(float, r)), list(map(float, r_dot)))
            self.reference_error = None
            return
        self.reference = None
        self.reference_error = f'{source}: reference trajectory refused: {why}'

    @property
    def trial(self) -> int | None:
        """Return the trial this controller was last reset for (None before)."""
        return None if self.attempt is None else self.attempt.trial

    def announce(self, attempt: AttemptId) -> None:
        """Note the attempt the manager announced."""
        self.announced = attempt

    def set_gains(self, gains: object) -> None:
        """Queue new gains; they take effect at the next reset, never mid-trial."""
        self.law.check_gains(gains)
        self.pending_gains = gains

    def change_gains(self, values: Mapping[str, Any]) -> str | None:
        """
        Queue the latest gains with ``values`` (by field name) changed; return why not.

        The change is validated at once (None: accepted for the next reset).
        """
        try:
            gains = dataclasses.replace(self.pending_gains or self.gains, **values)
        except (ConfigError, TypeError) as exc:
            return str(exc)
        self.set_gains(gains)
        return None

    def reset(self, requested: AttemptId | None) -> tuple[bool, str]:
        """
        Start the ``requested`` attempt with the offered memory; return (success, message).

        Only the announced attempt is reset for: a request for another one is refused, to be
        asked again once the announcement (and its memory) has arrived. The manager's reset
        wins over a trial of another attempt still running here (it gave up on that one while
        this controller was stalled and missed the abort). A reset again of the running
        attempt is accepted before its first sample (the manager asks again when an answer
        is lost) and refused after it, so that a late duplicate never restarts a trial
        midway.
        """
        announced = self.announced
        if requested is None or announced != requested:
            return False, not_announced(requested, announced)
        superseded = ''
        if self.running:
            if announced == self.attempt and self.next_sample > 0:
                return False, announced.answer(
                    f'running (sample {self.next_sample}); a repeated reset of the running '
                    'attempt is refused')
            if announced != self.attempt:
                superseded = f'; {self.attempt} (sample {self.next_sample}) was stopped'
        if self.offered is None:
            why = self.offer_error or 'no memory received'
            return False, f'no valid memory for trial {announced.trial}: {why}'
        if self.reference is None:
            return False, f'no reference for trial {announced.trial}: {self.reference_error}'
        try:
            self.offered.check_for(announced.trial, self.timing.samples_per_trial, None,
                                   f'{self.axis} reset')
        except InvalidMemory as exc:
            return False, str(exc)
        if self.pending_gains is not None:
            self.controller = self.law.axis_controller(self.pending_gains, self.index,
                                                       self.timing.sample_time)
            self.gains, self.pending_gains = self.pending_gains, None
        self.attempt = announced
        self._memory = self.offered.axis(self.axis).tolist()
        self.controller.reset()
        self.next_sample = 0
        self._skipped = []
        self._record = RecordBuilder(CONTROLLER_RECORD_FIELDS, announced,
                                     self.timing.samples_per_trial)
        self._ledger = SampleLedger()
        self.fault = None
        self.running = True
        TRIALS.enter(self)  # no collection until the trial ends (record() or stop())
        return True, announced.answer(f'{self.axis} ready (controller {self.instance})'
                                      f'{superseded}')

    def stop(self) -> None:
        """End the current trial early (the plant aborted it); the next reset may follow."""
        self.running = False
        TRIALS.leave(self)

    def on_plant_status(self, state: str, instance: str,
                        attempt: AttemptId | None) -> str | None:
        """
        Follow the plant's trial status; return why the running trial was stopped, if it was.

        A trial stops when the plant aborts this attempt, reports a later one (this
        controller missed a reset), or reports no attempt as another plant instance (it
        was restarted: the trial this controller runs is gone with it). A restarted plant
        that reports this very attempt was reset for it: the trial goes on. A status of an
        earlier attempt arriving late is stale: ignored and counted.
        """
        previous, self.plant_instance = self.plant_instance, instance
        if not self.running:
            return None
        if attempt == self.attempt:
            if state == STATE_ABORTED:
                self.stop()
                return 'the plant aborted the trial'
            return None
        if attempt is None and previous is not None and instance != previous:
            self.stop()
            return f'the plant was restarted (instance {previous} -> {instance})'
        if attempt is None or attempt < self.attempt:
            self.stale += 1
            return None
        self.stop()
        return f'the plant runs {attempt}'

    def on_state(self, stamp_ns: int, position: float, velocity: float,
                 content: object = None) -> AxisOutput | None:
        """
        Take this axis's measurement; return the output of its sample, or None.

        ``content`` is what identifies the whole message (its bytes); by default the
        values given. The reference of the sample comes from the trial's trajectory.
        """
        k = self._slot(stamp_ns, (position, velocity) if content is None else content)
        if k is None:
            return None
        if not (math.isfinite(position) and math.isfinite(velocity)):
            self._fail(f'non-finite state of {self.axis} for sample {k}: '
                       f'position {position!r}, velocity {velocity!r}')
            return None
        r, r_dot = self.reference[0][k], self.reference[1][k]
        out = self.controller.step(position, velocity, r, r_dot, self._memory[k])
        self._record.set(k, 'position', (position, velocity, r, r_dot, *out))
        self.next_sample += 1
        if self.next_sample == self.timing.samples_per_trial:
            self.running = False
        return out

    def record(self) -> RecordTable | None:
        """
        Return the record of the trial just completed (None while none is).

        The node asks after sending each command: once the last is sent, the trial is over
        for this controller, and the collector may run (:mod:`gantry_common.collector`).
        """
        done = self._record is not None and self.next_sample == self.timing.samples_per_trial
        if done:
            TRIALS.leave(self)
        return self._record.table() if done and self.fault is None else None

    def _fail(self, reason: str) -> None:
        self.fault = f'{self.axis} controller stopped {self.attempt}: {reason}'
        self.stop()

    def _slot(self, stamp_ns: int, content: object) -> int | None:
        k = self.timing.sample_of(stamp_ns)
        if not self.running or k is None or not 0 <= k < self.timing.samples_per_trial:
            self.ignored += 1  # not a sample of a running trial
            return None
        verdict = self._ledger.offer(JOINT_STATES, k, content)
        if verdict == REDELIVERY:
            return None
        if verdict == CONFLICT:
            self._fail(f'conflicting {JOINT_STATES} for sample {k}')
            return None
        if k > self.next_sample and self.newest_only:
            # On the wall clock the plant steps on time: the states in between were
            # superseded before this controller took them. Acting on them now would only
            # send commands that are already late.
            self._skipped.extend(range(self.next_sample, k))
            self.next_sample = k
        if k != self.next_sample:
            # In lock-step the plant publishes sample k only after every command of k - 1:
            # this is not the plant's.
            self._fail(f'{JOINT_STATES} for sample {k} arrived at sample {self.next_sample}')
            return None
        return k


def axis_named(value: Any) -> str:
    """Return the ``axis`` parameter's value if it names a carriage; ConfigError says why not."""
    if isinstance(value, bool):
        raise ConfigError("axis: got a boolean; YAML reads an unquoted y as true, so "
                          "quote it: -p axis:=\\'y\\' or axis: 'y'")
    if value not in AXES:
        raise ConfigError(f'axis = {value!r}: must be one of {", ".join(AXES)} '
                          '(set it with -p axis:=x1)')
    return value
