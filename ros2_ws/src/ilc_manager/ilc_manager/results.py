"""
The results folder that both backends write, in the same format.

``summary.json`` (config and one object per iteration), ``metrics.csv`` (the same
numbers), ``series/trial_NNNN.csv`` (the per-sample time series) and ``memory/`` (the
learned feedforward, one file per trial). Floats are written with ``repr``, which
round-trips exactly, so two runs can be compared bit for bit.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from ilc_manager.memory import LearningMemory, atomic_write_text, save_memory
from ilc_manager.metrics import METRIC_KEYS
from ilc_manager.trial import SERIES_COLUMNS, TrialRecord

RESULTS_FORMAT = 'gist-ilc-results/1'
SUMMARY = 'summary.json'
METRICS = 'metrics.csv'
SERIES_DIR = 'series'
MEMORY_DIR = 'memory'
ALLOWED_BEFORE = ('logs',)
"""What a new results folder may already hold: the node logs of its own run."""


class ResultsError(RuntimeError):
    """The output folder cannot be used (it holds another run, or is not writable)."""


def series_file_name(trial: int) -> str:
    """Return the file name of one trial's time series."""
    return f'trial_{trial:04d}.csv'


def write_series(record: TrialRecord, path: Path) -> None:
    """Write one trial's time series as CSV with exact (repr) floats."""
    table = record.series()
    buffer = io.StringIO()
    buffer.write(','.join(SERIES_COLUMNS) + '\n')
    for row in table.tolist():
        buffer.write(str(int(row[0])) + ',' + ','.join(map(repr, row[1:])) + '\n')
    atomic_write_text(path, buffer.getvalue())


def read_series(path: Path) -> dict[str, np.ndarray]:
    """Read a series CSV back into ``{column: array}``."""
    with open(path, newline='') as handle:
        reader = csv.reader(handle)
        header = next(reader)
        if tuple(header) != SERIES_COLUMNS:
            raise ValueError(f'{path}: unexpected columns')
        rows = np.array([[float(v) for v in row] for row in reader])
    return {name: rows[:, i] for i, name in enumerate(header)}


def check_output_folder(root: Path) -> None:
    """Raise ResultsError unless ``root`` is absent or empty (bar its own node logs)."""
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise ResultsError(f'{root}: exists and is not a folder')
    if root.is_dir() and any(p.name not in ALLOWED_BEFORE for p in root.iterdir()):
        raise ResultsError(f'{root}: folder is not empty (it holds another run); '
                           'choose a new --out folder or remove this one')


class ResultsFolder:
    """
    Write an experiment's results as it runs; each trial is saved as soon as it ends.

    A new folder must be absent or empty: a folder that holds another run is refused,
    so nothing is overwritten silently.
    """

    def __init__(self, root: Path, config: dict[str, Any], backend: str,
                 trials: int) -> None:
        """Create the folder layout (user-only permissions) and the initial summary."""
        self.root = Path(root)
        check_output_folder(self.root)
        try:
            for folder in (self.root, self.root / SERIES_DIR, self.root / MEMORY_DIR):
                folder.mkdir(mode=0o750, parents=True, exist_ok=True)
                os.chmod(folder, 0o750)
        except OSError as exc:
            raise ResultsError(f'{self.root}: cannot create the results folder: {exc}') from None
        self.summary: dict[str, Any] = {
            'format': RESULTS_FORMAT, 'backend': backend, 'trials_requested': trials,
            'status': 'running', 'config': config, 'iterations': [],
        }
        self._write_summary()

    @property
    def memory_dir(self) -> Path:
        """Return the folder of the persisted memories."""
        return self.root / MEMORY_DIR

    def add_trial(self, record: TrialRecord, next_memory: LearningMemory,
                  extra: dict[str, Any] | None = None) -> dict[str, Any]:
        """Persist one finished trial: series, next memory, summary and metrics."""
        write_series(record, self.root / SERIES_DIR / series_file_name(record.trial))
        save_memory(next_memory, self.memory_dir)
        entry: dict[str, Any] = {'iteration': record.trial, **record.metrics()}
        if extra:
            entry.update(extra)
        self.summary['iterations'].append(entry)
        self._write_summary()
        self._write_metrics()
        return entry

    def finish(self, status: str = 'complete', reason: str | None = None) -> None:
        """Mark the run finished (``complete``, ``failed`` or ``interrupted``)."""
        self.summary['status'] = status
        if reason:
            self.summary['reason'] = reason
        self._write_summary()

    def _write_summary(self) -> None:
        atomic_write_text(self.root / SUMMARY, json.dumps(self.summary, indent=2) + '\n')

    def _write_metrics(self) -> None:
        buffer = io.StringIO()
        buffer.write(','.join(('iteration',) + METRIC_KEYS) + '\n')
        for entry in self.summary['iterations']:
            buffer.write(','.join([str(entry['iteration'])]
                                  + [repr(entry[key]) for key in METRIC_KEYS]) + '\n')
        atomic_write_text(self.root / METRICS, buffer.getvalue())


def load_summary(root: Path) -> dict[str, Any]:
    """Read a results folder's summary.json."""
    return json.loads((Path(root) / SUMMARY).read_text())
