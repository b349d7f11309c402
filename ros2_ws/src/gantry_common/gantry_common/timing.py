"""
The sample clock shared by plant, controllers and manager.

Sample ``k`` happens at ``t_k = k * Ts``. Stamps are whole nanoseconds, so the
sample period must be a whole number of nanoseconds: then ``k * Ts`` has one
exact integer stamp and a node can recover ``k`` from a stamp without rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

from gantry_common.realtime import (ALL_CPUS, PRIORITY_RANGE, RealtimeRequest, TIMER_SLACK_NS,
                                    parse_cpus)
from gantry_common.spec import ConfigError, param, validate_fields

NANOSECONDS_PER_SECOND = 1_000_000_000


@dataclass(frozen=True)
class Timing:
    """Sample period and trial length."""

    sample_time: float = param('Sample period Ts; a whole number of nanoseconds', 's',
                               low=0.0, low_open=True, high=1.0)
    samples_per_trial: int = param('Samples per trial N (k = 0..N-1)', '', low=1)

    def __post_init__(self) -> None:
        """Validate, and check that Ts is a whole number of nanoseconds."""
        validate_fields(self, '')
        ns = self.sample_time * NANOSECONDS_PER_SECOND
        if abs(ns - round(ns)) > 1e-6 or round(ns) < 1:
            raise ConfigError(
                f'sample_time = {self.sample_time!r}: must be a whole number of nanoseconds')

    @property
    def sample_time_ns(self) -> int:
        """Return Ts in integer nanoseconds."""
        return int(round(self.sample_time * NANOSECONDS_PER_SECOND))

    @property
    def duration(self) -> float:
        """Return the trial length N * Ts in seconds."""
        return self.samples_per_trial * self.sample_time

    def time_of(self, k: int) -> float:
        """Return t_k = k * Ts in seconds (the float every layout uses)."""
        return k * self.sample_time

    def stamp_ns(self, k: int) -> int:
        """Return the exact stamp of sample k in nanoseconds."""
        return k * self.sample_time_ns

    def sample_of(self, stamp_ns: int) -> int | None:
        """Return k for an exact sample stamp, or None if the stamp is between samples."""
        k, rest = divmod(stamp_ns, self.sample_time_ns)
        return k if rest == 0 else None


LOCKSTEP = 'lockstep'
"""The plant steps a sample once it holds every axis's command for it: exact, repeatable."""
WALL = 'wall'
"""The plant steps every Ts on the monotonic clock; a command that comes late is not waited for."""
CLOCK_MODES = (LOCKSTEP, WALL)


@dataclass(frozen=True)
class ClockOptions:
    """How the plant paces a trial, and whether it may end early (the ``timing`` block)."""

    mode: str = param(
        'lockstep: the plant steps a sample once it holds every command (bit-exact, the '
        'default); wall: it steps sample k at t0 + k Ts on the monotonic clock, applying the '
        'newest command of each axis and counting a late one as an overrun', '',
        choices=CLOCK_MODES)
    max_overrun_fraction: float = param(
        'Wall clock: an axis whose overruns pass this share of the samples aborts the '
        'attempt, which is run again and never stored', '', low=0.0, high=1.0)
    allow_short_trial: bool = param(
        'true lets a trial end before the reference has moved and settled (N Ts shorter '
        'than reference.move_time plus its settle): a quick run of the start of the move')
    realtime: bool = param(
        "Wall clock: the loop threads (the plant's pacer, each controller's computing "
        'thread) ask for SCHED_FIFO at realtime_priority, the CPUs realtime_cpus and '
        f'{TIMER_SLACK_NS // 1000} us timer slack; a refusal is warned of once per node and the '
        'run goes on. The manager and the bag writers keep normal priority; lock-step ignores it')
    realtime_priority: int = param(
        "SCHED_FIFO priority of the loop threads with realtime (50, as ros2_control's "
        "controller manager: above every normal thread, below the kernel's own at 99)", '',
        low=PRIORITY_RANGE[0], high=PRIORITY_RANGE[1])
    realtime_cpus: str = param(
        f'CPUs of the loop threads with realtime: {ALL_CPUS} (as the process has them) or a '
        "Linux CPU list such as '1' or '0-1,3' (quoted, a string)")

    def __post_init__(self) -> None:
        """Validate every field, and the CPU list's syntax."""
        parse_cpus(self.realtime_cpus)  # first: names the field when a bare number is given
        validate_fields(self, 'timing')

    @property
    def realtime_request(self) -> RealtimeRequest | None:
        """Return what the loop threads ask for: None unless real time on the wall clock."""
        if not (self.wall and self.realtime):
            return None
        return RealtimeRequest(self.realtime_priority, parse_cpus(self.realtime_cpus))

    @property
    def wall(self) -> bool:
        """Return True when the plant runs on the wall clock."""
        return self.mode == WALL


LOCKSTEP_CLOCK = ClockOptions(mode=LOCKSTEP, max_overrun_fraction=0.02,
                              allow_short_trial=False, realtime=False, realtime_priority=50,
                              realtime_cpus=ALL_CPUS)
"""The default: lock-step (the overrun limit and real time act only on the wall clock),
whole trials."""
