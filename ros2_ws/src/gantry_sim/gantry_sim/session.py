"""
The plant's trial protocol, free of ROS: reset, start, one command at a time, watchdog, abort.

:class:`PlantSession` holds the plant, the command gate and the trial state; the plant node
only translates messages and services into its calls, and publishes what it says. The
offline backend steps the plant through the same :func:`safe_step`. It mirrors
:class:`gist_controller.runtime.AxisRuntime` on the controllers' side. It keeps the
trial's record (what it measured and published, and the commands it applied, per
sample), sent once when the trial is done.
"""

from __future__ import annotations

from typing import Sequence

from gantry_common import interface as api
from gantry_common.records import RecordBuilder, RecordTable
from gantry_common.status import TrialStatus
from gantry_common.timing import Timing
from gantry_sim.lockstep import MALFORMED, NOT_RUNNING, REJECTION_REASONS, CommandGate
from gantry_sim.plant import GantryPlant, Measurement

STEPPED = 'stepped'
"""offer(): the sample was integrated; publish the next one (``session.sample``)."""
ENDED = 'ended'
"""offer(): the trial ended, done or aborted; publish the status."""


def safe_step(plant: GantryPlant, currents: Sequence[float]) -> str | None:
    """
    Check the commands, integrate one period, check the state; return a violation or None.

    The one check-step-check sequence of every layout: a command beyond the current limit
    is never applied, and a state beyond the travel limit ends the trial.
    """
    violation = plant.envelope_violation(currents)
    if violation is None:
        plant.step(currents)
        violation = plant.envelope_violation()
    return violation


class PlantSession:
    """One plant's trials: announced, reset, started, stepped in lock-step, ended."""

    def __init__(self, plant: GantryPlant, timing: Timing, watchdog_timeout: float,
                 instance: str) -> None:
        """Start idle, with no trial announced; ``instance`` names this plant's lifetime."""
        self.plant = plant
        self.timing = timing
        self.watchdog_timeout = watchdog_timeout
        self.instance = instance
        self.gate = CommandGate(timing)
        self.state = api.STATE_IDLE
        self.announced_trial: int | None = None
        self.trial: int | None = None
        self.reason = ''
        self._last_progress = 0.0
        self._record: RecordBuilder | None = None

    @property
    def sample(self) -> int:
        """Return the sample the plant is at (the one it waits for commands of)."""
        return self.plant.sample

    def announce(self, trial: int) -> None:
        """Note the trial the manager announced."""
        self.announced_trial = trial

    def reset(self) -> tuple[bool, str]:
        """Prepare the announced trial from the zero state; return (success, message)."""
        if self.state == api.STATE_RUNNING:
            return False, f'trial {self.trial} is running (sample {self.sample}); reset refused'
        if self.announced_trial is None or self.announced_trial < 1:
            return False, f'no trial announced on {api.TRIAL}; reset refused'
        self.trial = self.announced_trial
        self.plant.reset(self.trial)
        self.gate = CommandGate(self.timing)
        self.state = api.STATE_READY
        self.reason = ''
        self._record = RecordBuilder(api.PLANT_RECORD_FIELDS, self.trial,
                                     self.timing.samples_per_trial)
        return True, f'reset for trial {self.trial}'

    def start(self, now: float) -> tuple[bool, str]:
        """Start the trial it was reset for; on success sample 0 is to be published."""
        if self.state != api.STATE_READY:
            return False, f'cannot start: the plant is {self.state}; call reset first'
        if self.announced_trial != self.trial:
            return False, (f'cannot start: reset was for trial {self.trial}, but trial '
                           f'{self.announced_trial} is announced; reset again')
        self.state = api.STATE_RUNNING
        self.begin(now)
        return True, f'trial {self.trial} started'

    def begin(self, now: float) -> None:
        """Wait for the commands of the current sample, from ``now`` (wall clock)."""
        self.gate.begin(self.sample)
        self._last_progress = now

    def offer(self, stamp_ns: int, names: Sequence[str], effort: Sequence[float],
              now: float) -> str | None:
        """
        Take one command; return :data:`STEPPED`, :data:`ENDED` or None (nothing to do).

        A refused command during a trial aborts it: such a trial is never stored.
        """
        if self.state != api.STATE_RUNNING:
            self.gate.reject(NOT_RUNNING)
            return None
        reason = self.gate.offer(stamp_ns, names, effort)
        if reason is not None:
            return self.abort(f'command rejected: {reason}; zero force applied')
        if not self.gate.complete():
            return None
        currents = self.gate.currents()
        self._record.set(self.sample, 11, currents)
        violation = safe_step(self.plant, currents)
        if violation is not None:
            return self.abort(violation + '; zero force applied')
        if self.sample == self.timing.samples_per_trial:
            self.state = api.STATE_DONE
            return ENDED
        self.begin(now)
        return STEPPED

    def measure(self) -> tuple[Measurement, tuple[float, float, float]]:
        """
        Return the measurement of the current sample and the force applied before it.

        Call it once per sample, when publishing the sample (the encoder's velocity is a
        difference from the previous call); both go into the trial's record.
        """
        meas = self.plant.measure()
        force = tuple(self.plant.applied_force)
        if self._record is not None and self.state == api.STATE_RUNNING:
            self._record.set(self.sample, 2, (*meas.position, *meas.velocity, *force))
        return meas, force

    def record(self) -> RecordTable | None:
        """Return the record of the trial once it is done (None before, or if aborted)."""
        return self._record.table() if self.state == api.STATE_DONE else None

    def malformed(self, text: str) -> str | None:
        """Count an undecodable command; during a trial it aborts it."""
        if self.state != api.STATE_RUNNING:
            self.gate.reject(NOT_RUNNING)
            return None
        self.gate.reject(MALFORMED)
        return self.abort(f'command rejected: {text}; zero force applied')

    def request_abort(self, text: str) -> str | None:
        """A controller or the manager found the trial's data corrupt: abort a running trial."""
        if self.state != api.STATE_RUNNING:
            return None
        return self.abort(f'abort requested: {text}; zero force applied')

    def check_watchdog(self, now: float) -> str | None:
        """Abort a running trial whose commands have not come for ``watchdog_timeout``."""
        if self.state != api.STATE_RUNNING or now - self._last_progress <= self.watchdog_timeout:
            return None
        missing = ', '.join(self.gate.missing())
        return self.abort(f'no command from {missing} for sample {self.gate.sample} within '
                          f'{self.watchdog_timeout} s; zero force applied')

    def abort(self, reason: str) -> str:
        """Stop the trial in the safe state, zero force, with the reason; return ENDED."""
        self.plant.applied_force = (0.0, 0.0, 0.0)
        self.state = api.STATE_ABORTED
        self.reason = reason
        return ENDED

    def status(self) -> TrialStatus:
        """Return the trial status to report."""
        return TrialStatus(state=self.state, trial=self.trial or 0, samples_done=self.sample,
                           instance=self.instance,
                           rejected={r: self.gate.rejected[r] for r in REJECTION_REASONS},
                           redelivered_commands=self.gate.redeliveries, reason=self.reason)
