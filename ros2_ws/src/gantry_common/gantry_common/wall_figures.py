"""
The timing figures of a trial on the wall clock, as they travel and are stored; free of ROS.

The plant counts them (:class:`gantry_sim.wall_clock.WallClockAccount`) and sends them in
its record and status (``gantry_interfaces/WallClockStats``,
:func:`gantry_common.messages.wall_to_message`); the manager puts them into the trial's
summary entry (:func:`summary_fields`). In lock-step there is no deadline:
:func:`lockstep_figures` are all zero.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

from gantry_common.interface import AXES
from gantry_common.timing import LOCKSTEP, WALL

SUMMARY_PREFIX = 'wall_'
"""The summary keys of the figures start so (only in wall-clock mode)."""


@dataclass(frozen=True)
class WallClockFigures:
    """
    Overruns, latencies and step periods of one trial (s; counts per axis in axis order).

    ``collections`` counts the garbage collections that ran in the plant's process inside
    the trial (:mod:`gantry_common.collector`).

    ``latency_histogram`` counts the commands in bins of ``latency_bin_width`` from 0; its
    last bin also counts every longer latency.
    """

    mode: str
    overruns: tuple[int, ...]
    longest_miss_run: int = 0
    latency_p50: float = 0.0
    latency_p99: float = 0.0
    latency_max: float = 0.0
    period_mean: float = 0.0
    period_std: float = 0.0
    period_worst: float = 0.0
    collections: int = 0
    samples: int = 0
    latency_bin_width: float = 0.0
    latency_histogram: tuple[int, ...] = field(default=())

    @property
    def total_overruns(self) -> int:
        """Return the overruns of every axis together."""
        return sum(self.overruns)

    def miss_rate(self) -> tuple[float, ...]:
        """Return each axis's overruns as a fraction of the samples."""
        return tuple(n / self.samples if self.samples else 0.0 for n in self.overruns)


def lockstep_figures(samples: int) -> WallClockFigures:
    """Return the figures of a lock-step trial of ``samples`` samples: no deadline, zeros."""
    return WallClockFigures(mode=LOCKSTEP, overruns=(0,) * len(AXES), samples=samples)


def summary_fields(figures: WallClockFigures,
                   skipped: Mapping[str, Sequence[int]] | None = None) -> dict[str, Any]:
    """
    Return the figures as the flat keys of a trial's summary entry (wall-clock mode).

    Overruns and miss rates per axis, the samples each controller skipped (``skipped``, of
    its record; every one is also an overrun), the longest run of misses, the latencies and
    periods in seconds, and the latency histogram (bin width and counts).
    """
    if figures.mode != WALL:
        raise ValueError(f'figures of mode {figures.mode!r}: only a wall-clock trial has them')
    out: dict[str, Any] = {}
    skipped = skipped or {}
    for axis, count, rate in zip(AXES, figures.overruns, figures.miss_rate()):
        out[f'{SUMMARY_PREFIX}overruns_{axis}'] = count
        out[f'{SUMMARY_PREFIX}miss_rate_{axis}'] = rate
    for axis in AXES:
        out[f'{SUMMARY_PREFIX}skipped_{axis}'] = len(skipped.get(axis, ()))
    out[f'{SUMMARY_PREFIX}longest_miss_run'] = figures.longest_miss_run
    for name in ('latency_p50', 'latency_p99', 'latency_max', 'period_mean', 'period_std',
                 'period_worst', 'collections'):
        out[SUMMARY_PREFIX + name] = getattr(figures, name)
    out[f'{SUMMARY_PREFIX}latency_bin_width'] = figures.latency_bin_width
    out[f'{SUMMARY_PREFIX}latency_histogram'] = list(figures.latency_histogram)
    return out


SCALAR_SUMMARY_KEYS = tuple(
    [f'{SUMMARY_PREFIX}overruns_{a}' for a in AXES]
    + [f'{SUMMARY_PREFIX}miss_rate_{a}' for a in AXES]
    + [f'{SUMMARY_PREFIX}skipped_{a}' for a in AXES]
    + [SUMMARY_PREFIX + n for n in ('longest_miss_run', 'latency_p50', 'latency_p99',
                                    'latency_max', 'period_mean', 'period_std',
                                    'period_worst', 'collections')])
"""The scalar keys of :func:`summary_fields`, in order: the wall columns of metrics.csv."""
