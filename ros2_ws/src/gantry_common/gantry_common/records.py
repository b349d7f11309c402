"""
Whole-trial records, free of ROS: one table per sender, sent once at the end of a trial.

The manager takes no per-sample message. Instead the plant and each controller keep what
they published, received and computed at every sample, and send it as one table when the
trial completes (:data:`gantry_common.interface.PLANT_RECORD_FIELDS`,
:data:`~gantry_common.interface.CONTROLLER_RECORD_FIELDS`). On the wire a table is a typed
``gantry_interfaces/PlantRecord`` or ``ControllerRecord``, one array per series
(:mod:`gantry_common.messages`); the cores see the same table, value for value.
Every table begins with the trial and attempt it is of (:data:`RECORD_KEYS`), so that a
record of an earlier attempt that arrives late is told apart.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from gantry_common.attempt import AttemptId

RECORD_KEYS = ('trial', 'attempt', 'k')
"""The first fields of every record: the attempt it belongs to, and the sample."""


class RecordError(ValueError):
    """A record table is malformed or not the one expected; the message says why."""


@dataclass(frozen=True)
class RecordTable:
    """A trial's table from one sender: ``data[k, i]`` is field ``fields[i]`` at sample k."""

    fields: tuple[str, ...]
    data: np.ndarray

    def column(self, name: str) -> np.ndarray:
        """Return one field over all samples."""
        return self.data[:, self.fields.index(name)]

    def block(self, first: str, count: int) -> np.ndarray:
        """Return ``count`` adjacent fields from ``first`` on, over all samples."""
        start = self.fields.index(first)
        return self.data[:, start:start + count]

    @property
    def attempt_id(self) -> AttemptId | None:
        """Return the attempt the table is of (its constant first row), None if unfit."""
        try:
            trial, attempt = (float(self.data[0, self.fields.index(f)])
                              for f in ('trial', 'attempt'))
            return AttemptId(int(trial), int(attempt)) if (trial, attempt) == (
                int(trial), int(attempt)) else None
        except (ValueError, IndexError):
            return None

    def check(self, fields: Sequence[str], attempt: AttemptId, samples: int,
              source: str) -> None:
        """Raise RecordError unless this is a finite table of ``fields`` for the attempt."""
        if tuple(fields) != self.fields:
            raise RecordError(f'{source}: fields {list(self.fields)}, expected {list(fields)}')
        if self.data.shape != (samples, len(fields)):
            raise RecordError(f'{source}: {self.data.shape[0]} rows of {self.data.shape[1]}, '
                              f'expected {samples} of {len(fields)}')
        for name, value in (('trial', attempt.trial), ('attempt', attempt.attempt)):
            if not np.array_equal(self.column(name), np.full(samples, float(value))):
                raise RecordError(f'{source}: not a record of {attempt}')
        if not np.array_equal(self.column('k'), np.arange(samples, dtype=float)):
            raise RecordError(f'{source}: samples are not 0..{samples - 1} in order')
        bad = ~np.isfinite(self.data)
        if bad.any():
            k, i = (int(v) for v in np.argwhere(bad)[0])
            raise RecordError(f'{source}: non-finite {self.fields[i]} at sample {k} '
                              f'({int(bad.sum())} values)')


class RecordBuilder:
    """Collect the rows of one trial's table, sample by sample, in order."""

    def __init__(self, fields: Sequence[str], attempt: AttemptId, samples: int) -> None:
        """Prepare N empty rows of ``fields`` (which begin trial, attempt, k)."""
        self.fields = tuple(fields)
        if self.fields[:3] != RECORD_KEYS:
            raise ValueError(f'record fields must begin with {RECORD_KEYS}')
        self._start = {name: i for i, name in enumerate(self.fields)}
        self.data = np.full((samples, len(self.fields)), np.nan)
        self.data[:, 0] = attempt.trial
        self.data[:, 1] = attempt.attempt
        self.data[:, 2] = np.arange(samples)

    def set(self, k: int, first: str, values: Sequence[float]) -> None:
        """Fill row k from field ``first`` on with ``values``."""
        start = self._start[first]
        self.data[k, start:start + len(values)] = values

    def table(self) -> RecordTable:
        """Return the table (a copy)."""
        return RecordTable(self.fields, self.data.copy())
