"""
The results folder that both backends write, in the same format.

``summary.json`` (config and one object per iteration), ``metrics.csv`` (the same
numbers), ``series/trial_NNNN.csv`` (the per-sample time series), ``memory/`` (the
learned feedforward, one file per trial) and, from the graph, ``bags/trial_NNNN`` (the
rosbags). Floats are written with ``repr``, which round-trips exactly, so two runs can be
compared bit for bit.
"""

from __future__ import annotations

import copy
import csv
import io
import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from gantry_common.files import atomic_write_text, describe_os_error
from gantry_common.interface import AXES
from gantry_common.wall_figures import SCALAR_SUMMARY_KEYS, SUMMARY_PREFIX
from ilc_core.memory import LearningMemory, load_memory, memory_file_name, save_memory
from ilc_core.metrics import METRIC_KEYS
from ilc_core.scenario import Scenario
from ilc_core.trial import SERIES_COLUMNS, TrialRecord

RESULTS_FORMAT = 'gist-ilc-results/1'
SUMMARY = 'summary.json'
METRICS = 'metrics.csv'
SERIES_DIR = 'series'
MEMORY_DIR = 'memory'
BAGS_DIR = 'bags'
"""The graph's rosbags, one folder per trial (:func:`bag_name`)."""
ALLOWED_BEFORE = ('logs',)
"""What a new results folder may already hold: the node logs of its own run."""
SOURCES = 'scenario_sources.json'
"""Where each scenario value came from: {name: packaged file, --config file or --set}."""
CHECKS_FILE = 'convergence.json'
"""A learning run's convergence checks (ilc_core.convergence.write_checks)."""


class ResultsError(RuntimeError):
    """The output folder cannot be used (it holds another run, or is not writable)."""


def series_file_name(trial: int) -> str:
    """Return the file name of one trial's time series."""
    return f'trial_{trial:04d}.csv'


def bag_name(trial: int) -> str:
    """Return the folder name of one trial's rosbag in :data:`BAGS_DIR`."""
    return f'trial_{trial:04d}'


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


def check_output_folder(root: Path, resume: bool = False) -> None:
    """
    Raise ResultsError unless ``root`` can take the run, before anything is started.

    A new run needs a folder that is absent or empty (bar its own node logs) in a folder
    that exists: only the last folder of the path is created, so a mistyped path leaves no
    stray folders. ``resume`` needs a folder that holds a run (its summary).
    """
    root = Path(root)
    if resume:
        if not (root / SUMMARY).is_file():
            state = 'does not exist' if not root.exists() else f'holds no {SUMMARY}'
            raise ResultsError(f'{root}: no results to resume (the folder {state}); '
                               '--resume completes an unfinished run in the --out folder '
                               'that run wrote')
        return
    if root.exists() and not root.is_dir():
        raise ResultsError(f'{root}: exists and is not a folder')
    if root.is_dir() and any(p.name not in ALLOWED_BEFORE for p in root.iterdir()):
        raise ResultsError(f'{root}: folder is not empty (it holds another run); '
                           'choose a new --out folder or remove this one')
    parent = root.absolute().parent
    if not parent.is_dir():
        raise ResultsError(f'{root}: the folder {parent} does not exist; only the last '
                           'folder of the path is created: create its parent first')


def trial_entry(record: TrialRecord, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Return the summary entry of one trial: its iteration, metrics and extra counts."""
    entry: dict[str, Any] = {'iteration': record.trial, **record.metrics()}
    if extra:
        entry.update(extra)
    return entry


class ResultsFolder:
    """
    Write an experiment's results as it runs; each trial is saved as soon as it ends.

    A new folder must be absent or empty: a folder that holds another run is refused,
    so nothing is overwritten silently. :meth:`resume` reopens an unfinished run of the
    same configuration instead. Per trial the series, the next memory and the bag are
    written first and the summary last: a trial counts as done once it is in
    summary.json, so a crash at any point leaves a consistent folder.
    """

    def __init__(self, root: Path, config: dict[str, Any], backend: str,
                 trials: int, _summary: dict[str, Any] | None = None) -> None:
        """Create the folder layout (user-only permissions) and the initial summary."""
        self.root = Path(root)
        if _summary is not None:
            self.summary = _summary
            return
        check_output_folder(self.root)
        try:
            for folder in (self.root, self.root / SERIES_DIR, self.root / MEMORY_DIR):
                folder.mkdir(mode=0o750, exist_ok=True)
                os.chmod(folder, 0o750)
        except OSError as exc:
            raise ResultsError(f'{self.root}: cannot create the results folder: {exc}') from None
        self.summary: dict[str, Any] = {
            'format': RESULTS_FORMAT, 'backend': backend, 'trials_requested': trials,
            'status': 'running', 'config': config, 'iterations': [],
            'aborted_attempts': [], 'resumed_at': [],
        }
        self._write_summary()

    @classmethod
    def resume(cls, root: Path, config: dict[str, Any], trials: int) -> 'ResultsFolder':
        """
        Reopen an unfinished run of the same configuration at its next trial.

        Files of the unfinished trial (series, bag, a half-written bag) are removed; the
        finished trials and their memories are kept as they are.
        """
        root = Path(root)
        try:
            summary = load_summary(root)
        except (OSError, ValueError) as exc:
            raise ResultsError(f'{root}: no results to resume ({exc})') from None
        if summary.get('format') != RESULTS_FORMAT:
            raise ResultsError(f'{root}/{SUMMARY}: not a {RESULTS_FORMAT} summary')
        if summary.get('config') != config:
            old, new = summary.get('config') or {}, config
            keys = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
            raise ResultsError(f'{root}: the run was made with another configuration '
                               f'(differs in: {", ".join(keys)}); cannot resume')
        done = [entry['iteration'] for entry in summary['iterations']]
        if done != list(range(1, len(done) + 1)):
            raise ResultsError(f'{root}/{SUMMARY}: iterations {done} are not 1..n')
        if len(done) >= trials:
            raise ResultsError(f'{root}: {len(done)} trials are already done; nothing to '
                               'resume (ask for more --trials)')
        folder = cls(root, config, summary.get('backend', ''), trials, _summary=summary)
        next_trial = len(done) + 1
        for path in [folder.root / SERIES_DIR / series_file_name(next_trial),
                     *folder.root.glob(f'{BAGS_DIR}/{bag_name(next_trial)}*')]:
            if path.is_dir():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()
        summary['trials_requested'] = trials
        summary['status'] = 'running'
        summary.pop('reason', None)
        summary.setdefault('resumed_at', []).append(next_trial)
        folder._write_summary()
        folder.heal()
        return folder

    @property
    def memory_dir(self) -> Path:
        """Return the folder of the persisted memories."""
        return self.root / MEMORY_DIR

    @property
    def trials_done(self) -> int:
        """Return how many trials are complete (in the summary)."""
        return len(self.summary['iterations'])

    def next_memory_path(self) -> Path:
        """Return the memory file the next trial starts from."""
        return self.memory_dir / memory_file_name(self.trials_done + 1)

    def add_trial(self, record: TrialRecord, next_memory: LearningMemory,
                  entry: dict[str, Any], stale: dict[str, int] | None = None
                  ) -> dict[str, Any]:
        """
        Persist one finished trial: series, next memory, then summary and metrics.

        ``stale`` counts the messages of earlier attempts that the kept attempt ignored;
        when there are any, they are listed under ``stale_messages``. The summary is the
        commit point: if it cannot be written (an OSError), the trial is not in it, the
        summary in memory is left as it was, and a resume runs the trial again.
        """
        write_series(record, self.root / SERIES_DIR / series_file_name(record.trial))
        config = self.summary['config']
        save_memory(next_memory, self.memory_dir, {
            'sample_time': config.get('sample_time'),
            'samples_per_trial': config.get('samples_per_trial'),
            'controller': config.get('controller')})
        before = copy.deepcopy(self.summary)
        self.summary['iterations'].append(entry)
        if stale:
            self.summary.setdefault('stale_messages', []).append(
                {'trial': record.trial, **dict(sorted(stale.items()))})
        try:
            self._write_summary()
        except OSError:
            self.summary = before
            raise
        self._write_metrics()
        return entry

    def note_abort(self, trial: int, attempt: int, reason: str) -> None:
        """Record an aborted attempt of a trial (its data is not kept)."""
        self.summary.setdefault('aborted_attempts', []).append(
            {'trial': trial, 'attempt': attempt, 'reason': reason})
        self._write_summary()

    def heal(self) -> None:
        """Rewrite metrics.csv from the summary (a failed write may have left it behind)."""
        self._write_metrics()

    def finish(self, status: str = 'complete', reason: str | None = None) -> None:
        """Mark the run finished (``complete``, ``failed`` or ``interrupted``)."""
        self.summary['status'] = status
        if reason:
            self.summary['reason'] = reason
        self._write_summary()

    def _write_summary(self) -> None:
        atomic_write_text(self.root / SUMMARY, json.dumps(self.summary, indent=2) + '\n')

    def _write_metrics(self) -> None:
        # A wall-clock run adds its timing figures (they are in every entry of such a run).
        entries = self.summary['iterations']
        keys = METRIC_KEYS + (SCALAR_SUMMARY_KEYS if entries and SCALAR_SUMMARY_KEYS[0]
                              in entries[0] else ())
        buffer = io.StringIO()
        buffer.write(','.join(('iteration',) + keys) + '\n')
        for entry in entries:
            buffer.write(','.join([str(entry['iteration'])]
                                  + [repr(entry[key]) for key in keys]) + '\n')
        atomic_write_text(self.root / METRICS, buffer.getvalue())


def load_summary(root: Path) -> dict[str, Any]:
    """Read a results folder's summary.json."""
    return json.loads((Path(root) / SUMMARY).read_text())


def write_sources(root: Path, sources: dict[str, str]) -> Path:
    """Write ``scenario_sources.json``: where each value of the run's scenario came from."""
    path = Path(root) / SOURCES
    atomic_write_text(path, json.dumps(dict(sorted(sources.items())), indent=1) + '\n')
    return path


def progress_line(entry: dict, trials: int, elapsed: float) -> str:
    """Return the progress line of a finished trial; ``elapsed``: s since the first began."""
    return (f'trial {entry["iteration"]}/{trials}: RMSE {entry["rmse"]:.3e} m, '
            f'MaxAE {entry["maxae"]:.3e} m, MaxAE e_x {entry["maxae_ex"]:.3e} m, '
            f'MaxAE e_y {entry["maxae_ey"]:.3e} m, '
            f'tv_u (x1, x2, y) ({entry["tv_u_x1"]:.1f}, {entry["tv_u_x2"]:.1f}, '
            f'{entry["tv_u_y"]:.1f}) A{_wall_note(entry)}, elapsed since the first trial '
            f'{elapsed:.2f} s')


def _wall_note(entry: dict) -> str:
    """Return a wall-clock trial's overruns and p99 latency for its progress line, or ''."""
    key = SUMMARY_PREFIX + 'overruns_'
    if key + 'x1' not in entry:
        return ''
    overruns = ', '.join(str(entry[key + axis]) for axis in AXES)
    return (f', overruns ({overruns}), latency p99 '
            f'{entry[SUMMARY_PREFIX + "latency_p99"] * 1e3:.3f} ms')


def open_results(out: Path, scenario: Scenario, backend: str, trials: int,
                 resume: bool) -> tuple[ResultsFolder, LearningMemory]:
    """
    Return the results folder and the memory the next trial starts from.

    A new run starts from m_1 = 0; ``resume`` reopens an unfinished run of the same
    configuration and loads its persisted memory, which must pass every check.
    """
    fingerprint = scenario.learning_fingerprint()
    n = scenario.timing.samples_per_trial
    try:
        if not resume:
            folder = ResultsFolder(out, scenario.to_dict(), backend, trials)
            return folder, LearningMemory.zeros(n, fingerprint)
        folder = ResultsFolder.resume(out, scenario.to_dict(), trials)
    except OSError as exc:
        raise ResultsError(f'{out}: cannot prepare the results folder: '
                           f'{describe_os_error(exc)}') from None
    path = folder.next_memory_path()
    memory = load_memory(path)
    memory.check_for(folder.trials_done + 1, n, fingerprint, str(path))
    return folder, memory
