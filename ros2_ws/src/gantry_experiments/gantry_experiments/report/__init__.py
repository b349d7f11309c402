"""
The report of a results folder: the paper's Figs. 3-8 and its Table II (``gantry-report``).

:func:`write_report` writes ``report.md`` into the folder, with these PNG figures beside it:

- ``fig3_reference.png``: the reference profile r and r_dot;
- ``fig4_trajectory_error.png``: iteration 6's path (the last one's if the run is shorter)
  on the X-Y plane coloured by e_d, as in the paper;
- ``fig5_tracking.png``: positions and errors of X and Y in iterations 1, 4 and 6 (or the
  first, a middle and the last when the run has fewer), and iteration 6's errors (or the
  last's);
- ``fig6_sliding_control.png``: sliding variable and control input of each carriage in the
  same iterations;
- ``fig7_error_convergence.png`` and ``fig8_sliding_convergence.png``: every Table II index
  against the iteration number, on a log scale;
- ``fig_wall_latency.png``, for a wall-clock run only: each iteration's latency histogram
  and its missed deadlines per carriage (with a table of the timing figures).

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

import os
from pathlib import Path
from typing import TYPE_CHECKING

from gantry_experiments.report.figures import (CARRIAGES, FIGURES, LEARNING_FIGURES,
                                               WALL_FIGURES,
                                               figure_error_convergence,
                                               figure_reference, figure_sliding,
                                               figure_sliding_convergence, figure_tracking,
                                               figure_trajectory, make_figures,
                                               tracking_errors, trajectory_error)
from gantry_experiments.report.loaders import (BAGS_DIR, PAPER_ITERATIONS, ReportError,
                                               RunData, load_bag_record, load_bag_run,
                                               load_run, load_series_run, record_from_columns,
                                               select_iterations)
from gantry_experiments.report.markdown import (NUMBER_FORMAT, TABLE_COLUMNS, metrics_table,
                                                report_markdown)
from gantry_common.files import atomic_write_text

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

# Re-exported: callers kept using report.<name> when the module became a package.
__all__ = [
    'BAGS_DIR', 'CARRIAGES', 'FIGURES', 'NUMBER_FORMAT', 'PAPER_ITERATIONS', 'REPORT',
    'TABLE_COLUMNS', 'ReportError', 'RunData', 'figure_error_convergence',
    'figure_reference', 'figure_sliding', 'figure_sliding_convergence', 'figure_tracking',
    'figure_trajectory', 'load_bag_record', 'load_bag_run', 'load_run', 'load_series_run',
    'make_figures', 'metrics_table', 'record_from_columns', 'report_markdown',
    'select_iterations', 'tracking_errors', 'trajectory_error', 'write_report',
]

REPORT = 'report.md'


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
            _save_figure(fig, run.folder / {**FIGURES, **WALL_FIGURES, **LEARNING_FIGURES}[key])
        path = run.folder / REPORT
        atomic_write_text(path, report_markdown(run))
    except OSError as exc:
        raise ReportError(f'{run.folder}: cannot write the report: {exc}') from None
    return path
