"""
The plant's trial protocol on the wall clock, free of ROS.

:class:`WallPlantSession` is :class:`~gantry_sim.session.PlantSession` with one change: a
command never steps the plant. The plant node's pacer calls :meth:`~WallPlantSession.tick`
at each step time, and the session integrates the sample with the commands that came in
time, holding the last current of each axis whose command did not
(:class:`~gantry_sim.wall_clock.WallGate`); a plant's ``command_delay`` then acts on the
currents so applied. Reset, start, the refusals and the attempt rules are those of
lock-step.

Two limits end an attempt, both with zero force and the reason:

- the watchdog: an axis that missed ``watchdog_timeout`` worth of consecutive samples (at
  least one) is taken for dead, as the lock-step watchdog takes a silence that long;
- ``max_overrun_fraction``: an axis whose overruns pass that share of the trial's samples
  makes the attempt too far from the commanded trial to learn from; it is run again.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

from gantry_common import interface as api
from gantry_common.attempt import AttemptId
from gantry_common.collector import TRIALS
from gantry_common.timing import ClockOptions, Timing
from gantry_common.wall_figures import WallClockFigures
from gantry_sim.lockstep import NOT_RUNNING
from gantry_sim.plant import GantryPlant
from gantry_sim.session import ENDED, STEPPED, PlantSession
from gantry_sim.wall_clock import WallGate

NS_PER_S = 1_000_000_000


class WallPlantSession(PlantSession):
    """One plant's attempts of trials, stepped on the wall clock."""

    def __init__(self, plant: GantryPlant, timing: Timing, watchdog_timeout: float,
                 instance: str, max_overrun_fraction: float) -> None:
        """Start idle; the limits are described in the module docstring."""
        if not 0.0 <= max_overrun_fraction <= 1.0:
            raise ValueError(f'max_overrun_fraction = {max_overrun_fraction!r}: must be in '
                             '0..1')
        super().__init__(plant, timing, watchdog_timeout, instance)
        self.max_overrun_fraction = max_overrun_fraction
        self.watchdog_samples = max(1, math.ceil(watchdog_timeout / timing.sample_time))
        self.wall = WallGate(timing)
        self.gate = self.wall.gate

    def reset(self, requested: AttemptId | None) -> tuple[bool, str]:
        """Reset as in lock-step, with a new account of the deadlines."""
        ok, message = super().reset(requested)
        if ok:
            self.wall = WallGate(self.timing)
            self.gate = self.wall.gate
        return ok, message

    def begin(self, now: float) -> None:
        """Open the current sample, whose state is sent at ``now`` (monotonic, s)."""
        self.wall.open(self.sample, round(now * NS_PER_S))
        self._last_progress = now

    def offer(self, stamp_ns: int, names: Sequence[str], effort: Sequence[float],
              now: float) -> str | None:
        """Take one command at ``now``; a refused one aborts the trial (ENDED), else None."""
        if self.state != api.STATE_RUNNING:
            self.gate.reject(NOT_RUNNING)
            return None
        reason = self.wall.offer(stamp_ns, names, effort, round(now * NS_PER_S))
        if reason is not None:
            return self.abort(f'command rejected: {reason}; zero force applied')
        return None

    def tick(self, now: float) -> str | None:
        """
        Step the open sample at its deadline ``now``: return STEPPED, ENDED or None.

        None when no trial runs. On STEPPED the next sample is open and to be published.
        """
        if self.state != api.STATE_RUNNING:
            return None
        k = self.sample
        currents = self.wall.close()
        problem = self._limit_passed(k)
        if problem is not None:
            return self.abort(problem + '; zero force applied')
        return self.step(currents, now)

    def check_watchdog(self, now: float) -> str | None:
        """Nothing to do between ticks: :meth:`tick` counts the misses."""
        return None

    def overruns(self) -> tuple[int, ...]:
        """Return the attempt's overruns per axis so far (cheap: the health reads it)."""
        return self.wall.account.overruns()

    def figures(self) -> WallClockFigures:
        """Return the deadline figures of the current (or last) attempt, collections too."""
        running = self.state == api.STATE_RUNNING
        return dataclasses.replace(self.wall.account.figures(), collections=(
            TRIALS.collections_since(self) if running else self.collections))

    def held(self) -> dict[str, tuple[int, ...]]:
        """Return each axis's samples whose command was held, in the current attempt."""
        return {axis: self.wall.account.held_samples(axis) for axis in self.wall.axes}

    def wall_clock(self) -> tuple[WallClockFigures, dict[str, tuple[int, ...]]]:
        """Return the attempt's figures and held samples (what its record and status send)."""
        return self.figures(), self.held()

    def _limit_passed(self, k: int) -> str | None:
        account = self.wall.account
        for axis in self.wall.axes:
            run = account.consecutive_misses(axis)
            if run >= self.watchdog_samples:
                return (f'no command from {axis} for {run} consecutive samples (to sample '
                        f'{k}, {self.watchdog_timeout} s)')
        limit = self.max_overrun_fraction * self.timing.samples_per_trial
        for axis, overruns in zip(self.wall.axes, account.overruns()):
            if overruns > limit:
                return (f'{axis} missed {overruns} deadlines by sample {k}, more than '
                        f'{self.max_overrun_fraction:g} of the {self.timing.samples_per_trial}'
                        ' samples')
        return None


def make_session(plant: GantryPlant, timing: Timing, watchdog_timeout: float, instance: str,
                 clock: ClockOptions) -> PlantSession:
    """Return the plant's session for ``clock``: lock-step, or paced on the wall clock."""
    if clock.wall:
        return WallPlantSession(plant, timing, watchdog_timeout, instance,
                                clock.max_overrun_fraction)
    return PlantSession(plant, timing, watchdog_timeout, instance)


__all__ = ['ENDED', 'STEPPED', 'WallPlantSession', 'make_session']
