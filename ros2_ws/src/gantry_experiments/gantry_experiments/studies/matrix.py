"""
The comparison matrix: every method, with the paper's and with tuned gains, on every scenario.

``gantry-compare --matrix --tuned DIR`` runs each method of
:mod:`gantry_experiments.studies.compare` with its gain block of the scenario (``paper``: the
paper's gains for the sliding-mode laws, the 30 Hz pole placement for the PIDs) and, where
``DIR`` holds a tuned gain file of its law (``<law>.yaml``, written by ``gantry-tune``), with
those gains (``tuned``), against the
scenarios of :data:`~gantry_experiments.studies.scenarios.MATRIX_SCENARIOS`: the controller
keeps its gains and only the plant changes. Each cell holds the final RMSE and MaxAE, the
:class:`~gantry_experiments.studies.scores.Score` of the run (the worst MaxAE of e_d, e_x and
e_y over iterations :data:`~gantry_experiments.studies.scores.FIRST_SCORED`..N, the worst of
the three and which one it is, the final tv_u of each axis), the iterations to converge, the
summed tv_u (labelled so), the tv_u drift and the peak current. :data:`MATRIX_TRIALS` trials
per cell unless told otherwise.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

from gantry_common.interface import AXES
from gantry_common.spec import ConfigError
from gantry_experiments.studies import parallel
from gantry_experiments.studies.gains import GainSet
from gantry_experiments.studies.methods import METHOD_LAWS, run_method, summary_row
from gantry_experiments.studies.outputs import write_table
from gantry_experiments.studies.scenarios import MATRIX_SCENARIOS, named_scenarios
from gantry_experiments.studies.scores import (FIRST_SCORED, SCORE_KEYS, SCORE_NOTE, run_score,
                                              tv_u_drift)
from ilc_core.scenario import Scenario

PAPER, IDEAL, TUNED = 'paper', 'tuned_ideal', 'tuned'
"""Gain labels: the scenario file's, tuned on ideal plants, tuned on realistic plants."""
MATRIX_TRIALS = 50
"""Trials per cell of ``gantry-compare --matrix`` (and the manual's matrix): enough to show
a slow drift of a learning law."""


def cell(result: Mapping[str, Any]) -> dict[str, Any]:
    """Return the numbers of one matrix cell from a :func:`run_method` result."""
    s = summary_row(result)
    rows = result['rows']
    score = run_score(rows, result['status'] == 'complete')
    return {'status': result['status'], 'final_rmse': s['final_rmse'],
            'final_maxae': s['final_maxae'], **score.as_dict(),
            'iterations_to_converge': s['iterations_to_converge'],
            'final_tv_u_sum': s['final_tv_u'],
            'tv_u_drift': tv_u_drift(rows), 'max_peak_current': s['max_peak_current']}


def matrix_jobs(base: Scenario, methods: Sequence[str], tuned: Mapping[str, GainSet],
                trials: int, ideal: Mapping[str, GainSet] | None = None
                ) -> list[tuple[Any, ...]]:
    """
    Return the (method, gains label, scenario name, scenario, trials) of every cell.

    Each method runs with the paper's gains, with ``ideal`` (gain files tuned on ideal
    plants, if given) and with ``tuned``, where a gain set of its law is there.
    """
    scenarios = named_scenarios(base)
    sets = {PAPER: None, IDEAL: ideal or {}, TUNED: tuned}
    jobs = []
    for method in methods:
        law = METHOD_LAWS.get(method, (method, None))[0]
        for label, found in sets.items():
            if found is not None and law not in found:
                continue
            for name in MATRIX_SCENARIOS:
                scenario = scenarios[name]
                if found is not None:
                    scenario = found[law].apply(scenario, law)
                jobs.append((method, label, name, scenario, trials))
    return jobs


def run_cell(method: str, label: str, name: str, scenario: Scenario,
             trials: int) -> dict[str, Any]:
    """Run one cell (one Dask job)."""
    result = run_method(method, scenario, trials)
    return {'method': method, 'gains': label, 'scenario': name, **cell(result),
            'rows': result['rows']}


def run_matrix(base: Scenario, methods: Sequence[str], tuned: Mapping[str, Any], trials: int,
               runner: parallel.Runner | None = None,
               ideal: Mapping[str, GainSet] | None = None) -> list[dict[str, Any]]:
    """Run every cell on ``runner`` (default: serially); cells in job order."""
    runner = runner or parallel.Runner()
    return runner.map(run_cell, matrix_jobs(base, methods, tuned, trials, ideal), 'cells')


CELL_COLUMNS = ('final_rmse', 'final_maxae', *SCORE_KEYS.values(), 'worst_error', 'judged_by',
                'iterations_to_converge', *(f'final_tv_u_{a}' for a in AXES), 'final_tv_u_sum',
                'tv_u_drift', 'max_peak_current', 'status')
PIVOTS = {'worst_maxae': 'e_d', 'worst_maxae_ex': 'e_x', 'worst_maxae_ey': 'e_y',
          'worst_error': 'the worst of e_d, e_x, e_y'}
"""The pivot tables of a matrix folder: the key of each and the error it shows."""
MATRIX_NOTE = (
    'One row per method, gain set and scenario; the controller keeps its gains and only the '
    f'plant changes. {SCORE_NOTE}; '
    f'tv_u_drift = max over iterations >= {FIRST_SCORED} of tv_u / tv_u({FIRST_SCORED}) - 1; '
    'final_tv_u_<axis> = sum over k of |u(k) - u(k-1)| of that axis in the last iteration (A), '
    'final_tv_u_sum = their sum over the 3 axes; max_peak_current = the '
    'largest |u| of the run (A). Gains: paper = the scenario file\'s blocks, tuned = '
    'gantry-tune\'s gain files.')


def write_matrix(out: Path, base: Scenario, trials: int, cells: Sequence[Mapping[str, Any]],
                 tuned: Mapping[str, Any], figure: bool = True) -> None:
    """
    Write matrix.md/.csv (long form), one pivot per judged error (matrix_worst_maxae.md of
    e_d, matrix_worst_maxae_ex.md, matrix_worst_maxae_ey.md, matrix_worst_error.md), .json, .png.
    """
    out.mkdir(parents=True, exist_ok=True)
    header = ['method', 'gains', 'scenario', *CELL_COLUMNS]
    write_table(out, 'matrix', header,
                [[c['method'], c['gains'], c['scenario'], *(c[k] for k in CELL_COLUMNS)]
                 for c in cells], MATRIX_NOTE)
    for key, what in PIVOTS.items():
        labels, grid = pivot(cells, key)
        write_table(out, f'matrix_{key}', ['method / gains', *MATRIX_SCENARIOS],
                    [[label, *row] for label, row in zip(labels, grid)],
                    f'Worst MaxAE of {what} over iterations {FIRST_SCORED}..{trials} (m); '
                    'inf = diverged or tripped.')
    labels, grid = pivot(cells, 'worst_error')
    (out / 'matrix.json').write_text(json.dumps({
        'format': 'gist-ilc-matrix/1', 'trials': trials, 'first_scored': FIRST_SCORED,
        'scenarios': list(MATRIX_SCENARIOS), 'base_config': base.to_dict(),
        'tuned': {law: {'gains': dataclasses.asdict(g.gains),
                        'learning': g.learning and dataclasses.asdict(g.learning)}
                  for law, g in tuned.items()},
        'note': MATRIX_NOTE, 'cells': list(cells)}, indent=1, default=str) + '\n')
    if figure:
        plot_matrix(out, labels, grid, trials)
    write_matrix_report(out)


def write_matrix_report(out: Path) -> Path:
    """Write report.md of a matrix folder from its tables (what ``gantry-report`` shows)."""
    record = json.loads((out / 'matrix.json').read_text())
    if record.get('format') != 'gist-ilc-matrix/1':
        raise ConfigError(f'{out}/matrix.json: not a comparison matrix')
    tuned = ', '.join(sorted(record['tuned'])) or 'none'
    text = '\n'.join([
        f'# Comparison matrix ({record["trials"]} trials per cell)', '',
        f'Tuned gain files for: {tuned}.', '',
        *(line for key, what in PIVOTS.items() if (out / f'matrix_{key}.md').is_file()
          for line in (f'## Worst MaxAE of {what}', '', (out / f'matrix_{key}.md').read_text())),
        '![matrix](matrix.png)' if (out / 'matrix.png').is_file() else '', '',
        '## Every cell', '', (out / 'matrix.md').read_text()])
    (out / 'report.md').write_text(text)
    return out / 'report.md'


def pivot(cells: Sequence[Mapping[str, Any]], key: str) -> tuple[list[str], list[list[Any]]]:
    """Return row labels (method / gains) and the grid of ``key`` by scenario."""
    labels: list[str] = []
    grid: dict[str, dict[str, Any]] = {}
    for c in cells:
        label = f'{c["method"]} / {c["gains"]}'
        if label not in grid:
            labels.append(label)
            grid[label] = {}
        grid[label][c['scenario']] = c[key]
    return labels, [[grid[label].get(s) for s in MATRIX_SCENARIOS] for label in labels]


def plot_matrix(out: Path, labels: Sequence[str], grid: Sequence[Sequence[Any]],
                trials: int) -> None:
    """Write matrix.png: log10 of the worst error (of e_d, e_x, e_y) per cell."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    values = np.array([[math.inf if v is None else v for v in row] for row in grid], float)
    shown = np.log10(np.where(np.isfinite(values), values, np.nan))
    fig, ax = plt.subplots(figsize=(1.0 + 0.9 * len(MATRIX_SCENARIOS), 1.2 + 0.45 * len(labels)))
    image = ax.imshow(shown, cmap='viridis_r', aspect='auto')
    ax.set_xticks(range(len(MATRIX_SCENARIOS)), MATRIX_SCENARIOS, rotation=45, ha='right')
    ax.set_yticks(range(len(labels)), labels)
    for i, row in enumerate(values):
        for j, v in enumerate(row):
            text = f'{v * 1e6:.2g}' if math.isfinite(v) else 'div.'
            ax.text(j, i, text, ha='center', va='center', fontsize=7, color='white')
    fig.colorbar(image, ax=ax, label='log10 worst MaxAE of e_d, e_x, e_y (m)')
    ax.set_title(f'Worst MaxAE of e_d, e_x, e_y over iterations {FIRST_SCORED}-{trials} '
                 '(cells in um)')
    fig.tight_layout()
    fig.savefig(out / 'matrix.png', dpi=110)
    plt.close(fig)
