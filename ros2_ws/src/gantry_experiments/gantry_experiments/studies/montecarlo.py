"""
``gantry-sweep --monte-carlo N --seed S``: GIST-ILC with fixed gains over N random plants.

Each plant scales the nominal scenario's plant, every factor drawn independently:

=======================================  ================================================
masses m_e, m_c, m_1, m_2                x U(0.7, 1.3), one factor each
dampings Gamma_1, Gamma_2, Gamma_e       x U(0.7, 1.3), one factor each
flexure stiffness Kv                     x log-uniform(0.5, 2)
Coulomb friction of X1, X2 and Y         x log-uniform(0.5, 2), one factor per axis
non-repeating force sigma                U(0, 1) N (absolute; the scenario's seed)
=======================================  ================================================

All N plants are drawn before anything runs, from ``numpy.random.default_rng(S)`` as one
N x 12 array of uniforms in the column order of
:data:`~gantry_experiments.studies.scenarios.DRAWN` (row i is plant i, whatever N is), so the
plants, and with them every number, depend on the seed only: not on the workers or the
batching. :func:`gantry_experiments.studies.scenarios.draw_plants` draws the factors and
applies them to the scenario; this module runs one plant (:func:`run_plant`), and reduces
and writes the results; :mod:`gantry_experiments.studies.sweep` runs the plants.

Outputs: ``montecarlo.md``/``.csv``, the min, 5, 25, 50, 75, 95th percentile and max over the
plants that completed their trials of the final RMSE, MaxAE and tv_u (linear
interpolation) and of the iterations to converge (the rule of
:mod:`gantry_experiments.studies.compare`; order statistics with "never" ranked above every
number, so a percentile may read "never"); ``montecarlo_plants.csv``, one row per plant
with its factors; ``montecarlo.png``, histograms of the final RMSE and MaxAE (log x);
``montecarlo.json``, all of it. A plant that diverges or trips its safety envelope is
counted and listed with its status, and left out of the percentiles.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from gantry_experiments.studies.methods import run_method, summary_row
from gantry_experiments.studies.outputs import TV_U_SUM_NOTE, write_table
from gantry_experiments.studies.scenarios import DRAWN
from ilc_core.scenario import Scenario

PERCENTILES = (5, 25, 50, 75, 95)
STATISTICS = ('min',) + tuple(f'p{q}' for q in PERCENTILES) + ('max',)
METRICS = ('final_rmse', 'final_maxae', 'iterations_to_converge', 'final_tv_u')
NEVER = 'never'
"""A percentile of the iterations to converge that falls on a plant that never converged."""


def run_plant(index: int, scenario: Scenario, trials: int, method: str) -> dict[str, Any]:
    """Run one plant; return its summary, per-iteration RMSE and time (one Dask job)."""
    result = run_method(method, scenario, trials)
    s = summary_row(result)
    return {'plant': index, 'status': result['status'], 'trials_run': len(result['rows']),
            **{m: s[m] for m in METRICS}, 'best_rmse': s['best_rmse'],
            'max_peak_current': s['max_peak_current'],
            'rmse': [r['rmse'] for r in result['rows']], 'seconds': result['seconds']}


def percentiles(values: Sequence[float], method: str = 'linear') -> dict[str, float | None]:
    """Return min, the PERCENTILES and max of ``values`` (None each when there are none)."""
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return dict.fromkeys(STATISTICS)
    q = np.percentile(a, PERCENTILES, method=method)
    return dict(zip(STATISTICS, map(float, [a.min(), *q, a.max()])))


def summarize(plants: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Return counts, percentiles per metric and the diverged plants of a Monte Carlo run."""
    complete = [p for p in plants if p['status'] == 'complete']
    diverged = [p for p in plants if p['status'] != 'complete']
    stats: dict[str, dict[str, Any]] = {}
    for metric in ('final_rmse', 'final_maxae', 'final_tv_u'):
        stats[metric] = percentiles([p[metric] for p in complete
                                     if math.isfinite(p[metric])])
    # Never converged ranks above every iteration count; order statistics, no interpolation.
    its = percentiles([math.inf if p['iterations_to_converge'] is None
                       else p['iterations_to_converge'] for p in complete], 'inverted_cdf')
    stats['iterations_to_converge'] = {
        k: v if v is None else NEVER if math.isinf(v) else int(v) for k, v in its.items()}
    return {
        'plants': len(plants), 'complete': len(complete), 'diverged': len(diverged),
        'never_converged': sum(p['iterations_to_converge'] is None for p in complete),
        'percentiles': stats,
        'diverged_plants': [{'plant': p['plant'], 'status': p['status'],
                             'trials_run': p['trials_run'], 'draw': p.get('draw')}
                            for p in diverged]}


def _draw_text(draw: dict[str, float] | None) -> str:
    """Return a draw as ``name value, ...`` (3 significant digits)."""
    if not draw:
        return ''
    return ', '.join(f'{k} {v:.3g}' for k, v in draw.items())


def write_outputs(out: Path, record: dict[str, Any], figure: bool = True) -> None:
    """Write montecarlo.md/.csv/.json, montecarlo_plants.md/.csv and montecarlo.png."""
    summary = record['summary']
    stats = summary['percentiles']
    header = ['statistic', *METRICS]
    rows = [[s, *[stats[m][s] for m in METRICS]] for s in STATISTICS]
    lines = [
        f'Monte Carlo: {summary["plants"]} random plants (seed {record["seed"]}), '
        f'{record["trials"]} trials each, {record["method"]} with the base scenario\'s '
        f'gains; {record["runner"]}, wall {record["wall_seconds"]:.2f} s.',
        f'Completed {summary["complete"]}, of which {summary["never_converged"]} never '
        f'converged; diverged or tripped {summary["diverged"]} (not in the percentiles).',
        record['convergence_rule'], TV_U_SUM_NOTE]
    if summary['diverged_plants']:
        lines.append('Diverged or tripped plants:\n\n' + '\n'.join(
            f'- plant {d["plant"]} after {d["trials_run"]} trial(s): {d["status"]} '
            f'({_draw_text(d["draw"])})' for d in summary['diverged_plants']))
    write_table(out, 'montecarlo', header, rows, '\n\n'.join(lines))
    plants = record['plants']
    plant_header = ['plant', *DRAWN, 'status', 'trials_run', *METRICS, 'seconds']
    write_table(out, 'montecarlo_plants', plant_header,
                [[p['plant'], *[p['draw'][d] for d in DRAWN], p['status'], p['trials_run'],
                  *[p[m] for m in METRICS], p['seconds']] for p in plants],
                'One row per plant: drawn factors (random_force_std in N) and results.')
    (out / 'montecarlo.json').write_text(json.dumps(record, indent=1) + '\n')
    if figure:
        plot_histograms(out, [p for p in plants if p['status'] == 'complete'])


def plot_histograms(out: Path, plants: Sequence[dict[str, Any]]) -> None:
    """Write ``montecarlo.png``: histograms of the final RMSE and MaxAE, log x."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.0))
    for ax, (key, label) in zip(axes, (('final_rmse', 'final RMSE (m)'),
                                       ('final_maxae', 'final MaxAE (m)'))):
        values = np.array([p[key] for p in plants], dtype=float)
        values = values[np.isfinite(values) & (values > 0.0)]
        if values.size:
            low, high = values.min(), values.max()
            if high <= low:  # one distinct value: give the bin a width
                low, high = low / 1.1, high * 1.1
            bins = np.logspace(math.log10(low), math.log10(high), 30)
            ax.hist(values, bins=bins, color='C0', edgecolor='white')
            ax.axvline(float(np.median(values)), color='C3', label='median')
            ax.legend(fontsize=8)
        ax.set_xscale('log')
        ax.set_xlabel(label)
        ax.set_ylabel('plants')
        ax.grid(True, which='both', alpha=0.3)
    fig.suptitle(f'{len(plants)} plants that completed their trials')
    fig.tight_layout()
    fig.savefig(out / 'montecarlo.png', dpi=110)
    plt.close(fig)
