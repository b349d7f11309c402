"""
The text of report.md: the run, the figures with their captions and the Table II indices.

Every number of the table is written as :data:`NUMBER_FORMAT`, and a closing sentence says
whether the indices recomputed from the per-sample data agree with the recorded ones.
"""

from __future__ import annotations

from gantry_common.interface import TRIAL_SUMMARY
from gantry_common.spec import ConfigError
from gantry_common.interface import AXES
from gantry_common.wall_figures import SUMMARY_PREFIX
from gantry_experiments.report.figures import (FIGURES, LEARNING_FIGURES, WALL_FIGURES,
                                               wall_entries)
from gantry_experiments.report.loaders import BAGS_DIR, RunData, select_iterations
from gist_controller.laws import law_named
from ilc_core.metrics import METRIC_KEYS
from ilc_core.results import SERIES_DIR, SUMMARY
from ilc_core.scenario import LAW_BLOCK, LAW_KEY

NUMBER_FORMAT = '%.6e'
"""How every number of the Markdown table is written (round-trips to 7 significant digits)."""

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


def law_gains(config: dict) -> dict:
    """Return ``controller.law`` and the gains of that law from a summary's config."""
    selector = dict(config.get(LAW_BLOCK, {}))
    law = selector.get(LAW_KEY)
    try:
        block = law_named(law).block if law is not None else LAW_BLOCK
    except ConfigError:  # a plugin law that is not installed here: its block is its name
        block = law
    return {**selector, **config.get(block, {})}


def report_markdown(run: RunData) -> str:
    """Return the text of report.md for a loaded run."""
    summary = run.summary
    selected = select_iterations(run.iterations)
    source = {'series': f'`{SERIES_DIR}/` and `{SUMMARY}`',
              'bags': f'`{BAGS_DIR}/trial_NNNN` rosbags (indices from `{TRIAL_SUMMARY}`)'}
    gains = ', '.join(f'{k} = {v}' for k, v in law_gains(summary.get('config', {})).items()) \
        or 'not recorded'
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
        'trajectory': f'Fig. 4 - Trajectory error in iteration {run.detail}: the path '
                      '(x = (y1+y2)/2, yy) on the X-Y plane, coloured by e_d = |x - yy|/sqrt(2).',
        'tracking': f'Fig. 5 - Tracking in iterations {", ".join(map(str, selected))}: '
                    'positions and errors of X and Y; bottom row: errors of iteration '
                    f'{run.detail}.',
        'sliding': 'Fig. 6 - Sliding variables (left) and control inputs (right) of the X1, '
                   f'X2 and Y carriages in iterations {", ".join(map(str, selected))}.',
        'error_convergence': 'Fig. 7 - RMSE and MaxAE of e_d, e_x and e_y against the '
                             'iteration (log scale).',
        'sliding_convergence': 'Fig. 8 - RMSSV and MaxASV of s1, s2 and sy against the '
                               'iteration (log scale).',
    }
    wall = wall_entries(run)
    captions['wall_latency'] = (
        'Wall clock - left: the share of commands per state-to-command latency, per '
        'iteration (the last bin also counts every longer one); right: the deadlines each '
        'carriage missed per iteration (the plant held its last command).')
    captions['learning_condition'] = (
        'Learning - the convergence condition |Q (1 - L PS)| of each carriage over frequency, '
        'on the design model and on the plant linearised at rest: below 1 the memory '
        'contracts from trial to trial (checked before the run).')
    figures = {**FIGURES, **(WALL_FIGURES if wall else {}),
               **(LEARNING_FIGURES if run.conditions else {})}
    out += ['## Figures', '']
    for key, name in figures.items():
        out += [f'![{captions[key]}]({name})', '', f'*{captions[key]}*', '']
    out += [
        '## Table II indices per iteration', '',
        'e_d = |x - yy|/sqrt(2), e_x = x - r, e_y = yy - r with x = (y1 + y2)/2; s_j is the '
        'sliding variable of carriage j; tv_u = sum |u(k) - u(k-1)| per carriage. Every value '
        f'is written as `{NUMBER_FORMAT}` (seven significant digits).', '',
        metrics_table(run.metrics),
        _recompute_note(run), '',
    ]
    if wall:
        out += ['## Wall clock per iteration', '',
                'The plant stepped every Ts on the monotonic clock; a command that missed its '
                "sample's deadline was held (an overrun). Latency: from the state sent to "
                'the command received; period: between two steps of the plant. Skipped: samples '
                'whose state a controller never acted on, a newer one having come first (each '
                'is also an overrun).', '',
                wall_table(wall), '']
    return '\n'.join(out)


WALL_COLUMNS = (
    *((f'overruns_{a}', f'overruns {a}') for a in AXES),
    *((f'skipped_{a}', f'skipped {a}') for a in AXES),
    ('longest_miss_run', 'longest miss run'),
    ('latency_p50', 'latency p50 [ms]'), ('latency_p99', 'latency p99 [ms]'),
    ('latency_max', 'latency max [ms]'), ('period_mean', 'period mean [ms]'),
    ('period_std', 'period std [ms]'), ('period_worst', 'period worst [ms]'),
)
"""The wall-clock table's columns after 'Iteration': (summary key after 'wall_', header)."""


def wall_table(entries: dict[int, dict]) -> str:
    """Return the Markdown table of the wall-clock figures (times in ms, counts as is)."""
    lines = ['| Iteration | ' + ' | '.join(h for _, h in WALL_COLUMNS) + ' |',
             '|---' * (len(WALL_COLUMNS) + 1) + '|']
    for i in sorted(entries):
        cells = []
        for key, _ in WALL_COLUMNS:
            value = entries[i][SUMMARY_PREFIX + key]
            cells.append(str(value) if isinstance(value, int) else f'{value * 1e3:.3f}')
        lines.append(f'| {i} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)
