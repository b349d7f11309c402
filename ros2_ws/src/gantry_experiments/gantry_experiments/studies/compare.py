"""
The comparison of ``gantry-compare``: the baselines and GIST-ILC on the same plant and loop.

Every method is a law of :mod:`gist_controller.laws` with its gain block of the scenario
(plus, for ``gist_ilc_q``, the memory shaping below), run through
:func:`ilc_core.offline.run_offline` on the same scenario (plant, reference,
timing) and scored by the same :class:`TrialRecord` metrics; a plugin law is a method by
its own name. The methods run as Dask tasks (:mod:`gantry_experiments.studies.parallel`:
``--jobs`` local workers, one per core by default, 0 = serially; ``--scheduler``;
``--batch-size``; ``--quiet``):

=============  ==============================================================
``pid``        PID, feedforward-free, pole placement (see below); no learning
``st``         classic super-twisting: the GIST law with kc = 0 and q = 0
``gst``        generalized super-twisting: the GIST law with q = 0
``pid_ilc``    PD-type ILC with a zero-phase Q-filter on top of the PID
``gist_ilc``   the paper's GIST-ILC (with the scenario's ``learning`` options)
``gist_ilc_q`` GIST-ILC with the memory shaping of :data:`SHAPED_LEARNING`
``noilc``      lifted norm-optimal ILC on top of the PID (:mod:`gist_controller.laws.noilc`)
=============  ==============================================================

**PID tuning.** Triple pole at ``-w`` on each axis' nominal model ``M s^2 + Gamma s``
(:func:`gist_controller.laws.pid.pole_placement_pid`), ``w = 2 pi 30 rad/s``. On the
ideal sensor the PID only gets better with w, so w was chosen with the 1 um encoder of
the robustness sweep (velocity = difference of quantised positions), one trial each:

======  ==========  ==========  =========  ============
f (Hz)  RMSE (m)    MaxAE (m)   tv_u (A)   peak |u| (A)
======  ==========  ==========  =========  ============
5       3.24e-05    5.59e-05    4.8        0.41
10      4.72e-06    1.13e-05    12.5       0.42
20      7.90e-07    2.83e-06    37.9       0.43
30      3.70e-07    1.41e-06    74.0       0.44
40      3.29e-07    1.41e-06    121.5      0.48
60      1.02e-06    3.54e-06    466.9      0.94
80      3.51e-05    7.64e-05    32647      10.0 (saturates)
======  ==========  ==========  =========  ============

30 Hz is within 15 % of the best RMSE at 60 % of the chattering of 40 Hz, and a factor 2
below the bandwidth at which quantisation noise takes over. **PD-ILC** (``pid_ilc``). ``lp = kp``,
``ld = kd`` of that axis' PID (learning gain 1; 5 diverges within 10 trials), a
one-sample lead and a zero-phase Q with a 40 Hz cutoff.

**Convergence rule** (:func:`iterations_to_converge`): a run has converged at the first
iteration i* from which every later RMSE stays within a factor 2 of the best RMSE of the
run: ``RMSE_j <= 2 min_l RMSE_l`` for all j >= i*, held for at least 3 iterations
(``i* <= N - 2``; in runs shorter than 3 trials, for all of them). A run whose RMSE has
left that band again by its last iterations has not converged (reported as empty). A method that
does not learn repeats the same trial, so it "converges" at iteration 1: at its own,
unimproved level.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Sequence

from gantry_common.interface import AXES
from gantry_experiments.studies import matrix
from gantry_experiments.studies.methods import (CONVERGENCE_FACTOR, CONVERGENCE_NOTE,
                                                METHOD_LAWS, SHAPED_LEARNING, run_all,
                                                summary_row)
from gantry_experiments.studies.outputs import (TV_U_SUM_NOTE, _fmt, per_iteration_table,
                                                plot_convergence, plot_metric, write_table)
from gantry_experiments.studies.scores import SCORE_NOTE
from gist_controller.laws.pid import design_pid_gains
from ilc_core.scenario import Scenario

__all__ = ['print_summaries', 'run_all', 'write_comparison', 'write_matrix_outputs']


def write_comparison(out: Path, scenario: Scenario, trials: int,
                     results: Sequence[dict[str, Any]], figures: bool = True) -> None:
    """Write the tables (Markdown and CSV), figures and compare.json into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    summaries = [summary_row(r) for r in results]
    for name, key, note in (
            ('accuracy_rmse', 'rmse', 'Trajectory RMSE (m) per iteration.'),
            ('accuracy_maxae', 'maxae', 'Trajectory MaxAE (m) per iteration: of e_d.'),
            ('accuracy_maxae_ex', 'maxae_ex', 'MaxAE of the X tracking error e_x (m) per '
             'iteration.'),
            ('accuracy_maxae_ey', 'maxae_ey', 'MaxAE of the Y tracking error e_y (m) per '
             'iteration.'),
            ('chattering', 'tv_u', 'Chattering per iteration: ' + TV_U_SUM_NOTE),
            *((f'chattering_{a}', f'tv_u_{a}', f'Chattering of axis {a} per iteration: the '
               'sum over k of |u(k) - u(k-1)| (A).') for a in AXES),
            ('peak_current', 'peak_current', 'Peak |u| over the 3 axes (A), per iteration.')):
        header, rows = per_iteration_table(results, key)
        write_table(out, name, header, rows, note)
    header = list(summaries[0]) if summaries else []
    write_table(out, 'convergence', header, [[s[h] for h in header] for s in summaries],
                f'{CONVERGENCE_NOTE}\n\n{SCORE_NOTE}.')
    (out / 'compare.json').write_text(json.dumps({
        'format': 'gist-ilc-compare/1', 'trials': trials, 'config': scenario.to_dict(),
        'convergence_rule': CONVERGENCE_NOTE,
        'laws': {r['method']: METHOD_LAWS.get(r['method'], (r['method'], None))[0]
                 for r in results},
        'gains': {block: dataclasses.asdict(gains)
                  for block, gains in sorted(scenario.gain_blocks.items())},
        'pid_gains': [dataclasses.asdict(g) for g in design_pid_gains(scenario.gain_blocks['pid'])]
        if 'pid' in scenario.gain_blocks else None,
        'shaped_learning': dataclasses.asdict(SHAPED_LEARNING),
        'summary': summaries, 'results': list(results)}, indent=1) + '\n')
    if figures:
        plot_metric(out, 'accuracy', results,
                    [('rmse', 'RMSE of e_d (m)'), ('maxae', 'MaxAE of e_d (m)'),
                     ('maxae_ex', 'MaxAE of e_x (m)'), ('maxae_ey', 'MaxAE of e_y (m)')], True)
        plot_metric(out, 'chattering', results, [('tv_u', 'tv_u summed over the 3 axes (A)')],
                    True)
        plot_metric(out, 'peak_current', results, [('peak_current', 'peak |u| (A)')], False)
        plot_convergence(out, summaries, CONVERGENCE_FACTOR)


def print_summaries(results: Sequence[dict[str, Any]]) -> None:
    """Print one line per method: convergence, RMSE and MaxAE, scores, tv_u, peak current."""
    for s in (summary_row(r) for r in results):
        print(f'{s["method"]:>10}: converge {_fmt(s["iterations_to_converge"]) or "never":>5}, '
              f'final RMSE {s["final_rmse"]:.3e} m, MaxAE {s["final_maxae"]:.3e} m, '
              f'worst MaxAE e_d / e_x / e_y {s["worst_maxae"]:.3e} / '
              f'{s["worst_maxae_ex"]:.3e} / {s["worst_maxae_ey"]:.3e} m, '
              f'tv_u_sum (3 axes) {s["final_tv_u"]:.1f} A, peak {s["max_peak_current"]:.2f} A '
              f'[{s["status"]}]')


def write_matrix_outputs(out: Path, scenario: Scenario, trials: int,
                         cells: Sequence[dict[str, Any]], tuned: dict[str, Any],
                         figures: bool = True) -> None:
    """Write and print the comparison matrix (``gantry-compare --matrix``)."""
    matrix.write_matrix(out, scenario, trials, cells, tuned, figures)
    labels, grid = matrix.pivot(cells, 'worst_error')
    for label, row in zip(labels, grid):
        print(f'{label:>22}: worst MaxAE of e_d, e_x, e_y ' + ' '.join(f'{v:.2e}' for v in row))
    pivots = ', '.join(f'matrix_{key}.md' for key in matrix.PIVOTS)
    print(f'matrix: {out}/matrix.md, {pivots}, matrix.png')
