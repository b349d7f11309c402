"""
``gantry-report``: draw the paper's Figs. 3-8 and its Table II from a results folder.

Example::

    gantry-report results/run1              # series/ and summary.json (either backend)
    gantry-report results/run1 --from-bags  # bags/trial_NNNN rosbags of the graph backend

It writes ``report.md`` into the folder, with these PNG figures beside it:

- ``fig3_reference.png``: the reference profile r and r_dot;
- ``fig4_trajectory_error.png``: the last iteration's path on the X-Y plane coloured by e_d;
- ``fig5_tracking.png``: positions and errors of X and Y in iterations 1, 4 and 6 (or the
  first, a middle and the last when the run has fewer), and the last iteration's errors;
- ``fig6_sliding_control.png``: sliding variable and control input of each carriage in the
  same iterations;
- ``fig7_error_convergence.png`` and ``fig8_sliding_convergence.png``: every Table II index
  against the iteration number, on a log scale.

The Table II numbers (and tv_u per axis) follow as a Markdown table, each value formatted
with :data:`NUMBER_FORMAT` (``%.6e``: seven significant digits). The indices are taken as
the run recorded them: from ``summary.json`` when reading series, from each bag's
``/gantry/trial_summary`` when reading bags. The report files are derived data and are
rewritten on every call; nothing else in the folder is touched.

The figure functions (``figure_*``) are pure: they take the loaded data and return a
matplotlib ``Figure`` without drawing on screen or writing anything; matplotlib is imported
only when a figure is made, with the Agg backend.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from gantry_common.interface import (AXES, DIAGNOSTIC_FIELDS, JOINT_STATES, REFERENCE,
                                  TRIAL_SUMMARY, diagnostics_topic)
from ilc_manager.memory import atomic_write_text
from ilc_manager.metrics import METRIC_KEYS
from ilc_manager.results import SERIES_DIR, SUMMARY, read_series, series_file_name
from ilc_manager.trial import TrialRecord

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

REPORT = 'report.md'
BAGS_DIR = 'bags'
NUMBER_FORMAT = '%.6e'
"""How every number of the Markdown table is written (round-trips to 7 significant digits)."""

PAPER_ITERATIONS = (1, 4, 6)
"""The iterations of the paper's Figs. 5 and 6."""

FIGURES = {
    'reference': 'fig3_reference.png',
    'trajectory': 'fig4_trajectory_error.png',
    'tracking': 'fig5_tracking.png',
    'sliding': 'fig6_sliding_control.png',
    'error_convergence': 'fig7_error_convergence.png',
    'sliding_convergence': 'fig8_sliding_convergence.png',
}
"""The PNG file of each figure, written beside report.md."""

TABLE_COLUMNS = (
    ('rmse', 'RMSE [m]'), ('maxae', 'MaxAE [m]'),
    ('rmse_ex', 'RMSE-e_x [m]'), ('maxae_ex', 'MaxAE-e_x [m]'),
    ('rmse_ey', 'RMSE-e_y [m]'), ('maxae_ey', 'MaxAE-e_y [m]'),
    ('rmssv_s1', 'RMSSV-s_1 [m/s]'), ('rmssv_s2', 'RMSSV-s_2 [m/s]'),
    ('rmssv_sy', 'RMSSV-s_y [m/s]'), ('maxasv_s1', 'MaxASV-s_1 [m/s]'),
    ('maxasv_s2', 'MaxASV-s_2 [m/s]'), ('maxasv_sy', 'MaxASV-s_y [m/s]'),
    ('tv_u_x1', 'tv_u X1 [A]'), ('tv_u_x2', 'tv_u X2 [A]'), ('tv_u_y', 'tv_u Y [A]'),
)
"""The columns of the Markdown table after 'Iteration': (summary.json key, header)."""

CARRIAGES = ('X1', 'X2', 'Y')
"""Display names of the carriages, in :data:`AXES` order."""
_BAG_NAME = re.compile(r'^trial_(\d{4,})$')
_COLOURS = ('tab:blue', 'tab:orange', 'tab:green', 'tab:red')
_STYLES = ('-', '--', '-.', ':')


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

    @property
    def iterations(self) -> list[int]:
        """Return the iteration numbers, ascending."""
        return sorted(self.records)

    @property
    def last(self) -> int:
        """Return the last iteration number."""
        return self.iterations[-1]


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
            raise ReportError(f'{bags / f"trial_{iteration:04d}"}: missing; {SUMMARY} lists '
                              f'iteration {iteration}, so the folder is incomplete')
    if not wanted:
        raise ReportError(f'{bags}: no trial_NNNN bag')
    return {i: found[i] for i in wanted}


def _stamp_ns(message: Any) -> int:
    """Return the header stamp of a JointState in nanoseconds."""
    stamp = message.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _by_stamp(path: Path, topic: str, names: Sequence[str], fields: Sequence[str]
              ) -> dict[int, tuple[np.ndarray, ...]]:
    """Return {stamp_ns: arrays of ``fields`` in ``names`` order} of a JointState topic."""
    from gantry_experiments.bag_read import read_topic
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


def load_bag_record(path: Path, iteration: int, sample_time: float | None = None
                    ) -> tuple[TrialRecord, dict[str, Any]]:
    """
    Return one trial's record and its trial_summary entry from a graph bag.

    The samples are those of ``/gantry/joint_states`` (position, velocity), ``/gantry/reference``
    (position r, velocity r_dot, the same for every axis) and ``/gantry/<axis>/diagnostics``
    (the fields s, phi, rho, v, u_st, u_ilc, u as names and positions), matched by header
    stamp; t = k * Ts with k = stamp / Ts when ``sample_time`` (Ts) is known, else the stamp
    in seconds.
    """
    from gantry_experiments.bag_read import read_topic
    from ilc_manager.bag_writer import BagError
    try:
        states = _by_stamp(path, JOINT_STATES, AXES, ('position', 'velocity'))
        refs = _by_stamp(path, REFERENCE, AXES, ('position', 'velocity'))
        diags = [_by_stamp(path, diagnostics_topic(a), DIAGNOSTIC_FIELDS, ('position',))
                 for a in AXES]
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
        diagnostics=np.stack([np.array([d[s][0] for s in stamps]) for d in diags], axis=1),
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
        return load_bag_run(folder)
    return load_series_run(folder)


# Selection and small helpers ---------------------------------------------------------------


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


def _x_y(record: TrialRecord) -> tuple[np.ndarray, np.ndarray]:
    """Return the end-effector position x = (y1 + y2) / 2 and y = yy."""
    return 0.5 * (record.position[:, 0] + record.position[:, 1]), record.position[:, 2]


def trajectory_error(record: TrialRecord) -> np.ndarray:
    """Return e_d = |x - yy| / sqrt(2) per sample (the metrics' definition)."""
    x, y = _x_y(record)
    return np.abs(x - y) / math.sqrt(2.0)


def tracking_errors(record: TrialRecord) -> tuple[np.ndarray, np.ndarray]:
    """Return e_x = x - r and e_y = yy - r per sample."""
    x, y = _x_y(record)
    return x - record.reference, y - record.reference


def _new_figure(width: float, height: float) -> Figure:
    """Return an empty Figure drawn with the Agg backend (matplotlib imported here)."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure
    return Figure(figsize=(width, height), dpi=110, layout='constrained')


def _style(index: int) -> dict[str, Any]:
    """Return the line colour and style of the index-th selected iteration."""
    return {'color': _COLOURS[index % len(_COLOURS)],
            'linestyle': _STYLES[index % len(_STYLES)], 'linewidth': 1.3}


def _finish_axes(ax: Any, title: str, ylabel: str, xlabel: str = 'time t [s]',
                 legend: bool = True) -> None:
    """Label an axes, add a grid and a legend, and use scientific tick labels."""
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if ax.get_yscale() == 'linear':
        ax.ticklabel_format(axis='y', style='sci', scilimits=(-2, 3), useMathText=True)
    if legend:
        ax.legend(fontsize=8, loc='best')


# Figures -----------------------------------------------------------------------------------


def figure_reference(record: TrialRecord) -> Figure:
    """Return Fig. 3: the reference position r and velocity r_dot against time."""
    fig = _new_figure(7.0, 5.0)
    top, bottom = fig.subplots(2, 1, sharex=True)
    top.plot(record.time, record.reference, color='tab:blue', label='r (all carriages)')
    _finish_axes(top, 'Reference position', 'r [m]', xlabel='')
    bottom.plot(record.time, record.reference_rate, color='tab:orange',
                label='$\\dot r$ (all carriages)')
    _finish_axes(bottom, 'Reference velocity', '$\\dot r$ [m/s]')
    fig.suptitle('Fig. 3 - Reference profile (S-curve)')
    return fig


def figure_trajectory(record: TrialRecord) -> Figure:
    """Return Fig. 4: the path (x, yy) of one iteration on the X-Y plane, coloured by e_d."""
    fig = _new_figure(6.8, 5.8)
    ax = fig.subplots()
    x, y = _x_y(record)
    e_d = trajectory_error(record)
    lo, hi = float(min(x.min(), y.min())), float(max(x.max(), y.max()))
    ax.plot([lo, hi], [lo, hi], color='0.6', linewidth=0.8, linestyle='--',
            label='reference path y = x', zorder=1)
    points = ax.scatter(x, y, c=e_d, s=6, cmap='viridis', zorder=2,
                        label=f'path of iteration {record.trial}')
    bar = fig.colorbar(points, ax=ax)
    bar.set_label('trajectory error $e_d$ [m]')
    bar.formatter.set_powerlimits((-2, 3))
    bar.formatter.set_useMathText(True)
    bar.update_ticks()
    ax.set_aspect('equal', adjustable='datalim')
    _finish_axes(ax, f'max $e_d$ = {e_d.max():.3e} m', 'Y position $y_y$ [m]',
                 xlabel='X position $x = (y_1 + y_2)/2$ [m]')
    fig.suptitle(f'Fig. 4 - Trajectory error in iteration {record.trial}')
    return fig


def figure_tracking(records: dict[int, TrialRecord], selected: Sequence[int],
                    last: int) -> Figure:
    """
    Return Fig. 5: tracking in the selected iterations, and the errors of ``last``.

    Rows: positions X and Y (with the reference), errors e_x and e_y of the selected
    iterations, errors e_x and e_y of the last iteration alone.
    """
    fig = _new_figure(11.0, 9.5)
    axes = fig.subplots(3, 2)
    reference = records[selected[0]]
    for col, name in enumerate(('X', 'Y')):
        axes[0, col].plot(reference.time, reference.reference, color='black', linewidth=2.2,
                          alpha=0.35, label='reference r')
    for n, iteration in enumerate(selected):
        record = records[iteration]
        x, y = _x_y(record)
        e_x, e_y = tracking_errors(record)
        label = f'iteration {iteration}'
        axes[0, 0].plot(record.time, x, label=label, **_style(n))
        axes[0, 1].plot(record.time, y, label=label, **_style(n))
        axes[1, 0].plot(record.time, e_x, label=label, **_style(n))
        axes[1, 1].plot(record.time, e_y, label=label, **_style(n))
    record = records[last]
    e_x, e_y = tracking_errors(record)
    axes[2, 0].plot(record.time, e_x, color='tab:purple', linewidth=1.0,
                    label=f'iteration {last}')
    axes[2, 1].plot(record.time, e_y, color='tab:purple', linewidth=1.0,
                    label=f'iteration {last}')
    _finish_axes(axes[0, 0], 'Position (X-axis)', 'x = $(y_1+y_2)/2$ [m]')
    _finish_axes(axes[0, 1], 'Position (Y-axis)', '$y_y$ [m]')
    _finish_axes(axes[1, 0], 'Tracking error (X-axis)', '$e_x$ [m]')
    _finish_axes(axes[1, 1], 'Tracking error (Y-axis)', '$e_y$ [m]')
    _finish_axes(axes[2, 0], f'Tracking error in iteration {last} (X-axis)', '$e_x$ [m]')
    _finish_axes(axes[2, 1], f'Tracking error in iteration {last} (Y-axis)', '$e_y$ [m]')
    fig.suptitle('Fig. 5 - Tracking performance in iterations '
                 + ', '.join(map(str, selected)))
    return fig


def figure_sliding(records: dict[int, TrialRecord], selected: Sequence[int]) -> Figure:
    """Return Fig. 6: sliding variable s (left) and input u (right) of each carriage."""
    fig = _new_figure(11.0, 9.5)
    axes = fig.subplots(3, 2, sharex=True)
    for n, iteration in enumerate(selected):
        record = records[iteration]
        s, u = record.diagnostic('s'), record.diagnostic('u')
        for row in range(len(AXES)):
            axes[row, 0].plot(record.time, s[:, row], label=f'iteration {iteration}',
                              **_style(n))
            # u chatters: thin solid lines, the earlier (smoother) iterations on top.
            axes[row, 1].plot(record.time, u[:, row], label=f'iteration {iteration}',
                              color=_style(n)['color'], linewidth=0.6, alpha=0.8,
                              zorder=len(selected) - n)
    for row, (axis, name) in enumerate(zip(AXES, CARRIAGES)):
        xlabel = 'time t [s]' if row == len(AXES) - 1 else ''
        index = {'x1': '1', 'x2': '2', 'y': 'y'}[axis]
        _finish_axes(axes[row, 0], f'Sliding variable ({name}-carriage)',
                     f'$s_{index}$ [m/s]', xlabel=xlabel)
        _finish_axes(axes[row, 1], f'Control input ({name}-carriage)',
                     f'$u_{index}$ [A]', xlabel=xlabel)
    fig.suptitle('Fig. 6 - Sliding variables and control inputs in iterations '
                 + ', '.join(map(str, selected)))
    return fig


def _figure_convergence(metrics: dict[int, dict[str, float]],
                        panels: Sequence[tuple[str, str, str]], title: str) -> Figure:
    """Return a 3 x 2 grid of indices (key, panel title, y label) against the iteration."""
    fig = _new_figure(10.0, 9.0)
    axes = fig.subplots(3, 2, sharex=True)
    iterations = sorted(metrics)
    for n, (ax, (key, name, ylabel)) in enumerate(zip(axes.flat, panels)):
        values = np.array([metrics[i][key] for i in iterations])
        positive = values > 0  # a log scale cannot show an exact zero
        ax.semilogy(np.array(iterations)[positive], values[positive], marker='o',
                    color='tab:blue', label=name.split(' of ')[0])
        ax.set_xticks(iterations)
        _finish_axes(ax, name, ylabel, xlabel='iteration i' if n >= 4 else '')
    fig.suptitle(title)
    return fig


def figure_error_convergence(metrics: dict[int, dict[str, float]]) -> Figure:
    """Return Fig. 7: RMSE and MaxAE of e_d, e_x and e_y against the iteration (log)."""
    return _figure_convergence(metrics, (
        ('rmse', 'RMSE of trajectory error $e_d$', 'RMSE [m]'),
        ('maxae', 'MaxAE of trajectory error $e_d$', 'MaxAE [m]'),
        ('rmse_ex', 'RMSE of X-axis tracking error $e_x$', 'RMSE-$e_x$ [m]'),
        ('maxae_ex', 'MaxAE of X-axis tracking error $e_x$', 'MaxAE-$e_x$ [m]'),
        ('rmse_ey', 'RMSE of Y-axis tracking error $e_y$', 'RMSE-$e_y$ [m]'),
        ('maxae_ey', 'MaxAE of Y-axis tracking error $e_y$', 'MaxAE-$e_y$ [m]'),
    ), 'Fig. 7 - Convergence of trajectory and tracking errors')


def figure_sliding_convergence(metrics: dict[int, dict[str, float]]) -> Figure:
    """Return Fig. 8: RMSSV and MaxASV of s1, s2 and sy against the iteration (log)."""
    panels = []
    for key, name in (('s1', 'X1'), ('s2', 'X2'), ('sy', 'Y')):
        sub = '$s_{' + key[1:] + '}$'
        panels.append((f'rmssv_{key}', f'RMSSV of {name}-carriage sliding variable {sub}',
                       f'RMSSV-{sub} [m/s]'))
        panels.append((f'maxasv_{key}', f'MaxASV of {name}-carriage sliding variable {sub}',
                       f'MaxASV-{sub} [m/s]'))
    return _figure_convergence(metrics, panels, 'Fig. 8 - Convergence of sliding variables')


def make_figures(run: RunData) -> dict[str, Figure]:
    """Return every figure of the report, keyed like :data:`FIGURES`."""
    selected = select_iterations(run.iterations)
    return {
        'reference': figure_reference(run.records[run.iterations[0]]),
        'trajectory': figure_trajectory(run.records[run.last]),
        'tracking': figure_tracking(run.records, selected, run.last),
        'sliding': figure_sliding(run.records, selected),
        'error_convergence': figure_error_convergence(run.metrics),
        'sliding_convergence': figure_sliding_convergence(run.metrics),
    }


# Markdown ----------------------------------------------------------------------------------


def metrics_table(metrics: dict[int, dict[str, float]]) -> str:
    """Return the per-iteration indices as a Markdown table, numbers as NUMBER_FORMAT."""
    lines = ['| Iteration | ' + ' | '.join(label for _, label in TABLE_COLUMNS) + ' |',
             '| ---: |' + ' ---: |' * len(TABLE_COLUMNS)]
    for iteration in sorted(metrics):
        cells = [NUMBER_FORMAT % metrics[iteration][key] for key, _ in TABLE_COLUMNS]
        lines.append(f'| {iteration} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def _recompute_note(run: RunData) -> str:
    """Return a sentence on whether the samples give the recorded indices again."""
    worst = 0.0
    for iteration, record in run.records.items():
        again = record.metrics()
        for key in METRIC_KEYS:
            recorded = run.metrics[iteration][key]
            scale = max(abs(recorded), abs(again[key]), 1e-300)
            worst = max(worst, abs(recorded - again[key]) / scale)
    if worst <= 1e-12:
        return ('The indices recomputed from the per-sample data agree with the table '
                f'(largest relative difference {worst:.1e}).')
    return ('**Warning:** the indices recomputed from the per-sample data differ from the '
            f'recorded ones (largest relative difference {worst:.1e}).')


def report_markdown(run: RunData) -> str:
    """Return the text of report.md for a loaded run."""
    summary = run.summary
    selected = select_iterations(run.iterations)
    source = {'series': f'`{SERIES_DIR}/` and `{SUMMARY}`',
              'bags': f'`{BAGS_DIR}/trial_NNNN` rosbags (indices from `{TRIAL_SUMMARY}`)'}
    controller = summary.get('config', {}).get('controller', {})
    gains = ', '.join(f'{k} = {v}' for k, v in controller.items()) or 'not recorded'
    status = summary.get('status', 'unknown (no summary.json)')
    out = [
        f'# GIST-ILC report: {run.folder.name}', '',
        f'- Source: {source[run.source]}',
        f'- Backend: {summary.get("backend", "unknown")}; status: {status}; '
        f'iterations: {run.iterations[0]}..{run.last} ({len(run.iterations)})',
        f'- Controller: {gains}',
        f'- Iterations in Figs. 5 and 6: {", ".join(map(str, selected))}; '
        f'last iteration: {run.last}', '',
    ]
    if status not in ('complete', 'unknown (no summary.json)'):
        reason = summary.get('reason', '')
        out += [f'**Note:** the run is {status}{": " + reason if reason else ""}; the '
                'report shows the iterations that finished.', '']
    captions = {
        'reference': 'Fig. 3 - Reference profile: position r and velocity r_dot, the same '
                     'for all three carriages.',
        'trajectory': f'Fig. 4 - Trajectory error in iteration {run.last}: the path '
                      '(x = (y1+y2)/2, yy) on the X-Y plane, coloured by e_d = |x - yy|/sqrt(2).',
        'tracking': f'Fig. 5 - Tracking in iterations {", ".join(map(str, selected))}: '
                    'positions and errors of X and Y; bottom row: errors of iteration '
                    f'{run.last}.',
        'sliding': 'Fig. 6 - Sliding variables (left) and control inputs (right) of the X1, '
                   f'X2 and Y carriages in iterations {", ".join(map(str, selected))}.',
        'error_convergence': 'Fig. 7 - RMSE and MaxAE of e_d, e_x and e_y against the '
                             'iteration (log scale).',
        'sliding_convergence': 'Fig. 8 - RMSSV and MaxASV of s1, s2 and sy against the '
                               'iteration (log scale).',
    }
    out += ['## Figures', '']
    for key, name in FIGURES.items():
        out += [f'![{captions[key]}]({name})', '', f'*{captions[key]}*', '']
    out += [
        '## Table II indices per iteration', '',
        'e_d = |x - yy|/sqrt(2), e_x = x - r, e_y = yy - r with x = (y1 + y2)/2; s_j is the '
        'sliding variable of carriage j; tv_u = sum |u(k) - u(k-1)| per carriage. Every value '
        f'is written as `{NUMBER_FORMAT}` (seven significant digits).', '',
        metrics_table(run.metrics),
        _recompute_note(run), '',
    ]
    return '\n'.join(out)


def _save_figure(fig: Figure, path: Path) -> None:
    """Write a figure as PNG atomically (a temporary file, then a rename)."""
    temporary = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    try:
        fig.savefig(temporary, format='png')
        os.replace(temporary, path)
    finally:
        if temporary.exists():
            temporary.unlink()


def write_report(folder: Path, from_bags: bool = False) -> Path:
    """
    Write report.md and the figure PNGs into a results folder; return report.md's path.

    Reads the series (default) or, with ``from_bags``, the bags; raises ReportError if the
    folder is missing, incomplete or inconsistent, or cannot be written.
    """
    run = load_run(Path(folder), from_bags)
    try:
        for key, fig in make_figures(run).items():
            _save_figure(fig, run.folder / FIGURES[key])
        path = run.folder / REPORT
        atomic_write_text(path, report_markdown(run))
    except OSError as exc:
        raise ReportError(f'{run.folder}: cannot write the report: {exc}') from None
    return path


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='gantry-report', description=__doc__.split('\n\n')[0].strip('`: \n'))
    parser.add_argument('folder', type=Path, help='results folder of gantry-experiment')
    parser.add_argument('--from-bags', action='store_true',
                        help='read the samples and indices from DIR/bags/trial_NNNN instead '
                        'of series/ and summary.json')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status (2 for an unusable folder)."""
    args = build_parser().parse_args(argv)
    try:
        path = write_report(args.folder, args.from_bags)
    except ReportError as exc:
        print(f'gantry-report: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('gantry-report: interrupted', file=sys.stderr)
        return 130
    print(f'report: {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
