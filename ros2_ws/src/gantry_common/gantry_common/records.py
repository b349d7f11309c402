"""
Whole-trial records, free of ROS: one table per sender, sent once at the end of a trial.

The manager takes no per-sample message. Instead the plant and each controller keep what
they published, received and computed at every sample, and send it as one table when the
trial completes (:data:`gantry_common.interface.PLANT_RECORD_FIELDS`,
:data:`~gantry_common.interface.CONTROLLER_RECORD_FIELDS`). On the wire a table is a
``std_msgs/Float64MultiArray`` (:func:`gantry_common.messages.record_to_message`): two
dimensions, ``sample`` (size N, stride N F) and the comma-joined field names (size F).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np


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

    @property
    def trial(self) -> int:
        """Return the trial the table is of (its ``trial`` column, constant)."""
        return int(self.data[0, self.fields.index('trial')])

    def check(self, fields: Sequence[str], trial: int, samples: int, source: str) -> None:
        """Raise RecordError unless this is a finite table of ``fields`` for the trial."""
        if tuple(fields) != self.fields:
            raise RecordError(f'{source}: fields {list(self.fields)}, expected {list(fields)}')
        if self.data.shape != (samples, len(fields)):
            raise RecordError(f'{source}: {self.data.shape[0]} rows of {self.data.shape[1]}, '
                              f'expected {samples} of {len(fields)}')
        if not np.array_equal(self.column('trial'), np.full(samples, float(trial))):
            raise RecordError(f'{source}: not a record of trial {trial}')
        if not np.array_equal(self.column('k'), np.arange(samples, dtype=float)):
            raise RecordError(f'{source}: samples are not 0..{samples - 1} in order')
        bad = ~np.isfinite(self.data)
        if bad.any():
            k, i = (int(v) for v in np.argwhere(bad)[0])
            raise RecordError(f'{source}: non-finite {self.fields[i]} at sample {k} '
                              f'({int(bad.sum())} values)')


class RecordBuilder:
    """Collect the rows of one trial's table, sample by sample, in order."""

    def __init__(self, fields: Sequence[str], trial: int, samples: int) -> None:
        """Prepare N empty rows of ``fields`` for ``trial``."""
        self.fields = tuple(fields)
        self.data = np.full((samples, len(self.fields)), np.nan)
        self.data[:, 0] = trial
        self.data[:, 1] = np.arange(samples)

    def set(self, k: int, start: int, values: Sequence[float]) -> None:
        """Fill row k from field index ``start`` on with ``values``."""
        self.data[k, start:start + len(values)] = values

    def table(self) -> RecordTable:
        """Return the table (a copy)."""
        return RecordTable(self.fields, self.data.copy())
