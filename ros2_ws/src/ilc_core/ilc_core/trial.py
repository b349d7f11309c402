"""
One trial's record: what every layout collects per sample, and what follows from it.

The offline runner and the manager node both fill a :class:`TrialRecorder` sample by
sample; the finished :class:`TrialRecord` gives the Table II metrics and the next
memory, so both layouts derive their results through the same code. Before a record is
scored, :meth:`TrialRecorder.problems` lists whatever makes it unfit to keep: missing
samples, non-finite values, commands that differ from what the controllers say they sent.
Conflicts between the nodes' tables are found before, by :func:`ilc_core.trial_records.assemble`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from gantry_common.interface import AXES, DIAGNOSTIC_FIELDS
from gist_controller.laws import AxisOutput
from ilc_core.memory import LearningMemory
from ilc_core.metrics import trial_metrics

U_ILC = DIAGNOSTIC_FIELDS.index('u_ilc')
SERIES_COLUMNS = (
    ('k', 't', 'r', 'r_dot')
    + tuple(f'pos_{a}' for a in AXES) + tuple(f'vel_{a}' for a in AXES)
    + tuple(f'{a}_{f}' for a in AXES for f in DIAGNOSTIC_FIELDS)
)
"""Columns of a per-trial series file."""


@dataclass(frozen=True)
class TrialRecord:
    """The time series of one finished trial, sample k = 0..N-1 in rows."""

    trial: int
    time: np.ndarray          # (N,) s
    reference: np.ndarray     # (N,) m
    reference_rate: np.ndarray  # (N,) m/s
    position: np.ndarray      # (N, 3) m
    velocity: np.ndarray      # (N, 3) m/s
    diagnostics: np.ndarray   # (N, 3, 7): s, phi, rho, v, u_st, u_ilc, u per axis

    def diagnostic(self, name: str) -> np.ndarray:
        """Return one diagnostic for all axes, shape (N, 3)."""
        return self.diagnostics[:, :, DIAGNOSTIC_FIELDS.index(name)]

    def metrics(self) -> dict[str, float]:
        """Return the Table II indices and tv_u of this trial."""
        return trial_metrics(self.position, self.reference, self.diagnostic('s'),
                             self.diagnostic('u'))

    def next_memory(self, fingerprint: str) -> LearningMemory:
        """Return m_{i+1}: the u_ilc profile this trial applied."""
        return LearningMemory(self.trial + 1, self.diagnostics[:, :, U_ILC].copy(),
                              fingerprint)

    def series(self) -> np.ndarray:
        """Return the series as one float table with :data:`SERIES_COLUMNS`."""
        n = self.time.shape[0]
        return np.column_stack([
            np.arange(n, dtype=float), self.time, self.reference, self.reference_rate,
            self.position, self.velocity, self.diagnostics.reshape(n, -1)])


class TrialRecorder:
    """Collect one trial sample by sample, in any order, once each (a repeat is ignored)."""

    def __init__(self, trial: int, samples: int) -> None:
        """Prepare empty slots for ``samples`` samples of trial ``trial``."""
        self.trial = trial
        self.samples = samples
        self._time: list[float | None] = [None] * samples
        self._ref: list[tuple[float, float] | None] = [None] * samples
        self._state: list[tuple[Sequence[float], Sequence[float]] | None] = [None] * samples
        self._diag: list[list[AxisOutput | None]] = [[None] * len(AXES) for _ in range(samples)]
        self._commands: list[list[float | None]] | None = None

    def expect_commands(self) -> None:
        """Also check every axis's command of every sample against its output u."""
        self._commands = [[None] * len(AXES) for _ in range(self.samples)]

    def add_command(self, k: int, axis: int, u: float) -> None:
        """Record the command of one axis at sample k (as the plant received it)."""
        if self._commands is not None:
            self._commands[k][axis] = u

    def add_state(self, k: int, t: float, position: Sequence[float],
                  velocity: Sequence[float]) -> None:
        """Record the measurement of sample k taken at time t."""
        if self._state[k] is not None:
            return
        self._time[k] = t
        self._state[k] = (tuple(position), tuple(velocity))

    def add_reference(self, k: int, r: float, r_dot: float) -> None:
        """Record the reference of sample k."""
        if self._ref[k] is not None:
            return
        self._ref[k] = (r, r_dot)

    def add_output(self, k: int, axis: int, output: AxisOutput) -> None:
        """Record the controller output of one axis at sample k."""
        if self._diag[k][axis] is not None:
            return
        self._diag[k][axis] = output

    def missing(self) -> int:
        """Return how many samples lack their state or any axis output."""
        return sum(1 for k in range(self.samples)
                   if self._state[k] is None or self._ref[k] is None
                   or any(d is None for d in self._diag[k]))

    def problems(self, limit: int = 3) -> list[str]:
        """
        Return why this trial must not be scored or learned from; empty when it may be.

        At most ``limit`` lines per kind, with the count of the rest.
        """
        found: list[str] = []
        missing = self.missing()
        if missing:
            found.append(f'{missing} of {self.samples} samples incomplete')
            return found
        record = self.finish()
        for name, values in (('position', record.position), ('velocity', record.velocity),
                             ('reference', record.reference),
                             ('reference rate', record.reference_rate),
                             ('controller output', record.diagnostics)):
            bad = ~np.isfinite(values)
            if bad.any():
                k = int(np.argwhere(bad)[0][0])
                found.append(f'non-finite {name} at sample {k} ({int(bad.sum())} values)')
        if self._commands is not None:
            u = record.diagnostic('u')
            wrong = [(k, j) for k in range(self.samples) for j in range(len(AXES))
                     if self._commands[k][j] is None
                     or self._commands[k][j] != u[k, j]]
            for k, j in wrong[:limit]:
                got = self._commands[k][j]
                found.append(f'command of {AXES[j]} at sample {k} is '
                             f'{"missing" if got is None else repr(got)}, its controller '
                             f'sent u = {u[k, j]!r}')
            if len(wrong) > limit:
                found.append(f'{len(wrong) - limit} more commands differ')
        return found

    def finish(self) -> TrialRecord:
        """Return the record; raises ValueError if any sample is missing."""
        missing = self.missing()
        if missing:
            raise ValueError(f'trial {self.trial}: {missing} of {self.samples} samples missing')
        return TrialRecord(
            trial=self.trial,
            time=np.array(self._time, dtype=float),
            reference=np.array([r for r, _ in self._ref], dtype=float),
            reference_rate=np.array([rd for _, rd in self._ref], dtype=float),
            position=np.array([p for p, _ in self._state], dtype=float),
            velocity=np.array([v for _, v in self._state], dtype=float),
            diagnostics=np.array(self._diag, dtype=float),
        )
