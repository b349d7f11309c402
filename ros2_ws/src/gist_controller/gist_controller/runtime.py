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
node reports so that the plant aborts the trial.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from gantry_common.integrity import CONFLICT, REDELIVERY, SampleLedger
from gantry_common.interface import (AXES, CONTROLLER_RECORD_FIELDS, JOINT_STATES,
                                     STATE_ABORTED)
from gantry_common.records import RecordBuilder, RecordTable
from gantry_common.timing import Timing
from gist_controller.law import AxisOutput
from gist_controller.laws import Law
from gist_controller.memory import InvalidMemory, LearningMemory, decode_memory


class AxisRuntime:
    """The law of one axis plus the bookkeeping of trials, memory and samples."""

    def __init__(self, axis: str, law: Law, gains: object, timing: Timing) -> None:
        """Prepare ``law`` with ``gains`` on ``axis``; it is idle until :meth:`reset`."""
        if axis not in AXES:
            raise ValueError(f'axis = {axis!r}: must be one of {", ".join(AXES)}')
        self.axis = axis
        self.index = AXES.index(axis)
        self.timing = timing
        self.law = law
        self.gains = gains
        self.controller = law.axis_controller(gains, self.index, timing.sample_time)
        self.pending_gains: object | None = None
        self.announced_trial: int | None = None
        self.offered: LearningMemory | None = None
        self.offer_error: str | None = None
        self.trial: int | None = None
        self._memory: list[float] = []
        self.next_sample = 0
        self.running = False
        self.reference: tuple[list[float], list[float]] | None = None
        self.reference_error: str | None = 'no reference trajectory received'
        self._record: RecordBuilder | None = None
        self.ignored = 0
        self._ledger = SampleLedger()
        self.fault: str | None = None
        self.plant_instance: str | None = None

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

    def announce(self, trial: int) -> None:
        """Note the trial the manager announced."""
        self.announced_trial = trial

    def set_gains(self, gains: object) -> None:
        """Queue new gains; they take effect at the next reset, never mid-trial."""
        self.law.check_gains(gains)
        self.pending_gains = gains

    def reset(self) -> tuple[bool, str]:
        """Start the announced trial with the offered memory; return (success, message)."""
        # A reset again before the first sample is accepted: when the answer to the first
        # one is lost (a service response can be, before its reader is matched), the
        # manager asks again, and nothing of the trial has happened yet.
        if self.running and (self.next_sample > 0 or self.announced_trial != self.trial):
            return False, (f'trial {self.trial} is running (sample {self.next_sample}); '
                           'reset refused')
        if self.announced_trial is None:
            return False, 'no trial announced; reset refused'
        if self.offered is None:
            why = self.offer_error or 'no memory received'
            return False, f'no valid memory for trial {self.announced_trial}: {why}'
        if self.reference is None:
            return False, f'no reference for trial {self.announced_trial}: {self.reference_error}'
        try:
            self.offered.check_for(self.announced_trial, self.timing.samples_per_trial, None,
                                   f'{self.axis} reset')
        except InvalidMemory as exc:
            return False, str(exc)
        if self.pending_gains is not None:
            self.controller = self.law.axis_controller(self.pending_gains, self.index,
                                                       self.timing.sample_time)
            self.gains, self.pending_gains = self.pending_gains, None
        self.trial = self.announced_trial
        self._memory = self.offered.axis(self.axis).tolist()
        self.controller.reset()
        self.next_sample = 0
        self._record = RecordBuilder(CONTROLLER_RECORD_FIELDS, self.trial,
                                     self.timing.samples_per_trial)
        self._ledger = SampleLedger()
        self.fault = None
        self.running = True
        return True, f'{self.axis} ready for trial {self.trial}'

    def stop(self) -> None:
        """End the current trial early (the plant aborted it); the next reset may follow."""
        self.running = False

    def on_plant_status(self, state: str, instance: str) -> str | None:
        """
        Follow the plant's trial status; return why the running trial was stopped, if it was.

        A trial stops when the plant aborts it, or when another plant instance reports
        (the plant was restarted: the trial this controller runs is gone with it).
        """
        previous, self.plant_instance = self.plant_instance, instance
        if not self.running:
            return None
        if state == STATE_ABORTED:
            self.stop()
            return 'the plant aborted the trial'
        if previous is not None and instance != previous:
            self.stop()
            return f'the plant was restarted (instance {previous} -> {instance})'
        return None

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
        self._record.set(k, 2, (position, velocity, r, r_dot, *out))
        self.next_sample += 1
        if self.next_sample == self.timing.samples_per_trial:
            self.running = False
        return out

    def record(self) -> RecordTable | None:
        """Return the record of the trial just completed (None while none is)."""
        done = self._record is not None and self.next_sample == self.timing.samples_per_trial
        return self._record.table() if done and self.fault is None else None

    def _fail(self, reason: str) -> None:
        self.fault = f'{self.axis} controller stopped trial {self.trial}: {reason}'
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
        if k != self.next_sample:
            # The plant publishes sample k only after every command of k - 1: this is
            # not the plant's.
            self._fail(f'{JOINT_STATES} for sample {k} arrived at sample {self.next_sample}')
            return None
        return k
