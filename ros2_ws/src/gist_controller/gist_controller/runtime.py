"""
One axis controller's trial protocol, free of ROS.

It pairs the state and the reference of each sample, steps the law once per sample in
order, holds the memory offered for the next trial and checks it at reset, and applies
gain changes only between trials. The node only translates messages to these calls.

It also guards the trial's data: a sample seen again with the same content is dropped
and counted; one with other content (a conflict), a sample that is not due, or a
non-finite measurement stops the trial and sets :attr:`AxisRuntime.fault`, which the
node reports so that the plant aborts the trial.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gantry_common.integrity import CONFLICT, REDELIVERY, SampleLedger
from gantry_common.interface import AXES, JOINT_STATES, REFERENCE, STATE_ABORTED
from gantry_common.timing import Timing
from gist_controller.law import AxisOutput, ControllerGains, GistAxisController
from gist_controller.memory import InvalidMemory, LearningMemory, decode_memory


@dataclass
class _Sample:
    k: int
    position: float | None = None
    velocity: float | None = None
    r: float | None = None
    r_dot: float | None = None


class AxisRuntime:
    """The law of one axis plus the bookkeeping of trials, memory and samples."""

    def __init__(self, axis: str, gains: ControllerGains, timing: Timing) -> None:
        """Prepare the controller of ``axis``; it is idle until :meth:`reset`."""
        if axis not in AXES:
            raise ValueError(f'axis = {axis!r}: must be one of {", ".join(AXES)}')
        self.axis = axis
        self.index = AXES.index(axis)
        self.timing = timing
        self.law = GistAxisController(gains, timing.sample_time)
        self.pending_gains: ControllerGains | None = None
        self.announced_trial: int | None = None
        self.offered: LearningMemory | None = None
        self.offer_error: str | None = None
        self.trial: int | None = None
        self._memory: list[float] = []
        self.next_sample = 0
        self.running = False
        self._pending: _Sample | None = None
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

    def announce(self, trial: int) -> None:
        """Note the trial the manager announced."""
        self.announced_trial = trial

    def set_gains(self, gains: ControllerGains) -> None:
        """Queue new gains; they take effect at the next reset, never mid-trial."""
        self.pending_gains = gains

    def reset(self) -> tuple[bool, str]:
        """Start the announced trial with the offered memory; return (success, message)."""
        if self.running:
            return False, (f'trial {self.trial} is running (sample {self.next_sample}); '
                           'reset refused')
        if self.announced_trial is None:
            return False, 'no trial announced; reset refused'
        if self.offered is None:
            why = self.offer_error or 'no memory received'
            return False, f'no valid memory for trial {self.announced_trial}: {why}'
        try:
            self.offered.check_for(self.announced_trial, self.timing.samples_per_trial, None,
                                   f'{self.axis} reset')
        except InvalidMemory as exc:
            return False, str(exc)
        if self.pending_gains is not None:
            self.law.gains = self.pending_gains
            self.pending_gains = None
        self.trial = self.announced_trial
        self._memory = self.offered.axis(self.axis).tolist()
        self.law.reset()
        self.next_sample = 0
        self._pending = None
        self._ledger = SampleLedger()
        self.fault = None
        self.running = True
        return True, f'{self.axis} ready for trial {self.trial}'

    def stop(self) -> None:
        """End the current trial early (the plant aborted it); the next reset may follow."""
        self.running = False
        self._pending = None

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
        Take this axis's measurement; return the output once its sample is complete.

        ``content`` is what identifies the whole message (its bytes); by default the
        values given.
        """
        sample = self._slot(JOINT_STATES, stamp_ns,
                            (position, velocity) if content is None else content)
        if sample is None:
            return None
        if not (math.isfinite(position) and math.isfinite(velocity)):
            self._fail(f'non-finite state of {self.axis} for sample {sample.k}: '
                       f'position {position!r}, velocity {velocity!r}')
            return None
        sample.position, sample.velocity = position, velocity
        return self._try_step()

    def on_reference(self, stamp_ns: int, r: float, r_dot: float,
                     content: object = None) -> AxisOutput | None:
        """Take the reference of a sample; return the output once its sample is complete."""
        sample = self._slot(REFERENCE, stamp_ns, (r, r_dot) if content is None else content)
        if sample is None:
            return None
        if not (math.isfinite(r) and math.isfinite(r_dot)):
            self._fail(f'non-finite reference for sample {sample.k}: {r!r}, {r_dot!r}')
            return None
        sample.r, sample.r_dot = r, r_dot
        return self._try_step()

    def _fail(self, reason: str) -> None:
        self.fault = f'{self.axis} controller stopped trial {self.trial}: {reason}'
        self.stop()

    def _slot(self, topic: str, stamp_ns: int, content: object) -> _Sample | None:
        k = self.timing.sample_of(stamp_ns)
        if not self.running or k is None or not 0 <= k < self.timing.samples_per_trial:
            self.ignored += 1  # not a sample of a running trial
            return None
        verdict = self._ledger.offer(topic, k, content)
        if verdict == REDELIVERY:
            return None
        if verdict == CONFLICT:
            self._fail(f'conflicting {topic} for sample {k}')
            return None
        if k != self.next_sample:
            # The plant publishes sample k only after every command of k - 1: this is
            # not the plant's.
            self._fail(f'{topic} for sample {k} arrived at sample {self.next_sample}')
            return None
        if self._pending is None or self._pending.k != k:
            self._pending = _Sample(k)
        return self._pending

    def _try_step(self) -> AxisOutput | None:
        p = self._pending
        if p is None or p.position is None or p.r is None:
            return None
        out = self.law.step(p.position, p.velocity, p.r, p.r_dot, self._memory[p.k])
        self._pending = None
        self.next_sample += 1
        if self.next_sample == self.timing.samples_per_trial:
            self.running = False
        return out
