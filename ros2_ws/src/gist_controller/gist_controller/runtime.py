"""
One axis controller's trial protocol, free of ROS.

It pairs the state and the reference of each sample, steps the law once per sample in
order, holds the memory offered for the next trial and checks it at reset, and applies
gain changes only between trials. The node only translates messages to these calls.
"""

from __future__ import annotations

from dataclasses import dataclass

from gantry_sim.interface import AXES
from gantry_sim.timing import Timing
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
        self.running = True
        return True, f'{self.axis} ready for trial {self.trial}'

    def stop(self) -> None:
        """End the current trial early (the plant aborted it); the next reset may follow."""
        self.running = False
        self._pending = None

    def on_state(self, stamp_ns: int, position: float, velocity: float) -> AxisOutput | None:
        """Take this axis's measurement; return the output once its sample is complete."""
        sample = self._slot(stamp_ns)
        if sample is None:
            return None
        sample.position, sample.velocity = position, velocity
        return self._try_step()

    def on_reference(self, stamp_ns: int, r: float, r_dot: float) -> AxisOutput | None:
        """Take the reference of a sample; return the output once its sample is complete."""
        sample = self._slot(stamp_ns)
        if sample is None:
            return None
        sample.r, sample.r_dot = r, r_dot
        return self._try_step()

    def _slot(self, stamp_ns: int) -> _Sample | None:
        k = self.timing.sample_of(stamp_ns)
        if not self.running or k != self.next_sample:
            self.ignored += 1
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
