"""
The plant's trial protocol, free of ROS: reset, start, one command at a time, watchdog, abort.

:class:`PlantSession` holds the plant, the command gate and the trial state; the plant node
only translates messages and services into its calls, and publishes what it says. The
offline backend steps the plant through the same :func:`safe_step`. It mirrors
:class:`gist_controller.runtime.AxisRuntime` on the controllers' side. It keeps the
trial's record (what it measured and published, and the commands it applied, per
sample: as taken, before any ``command_delay``), sent once when the trial is done. From a
trial's start to its end the garbage collector is held off (:mod:`gantry_common.collector`).
"""

from __future__ import annotations

from typing import Sequence

from gantry_common import interface as api
from gantry_common.attempt import NO_ATTEMPT, AttemptId, not_announced
from gantry_common.collector import TRIALS
from gantry_common.health import Health, plant_health
from gantry_common.records import RecordBuilder, RecordTable
from gantry_common.status import TrialStatus
from gantry_common.timing import LOCKSTEP, WALL, Timing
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
    """One plant's attempts of trials: announced, reset, started, stepped, ended."""

    def __init__(self, plant: GantryPlant, timing: Timing, watchdog_timeout: float,
                 instance: str) -> None:
        """Start idle, with no trial announced; ``instance`` names this plant's lifetime."""
        self.plant = plant
        self.timing = timing
        self.watchdog_timeout = watchdog_timeout
        self.instance = instance
        self.gate = CommandGate(timing)
        self.state = api.STATE_IDLE
        self.announced: AttemptId | None = None
        self.attempt: AttemptId | None = None
        self.reason = ''
        self._last_progress = 0.0
        self._record: RecordBuilder | None = None
        self.collections = 0
        """Garbage collections inside the last trial that ended (gantry_common.collector)."""

    @property
    def sample(self) -> int:
        """Return the sample the plant is at (the one it waits for commands of)."""
        return self.plant.sample

    @property
    def trial(self) -> int | None:
        """Return the trial the plant was last reset for (None before the first reset)."""
        return None if self.attempt is None else self.attempt.trial

    def announce(self, attempt: AttemptId) -> None:
        """Note the attempt the manager announced."""
        self.announced = attempt

    def reset(self, requested: AttemptId | None) -> tuple[bool, str]:
        """
        Prepare the ``requested`` attempt from the zero state; return (success, message).

        Only the announced attempt is reset for: a request for another one is refused, to be
        asked again once the announcement has arrived (it travels apart from the request); a
        request that names none (None) is refused.
        The manager's reset wins over any trial that is not the announced attempt running:
        a trial of another attempt still running (the manager gave up on it while this
        plant was stalled or cut off) is aborted first. Only a repeat of the reset of the
        attempt already running is refused, so that a late duplicate never restarts it.
        """
        announced = self.announced
        if requested is None or announced != requested:
            return False, not_announced(requested, announced)
        superseded = ''
        if self.state == api.STATE_RUNNING:
            if announced == self.attempt:
                return False, announced.answer(
                    f'running (sample {self.sample}); a repeated reset of the running '
                    'attempt is refused')
            superseded = f'; {self.attempt} (sample {self.sample}) was stopped'
            self.abort(f'superseded by the reset for {announced}; zero force applied')
        self.attempt = announced
        self.plant.reset(announced.trial)
        self.gate = CommandGate(self.timing)
        self.state = api.STATE_READY
        self.reason = ''
        self._record = RecordBuilder(api.PLANT_RECORD_FIELDS, announced,
                                     self.timing.samples_per_trial)
        return True, announced.answer(f'reset (plant {self.instance}){superseded}')

    def start(self, requested: AttemptId | None, now: float) -> tuple[bool, str]:
        """
        Start the ``requested`` attempt, which it was reset for; on success sample 0 is next.

        A start again while that attempt runs answers success and changes nothing (the
        manager asks again when an answer is lost); the state before the call tells the
        two apart.
        """
        if requested is None:
            return False, NO_ATTEMPT
        if requested != self.attempt:
            return False, (f'cannot start {requested}: the plant is reset for '
                           f'{self.attempt or "no trial"}; reset first')
        if self.state == api.STATE_RUNNING and self.announced == self.attempt:
            return True, self.attempt.answer(f'already running (sample {self.sample})')
        if self.state != api.STATE_READY:
            return False, f'cannot start: the plant is {self.state}; call reset first'
        if self.announced != self.attempt:
            return False, (f'cannot start: reset was for {self.attempt}, but '
                           f'{self.announced} is announced; reset again')
        self.state = api.STATE_RUNNING
        TRIALS.enter(self)  # no collection until the trial ends
        self.begin(now)
        return True, self.attempt.answer('started')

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
        return self.step(self.gate.currents(), now)

    def step(self, currents: Sequence[float], now: float) -> str:
        """
        Apply ``currents`` to the current sample and integrate it; return STEPPED or ENDED.

        The one step of every mode: the currents go into the record, the plant steps
        through :func:`safe_step`, and the next sample begins at ``now`` unless the trial
        is done.
        """
        self._record.set(self.sample, 'u_x1', currents)
        violation = safe_step(self.plant, currents)
        if violation is not None:
            return self.abort(violation + '; zero force applied')
        if self.sample == self.timing.samples_per_trial:
            self.state = api.STATE_DONE
            self.collections = TRIALS.leave(self)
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
            self._record.set(self.sample, 'pos_x1', (*meas.position, *meas.velocity, *force))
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
        self.collections = TRIALS.leave(self)
        return ENDED

    def wall_clock(self) -> tuple[None, None]:
        """Return the attempt's wall-clock figures and held samples: none in lock-step."""
        return None, None

    def health(self) -> Health:
        """Return the plant's health (/diagnostics): its status, refusals and overruns."""
        overruns = self.overruns()
        return plant_health(self.status(), self.timing.samples_per_trial,
                            LOCKSTEP if overruns is None else WALL, overruns)

    def overruns(self) -> tuple[int, ...] | None:
        """Return the attempt's overruns per axis so far: none in lock-step."""
        return None

    def status(self) -> TrialStatus:
        """Return the trial status to report."""
        return TrialStatus(state=self.state, trial=self.trial or 0,
                           attempt=0 if self.attempt is None else self.attempt.attempt,
                           samples_done=self.sample, instance=self.instance,
                           rejected={r: self.gate.rejected[r] for r in REJECTION_REASONS},
                           redelivered_commands=self.gate.redeliveries, reason=self.reason)
