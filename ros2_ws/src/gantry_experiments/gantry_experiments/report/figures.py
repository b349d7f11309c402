"""
The report's figures: Figs. 3-8 of the paper from a loaded run.

The ``figure_*`` functions are pure: they take the loaded data and return a matplotlib
``Figure`` without drawing on screen or writing anything; matplotlib is imported only when
a figure is made, with the Agg backend.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from gantry_common.interface import AXES
from gantry_common.wall_figures import SUMMARY_PREFIX
from gantry_experiments.report.loaders import RunData, select_iterations
from ilc_core.trial import TrialRecord

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

FIGURES = {
    'reference': 'fig3_reference.png',
    'trajectory': 'fig4_trajectory_error.png',
    'tracking': 'fig5_tracking.png',
    'sliding': 'fig6_sliding_control.png',
    'error_convergence': 'fig7_error_convergence.png',
    'sliding_convergence': 'fig8_sliding_convergence.png',
}
"""The PNG file of each figure, written beside report.md."""
WALL_FIGURES = {'wall_latency': 'fig_wall_latency.png'}
"""The figure of a wall-clock run only: latency histograms and overruns per iteration."""
LEARNING_FIGURES = {'learning_condition': 'fig_learning_condition.png'}
"""The figure of a PD-ILC or NO-ILC run only: its convergence condition over frequency."""

CARRIAGES = ('X1', 'X2', 'Y')
"""Display names of the carriages, in :data:`AXES` order."""
_COLOURS = ('tab:blue', 'tab:orange', 'tab:green', 'tab:red')
_STYLES = ('-', '--', '-.', ':')


# Helpers ---------------------------------------------------------------------------------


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


ENVELOPE_WINDOW = 0.02
"""The window of Fig. 6's envelopes, s: the band of a chattering signal's min and max."""


def envelope(values: np.ndarray, window: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return the moving minimum, mean and maximum of ``values`` over ``window`` samples.

    Centred on each sample (the window is made odd); at the ends it holds the edge values.
    """
    half = max(int(window), 1) // 2
    padded = np.pad(np.asarray(values, dtype=float), half, mode='edge')
    windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1)
    return windows.min(axis=-1), windows.mean(axis=-1), windows.max(axis=-1)


def _band(ax: Any, record: TrialRecord, values: np.ndarray, n: int) -> None:
    """Draw one iteration's envelope of ``values``: its min-max band and its moving mean."""
    window = round(ENVELOPE_WINDOW / (record.time[1] - record.time[0]))
    low, mean, high = envelope(values, window)
    colour = _style(n)['color']
    ax.fill_between(record.time, low, high, color=colour, alpha=0.25, linewidth=0,
                    label=f'iteration {record.trial}')
    ax.plot(record.time, mean, color=colour, linewidth=1.0)


def figure_sliding(records: dict[int, TrialRecord], selected: Sequence[int]) -> Figure:
    """
    Return Fig. 6: the sliding variable s and the input u of each carriage.

    Per carriage: s of every selected iteration (the first dwarfs the others), s of the
    later ones on their own scale, and u; a chattering signal is drawn as its envelope over
    ENVELOPE_WINDOW (the band from its moving min to max, and its moving mean), so no
    iteration hides another.
    """
    fig = _new_figure(14.0, 9.5)
    axes = fig.subplots(3, 3, sharex=True)
    later = list(selected[1:]) or list(selected)
    for n, iteration in enumerate(selected):
        record = records[iteration]
        s, u = record.diagnostic('s'), record.diagnostic('u')
        for row in range(len(AXES)):
            axes[row, 0].plot(record.time, s[:, row], label=f'iteration {iteration}',
                              **_style(n))
            if iteration in later:
                _band(axes[row, 1], record, s[:, row], n)
            _band(axes[row, 2], record, u[:, row], n)
    window = f'{ENVELOPE_WINDOW * 1e3:g} ms'
    for row, (axis, name) in enumerate(zip(AXES, CARRIAGES)):
        xlabel = 'time t [s]' if row == len(AXES) - 1 else ''
        index = {'x1': '1', 'x2': '2', 'y': 'y'}[axis]
        _finish_axes(axes[row, 0], f'Sliding variable ({name}-carriage)',
                     f'$s_{index}$ [m/s]', xlabel=xlabel)
        _finish_axes(axes[row, 1], f'{name}-carriage: s of iterations '
                     f'{", ".join(map(str, later))} ({window} band, mean)',
                     f'$s_{index}$ [m/s]', xlabel=xlabel)
        _finish_axes(axes[row, 2], f'Control input ({name}-carriage; {window} band, mean)',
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


def wall_entries(run: RunData) -> dict[int, dict[str, Any]]:
    """Return the summary entries with wall-clock figures, by iteration ({} in lock-step)."""
    return {entry['iteration']: entry for entry in run.summary.get('iterations', [])
            if f'{SUMMARY_PREFIX}latency_histogram' in entry and entry['iteration'] in
            run.records}


def figure_wall_latency(entries: dict[int, dict[str, Any]]) -> Figure:
    """
    Return the wall-clock figure: each iteration's latency histogram, and its overruns.

    Left: the share of commands per latency bin (state sent to command received), one
    line per iteration; the last bin also holds every longer latency. Right: the missed
    deadlines of each carriage per iteration.
    """
    fig = _new_figure(11.0, 4.5)
    left, right = fig.subplots(1, 2)
    iterations = sorted(entries)
    for n, i in enumerate(iterations):
        counts = np.array(entries[i][f'{SUMMARY_PREFIX}latency_histogram'], dtype=float)
        width = entries[i][f'{SUMMARY_PREFIX}latency_bin_width'] * 1e3
        edges = np.arange(counts.size + 1) * width
        share = counts / counts.sum() if counts.sum() else counts
        left.stairs(share, edges, color=_COLOURS[n % len(_COLOURS)],
                    linestyle=_STYLES[(n // len(_COLOURS)) % len(_STYLES)],
                    label=f'iteration {i}')
    left.set_yscale('log')
    _finish_axes(left, 'State-to-command latency', 'share of commands',
                 xlabel='latency [ms] (last bin: and longer)')
    offsets = (np.arange(len(AXES)) - 1) * 0.25
    for j, (axis, name) in enumerate(zip(AXES, CARRIAGES)):
        right.bar(np.array(iterations) + offsets[j],
                  [entries[i][f'{SUMMARY_PREFIX}overruns_{axis}'] for i in iterations],
                  width=0.25, color=_COLOURS[j], label=name)
    right.set_xticks(iterations)
    _finish_axes(right, 'Missed deadlines (held commands)', 'overruns',
                 xlabel='iteration i')
    fig.suptitle('Wall clock - latency and overruns per iteration')
    return fig


def figure_learning_condition(conditions: list[dict[str, Any]]) -> Figure:
    """
    Return |Q (1 - L PS)| per carriage over frequency, on each source the run was checked on.

    Below 1 at every frequency the memory contracts from trial to trial there (NO-ILC's
    verdict is its lifted radius, named in the legend); the line at 1 is the limit.
    """
    fig = _new_figure(7.5, 4.5)
    ax = fig.subplots()
    for n, entry in enumerate(conditions):
        magnitude = np.asarray(entry['magnitude'], dtype=float)
        radius = entry.get('lifted_radius')
        verdict = 'converges' if entry['converges'] else 'does NOT converge'
        where = entry['source'] + (f', lifted radius {max(radius):.3g}' if radius else '')
        for j, name in enumerate(CARRIAGES):
            ax.loglog(entry['freqs_hz'], magnitude[:, j], color=_COLOURS[j],
                      linestyle=_STYLES[n % len(_STYLES)],
                      label=f'{name}, {where}: {verdict}')
    ax.axhline(1.0, color='black', linewidth=0.8)
    peak = max(float(np.max(entry['magnitude'])) for entry in conditions)
    ax.set_ylim(1e-4, max(2.0, 1.5 * peak))  # where Q has cut the learning, nothing to see
    _finish_axes(ax, 'Convergence condition of the learning', '|Q (1 - L PS)|',
                 xlabel='frequency [Hz]')
    fig.suptitle(f'{conditions[0]["law"]} - convergence condition')
    return fig


def make_figures(run: RunData) -> dict[str, Figure]:
    """Return every figure of the report, keyed like :data:`FIGURES` (and the optional ones)."""
    selected = select_iterations(run.iterations)
    wall = wall_entries(run)
    learning = ({'learning_condition': figure_learning_condition(run.conditions)}
                if run.conditions else {})
    return learning | ({'wall_latency': figure_wall_latency(wall)} if wall else {}) | {
        'reference': figure_reference(run.records[run.iterations[0]]),
        'trajectory': figure_trajectory(run.records[run.detail]),
        'tracking': figure_tracking(run.records, selected, run.detail),
        'sliding': figure_sliding(run.records, selected),
        'error_convergence': figure_error_convergence(run.metrics),
        'sliding_convergence': figure_sliding_convergence(run.metrics),
    }
