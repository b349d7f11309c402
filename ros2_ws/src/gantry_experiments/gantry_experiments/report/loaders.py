"""
Load a results folder for the report: from its series and summary.json, or from its bags.

:func:`load_run` returns a :class:`RunData` (one :class:`TrialRecord` and one metrics entry
per iteration) or raises :class:`ReportError` saying why the folder cannot be reported on;
:func:`select_iterations` picks the iterations of Figs. 5 and 6.
"""

from __future__ import annotations

import dataclasses
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from gantry_common.interface import (AXES, DIAGNOSTIC_FIELDS, JOINT_STATES, REFERENCE,
                                     TRIAL_SUMMARY, diagnostics_topic)
from ilc_core.metrics import METRIC_KEYS
from ilc_core.results import (BAGS_DIR, CHECKS_FILE, SERIES_DIR, SUMMARY, bag_name,
                              read_series, series_file_name)
from ilc_core.trial import TrialRecord

PAPER_ITERATIONS = (1, 4, 6)
"""The iterations of the paper's Figs. 5 and 6."""
PAPER_DETAIL_ITERATION = 6
"""The iteration of the paper's Fig. 4 and of the bottom row of its Fig. 5."""

_BAG_NAME = re.compile(r'^trial_(\d{4,})$')


class ReportError(RuntimeError):
    """The folder cannot be reported on (missing, incomplete or inconsistent); says why."""


@dataclass
class RunData:
    """What a report is drawn from: one record and one metrics entry per iteration."""

    folder: Path
    source: str                                   # 'series' or 'bags'
    records: dict[int, TrialRecord]               # iteration -> per-sample data
    metrics: dict[int, dict[str, float]]          # iteration -> METRIC_KEYS values
    summary: dict[str, Any] = field(default_factory=dict)  # summary.json, {} if absent
    conditions: list[dict[str, Any]] = field(default_factory=list)  # convergence.json

    @property
    def iterations(self) -> list[int]:
        """Return the iteration numbers, ascending."""
        return sorted(self.records)

    @property
    def last(self) -> int:
        """Return the last iteration number."""
        return self.iterations[-1]

    @property
    def detail(self) -> int:
        """Return the iteration of Fig. 4 and Fig. 5's bottom row: the 6th, else the last."""
        return PAPER_DETAIL_ITERATION if PAPER_DETAIL_ITERATION in self.records else self.last


# Loading ---------------------------------------------------------------------------------


def _load_summary(folder: Path) -> dict[str, Any] | None:
    """Return summary.json of ``folder``, None if absent; raise ReportError if unreadable."""
    path = folder / SUMMARY
    if not path.is_file():
        return None
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ReportError(f'{path}: cannot read it: {exc}') from None
    if not isinstance(summary, dict) or not isinstance(summary.get('iterations'), list):
        raise ReportError(f'{path}: not a results summary (no "iterations" list)')
    return summary


def _check_metrics(entry: Any, where: str) -> dict[str, float]:
    """Return the METRIC_KEYS of one iteration entry; raise ReportError if any is missing."""
    if not isinstance(entry, dict):
        raise ReportError(f'{where}: an iteration entry is not an object')
    missing = [key for key in METRIC_KEYS if not isinstance(entry.get(key), (int, float))]
    if missing:
        raise ReportError(f'{where}: iteration {entry.get("iteration")}: no numeric '
                          f'{", ".join(missing)}')
    return {key: float(entry[key]) for key in METRIC_KEYS}


def record_from_columns(iteration: int, columns: dict[str, np.ndarray]) -> TrialRecord:
    """Return a TrialRecord from the columns of a series file (see results.read_series)."""
    position = np.column_stack([columns[f'pos_{a}'] for a in AXES])
    velocity = np.column_stack([columns[f'vel_{a}'] for a in AXES])
    diagnostics = np.stack(
        [np.column_stack([columns[f'{a}_{f}'] for f in DIAGNOSTIC_FIELDS]) for a in AXES],
        axis=1)
    return TrialRecord(iteration, columns['t'], columns['r'], columns['r_dot'], position,
                       velocity, diagnostics)


def load_series_run(folder: Path) -> RunData:
    """Load a results folder's summary.json and series/ files."""
    summary = _load_summary(folder)
    if summary is None:
        raise ReportError(f'{folder}: no {SUMMARY}; not a results folder (or an incomplete '
                          'one); use --from-bags if it holds bags/')
    if not summary['iterations']:
        raise ReportError(f'{folder / SUMMARY}: no finished iteration to report on '
                          f'(status {summary.get("status", "unknown")!r})')
    records: dict[int, TrialRecord] = {}
    metrics: dict[int, dict[str, float]] = {}
    for entry in summary['iterations']:
        values = _check_metrics(entry, str(folder / SUMMARY))
        iteration = entry.get('iteration')
        if not isinstance(iteration, int) or iteration < 1 or iteration in records:
            raise ReportError(f'{folder / SUMMARY}: bad or repeated iteration {iteration!r}')
        path = folder / SERIES_DIR / series_file_name(iteration)
        if not path.is_file():
            raise ReportError(f'{path}: missing; the results folder is incomplete '
                              f'({SUMMARY} lists iteration {iteration})')
        try:
            columns = read_series(path)
        except (OSError, ValueError, IndexError, StopIteration) as exc:
            raise ReportError(f'{path}: cannot read the series: {exc}') from None
        if columns['t'].size == 0:
            raise ReportError(f'{path}: no samples')
        records[iteration] = record_from_columns(iteration, columns)
        metrics[iteration] = values
    return RunData(folder, 'series', records, metrics, summary)


def _bag_paths(folder: Path, listed: Sequence[int] | None) -> dict[int, Path]:
    """
    Return the trial bags of ``folder/bags`` to report on, by iteration.

    With ``listed`` (the iterations of summary.json, the trials that count as done) those
    bags, each of which must be complete; a bag of a later, unfinished trial is ignored.
    Without, every complete bag, and an incomplete one is refused.
    """
    bags = folder / BAGS_DIR
    if not bags.is_dir():
        raise ReportError(f'{bags}: no such folder; this results folder has no rosbags '
                          '(the offline backend writes none)')
    found: dict[int, Path] = {}
    partial: dict[int, Path] = {}
    for path in sorted(bags.iterdir()):
        name = path.name[:-len('.partial')] if path.name.endswith('.partial') else path.name
        match = _BAG_NAME.match(name)
        if match and path.is_dir():
            (partial if name != path.name else found)[int(match.group(1))] = path
    wanted = sorted(listed) if listed is not None else sorted(set(found) | set(partial))
    for iteration in wanted:
        if iteration not in found:
            if iteration in partial:
                raise ReportError(f'{partial[iteration]}: incomplete bag (its writer did not '
                                  'finish: crashed or interrupted); it is not read')
            raise ReportError(f'{bags / bag_name(iteration)}: missing; {SUMMARY} lists '
                              f'iteration {iteration}, so the folder is incomplete')
    if not wanted:
        raise ReportError(f'{bags}: no trial_NNNN bag')
    return {i: found[i] for i in wanted}


def _stamp_ns(message: Any) -> int:
    """Return the header stamp of a stamped message in nanoseconds."""
    stamp = message.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _by_stamp(path: Path, topic: str, names: Sequence[str], fields: Sequence[str]
              ) -> dict[int, tuple[np.ndarray, ...]]:
    """Return {stamp_ns: arrays of ``fields`` in ``names`` order} of a JointState topic."""
    from gantry_experiments.bags.read import read_topic
    out: dict[int, tuple[np.ndarray, ...]] = {}
    for _, message in read_topic(path, topic):
        stamp = _stamp_ns(message)
        got = list(message.name)
        if sorted(got) != sorted(names):
            raise ReportError(f'{path}: {topic} at {stamp} ns has names {got}, expected '
                              f'{list(names)}')
        order = [got.index(name) for name in names]
        arrays = []
        for name in fields:
            values = np.asarray(getattr(message, name), dtype=float)
            if values.shape != (len(got),):
                raise ReportError(f'{path}: {topic} at {stamp} ns: {values.size} {name} '
                                  f'values for {len(got)} names')
            arrays.append(values[order])
        if stamp in out:
            raise ReportError(f'{path}: {topic}: two messages of sample {stamp} ns')
        out[stamp] = tuple(arrays)
    if not out:
        raise ReportError(f'{path}: {topic} has no messages')
    return out


def _diagnostics_by_stamp(path: Path, axis: str) -> dict[int, np.ndarray]:
    """Return {stamp_ns: the DIAGNOSTIC_FIELDS values} of one axis' AxisDiagnostics topic."""
    from gantry_experiments.bags.read import read_topic
    topic = diagnostics_topic(axis)
    out: dict[int, np.ndarray] = {}
    for _, message in read_topic(path, topic):
        stamp = _stamp_ns(message)
        if message.axis != axis:
            raise ReportError(f'{path}: {topic} at {stamp} ns is of axis {message.axis!r}')
        if stamp in out:
            raise ReportError(f'{path}: {topic}: two messages of sample {stamp} ns')
        out[stamp] = np.array([getattr(message, name) for name in DIAGNOSTIC_FIELDS],
                              dtype=float)
    if not out:
        raise ReportError(f'{path}: {topic} has no messages')
    return out


def load_bag_record(path: Path, iteration: int, sample_time: float | None = None
                    ) -> tuple[TrialRecord, dict[str, Any]]:
    """
    Return one trial's record and its trial_summary entry from a graph bag.

    The samples are those of ``/gantry/joint_states`` (position, velocity), ``/gantry/reference``
    (position r, velocity r_dot, the same for every axis) and ``/gantry/<axis>/diagnostics``
    (AxisDiagnostics: the fields s, phi, rho, v, u_st, u_ilc, u), matched by header
    stamp; t = k * Ts with k = stamp / Ts when ``sample_time`` (Ts) is known, else the stamp
    in seconds.
    """
    from gantry_experiments.bags.read import read_topic
    from ilc_manager.bag_writer import BagError
    try:
        states = _by_stamp(path, JOINT_STATES, AXES, ('position', 'velocity'))
        refs = _by_stamp(path, REFERENCE, AXES, ('position', 'velocity'))
        diags = [_diagnostics_by_stamp(path, a) for a in AXES]
        summaries = read_topic(path, TRIAL_SUMMARY)
    except BagError as exc:
        raise ReportError(str(exc)) from None
    stamps = sorted(states)
    for topic, table in [(REFERENCE, refs)] + [
            (diagnostics_topic(a), d) for a, d in zip(AXES, diags)]:
        if sorted(table) != stamps:
            missing = len(set(stamps) - set(table))
            extra = len(set(table) - set(stamps))
            raise ReportError(f'{path}: {topic} does not match {JOINT_STATES} sample for '
                              f'sample ({missing} missing, {extra} extra)')
    if len(summaries) != 1:
        raise ReportError(f'{path}: {TRIAL_SUMMARY} has {len(summaries)} messages, expected 1')
    try:
        entry = json.loads(summaries[0][1].data)
    except ValueError as exc:
        raise ReportError(f'{path}: {TRIAL_SUMMARY} is not JSON: {exc}') from None
    if not isinstance(entry, dict) or entry.get('iteration') != iteration:
        got = entry.get('iteration') if isinstance(entry, dict) else None
        raise ReportError(f'{path}: {TRIAL_SUMMARY} is of iteration {got!r}, expected '
                          f'{iteration}')
    stamp_array = np.array(stamps, dtype=np.int64)
    if sample_time:
        ts_ns = int(round(sample_time * 1e9))
        time = np.array([(s // ts_ns) * sample_time for s in stamps], dtype=float)
    else:
        time = stamp_array * 1e-9
    record = TrialRecord(
        trial=iteration,
        time=time,
        reference=np.array([refs[s][0][0] for s in stamps]),
        reference_rate=np.array([refs[s][1][0] for s in stamps]),
        position=np.array([states[s][0] for s in stamps]),
        velocity=np.array([states[s][1] for s in stamps]),
        diagnostics=np.stack([np.array([d[s] for s in stamps]) for d in diags], axis=1),
    )
    return record, entry


def load_bag_run(folder: Path) -> RunData:
    """Load the per-sample data and the metrics of a results folder from its bags/."""
    loaded = _load_summary(folder)
    summary = loaded or {}
    listed: list[int] | None = None
    if loaded is not None:
        listed = [e.get('iteration') if isinstance(e, dict) else None
                  for e in loaded['iterations']]
        if not all(isinstance(i, int) for i in listed) or len(set(listed)) != len(listed):
            raise ReportError(f'{folder / SUMMARY}: bad or repeated iteration numbers {listed}')
        if not listed:
            raise ReportError(f'{folder / SUMMARY}: no finished iteration to report on '
                              f'(status {loaded.get("status", "unknown")!r})')
    bags = _bag_paths(folder, listed)
    sample_time = summary.get('config', {}).get('sample_time')
    records: dict[int, TrialRecord] = {}
    metrics: dict[int, dict[str, float]] = {}
    for iteration, path in bags.items():
        record, entry = load_bag_record(path, iteration, sample_time)
        records[iteration] = record
        metrics[iteration] = _check_metrics(entry, f'{path}: {TRIAL_SUMMARY}')
    return RunData(folder, 'bags', records, metrics, summary)


def load_run(folder: Path, from_bags: bool = False) -> RunData:
    """
    Load a results folder, from its series (the default) or from its bags.

    Without ``from_bags``, a folder without series/ but with bags/ is read from its bags.
    """
    folder = Path(folder)
    if not folder.is_dir():
        what = 'not a folder' if folder.exists() else 'no such folder'
        raise ReportError(f'{folder}: {what}')
    has_series = (folder / SERIES_DIR).is_dir() and any((folder / SERIES_DIR).iterdir())
    if from_bags or (not has_series and (folder / BAGS_DIR).is_dir()):
        run = load_bag_run(folder)
    else:
        run = load_series_run(folder)
    return dataclasses.replace(run, conditions=load_conditions(folder))


def load_conditions(folder: Path) -> list[dict[str, Any]]:
    """Return the learning design's convergence checks of the run ([] if it wrote none)."""
    path = folder / CHECKS_FILE
    if not path.is_file():
        return []
    try:
        found = json.loads(path.read_text())
        for entry in found:
            magnitude = np.asarray(entry['magnitude'], dtype=float)
            if magnitude.shape != (len(entry['freqs_hz']), 3):
                raise ValueError(f'magnitude of shape {magnitude.shape}')
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ReportError(f'{path}: not a convergence record: {exc}') from None
    return found


# Selection -------------------------------------------------------------------------------


def select_iterations(iterations: Sequence[int]) -> list[int]:
    """
    Return the iterations shown in Figs. 5 and 6.

    The paper's 1, 4 and 6 when the run has them all; otherwise the first, a middle one
    (position ``n // 2`` of ``n``, so 2 of 3 and 3 of 4 and 5) and the last, without repeats.
    """
    ordered = sorted(set(iterations))
    if not ordered:
        raise ValueError('no iterations to choose from')
    if all(i in ordered for i in PAPER_ITERATIONS):
        return list(PAPER_ITERATIONS)
    picks = [ordered[0], ordered[len(ordered) // 2], ordered[-1]]
    return sorted(set(picks))
