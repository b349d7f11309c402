"""
The README's comparison, shaping, sweep and matrix tables, computed from the code.

    .venv/bin/python tools/readme_tables.py                 # print the tables
    .venv/bin/python tools/readme_tables.py --write-record  # and refresh the record

Every number of those README tables comes from :func:`compute` (the same runs as
``gantry-compare --trials 20``, the shaping study, ``gantry-sweep --trials 10`` and
``gantry-compare --matrix --trials 20`` with the packaged tuned gains), and :func:`render`
formats it. ``tests/test_readme_tables.py`` runs :func:`compute` again, checks the numbers
against the record ``tests/records/readme_tables.json`` and checks that README.md holds
every rendered table, so neither the code nor the README can drift from the other.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path
from typing import Any

from gantry_experiments.studies import gains, matrix, methods, parallel, scenarios, scores
from ilc_core.scenario_file import load_scenario
from gantry_experiments.studies.sweep import run_sweep

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / 'tests' / 'records' / 'readme_tables.json'
COMPARE_TRIALS, SWEEP_TRIALS, MATRIX_TRIALS = 20, 10, 20
TABLE_METHODS = ('pid', 'st', 'gst', 'pid_ilc', 'gist_ilc', 'gist_ilc_q')
"""The methods the recorded tables hold (noilc has no tuned gains or record yet)."""
NAMES = {'pid': 'PID', 'st': 'super-twisting, no learning',
         'gst': 'generalized super-twisting, no learning', 'pid_ilc': 'PID + PD-ILC',
         'gist_ilc': 'GIST-ILC (paper)', 'gist_ilc_q': 'GIST-ILC + memory shaping'}
SCENARIO_NAMES = {
    'nominal': 'nominal', 'mass_x0.7': 'masses ×0.7', 'mass_x1.3': 'masses ×1.3',
    'damping_x0.7': 'dampings ×0.7', 'damping_x1.3': 'dampings ×1.3',
    'k_v_x0.5': 'flexure Kv ×0.5', 'k_v_x2': 'flexure Kv ×2', 'friction_x0.5': 'friction ×0.5',
    'friction_x2': 'friction ×2', 'random_force_1N': 'non-repeating force, σ = 1 N',
    'encoder_1um': 'encoder 1 µm', 'flexure_literal': 'literal flexure sign'}
GOALS = {'nominal_um': 1.0, 'mismatch_um': 3.0, 'tv_u_drift': 0.10}


def _slim(cell: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in cell.items() if k != 'rows'}


def compute(runner: parallel.Runner | None = None) -> dict[str, Any]:
    """Run everything the tables show; return JSON-ready numbers."""
    runner = runner or parallel.Runner()
    base = load_scenario()
    compare = [methods.summary_row(r) for r in methods.run_all(base, COMPARE_TRIALS,
                                                               TABLE_METHODS, runner)]
    shaping = {}
    for method in ('gist_ilc', 'gist_ilc_q'):
        rows = methods.run_method(method, base, COMPARE_TRIALS)['rows']
        later = [r for r in rows if r['iteration'] >= scores.FIRST_SCORED]
        shaping[method] = {'worst_maxae': scores.worst_maxae(rows),
                           'tv_u_4': later[0]['tv_u'], 'tv_u_last': rows[-1]['tv_u'],
                           'tv_u_max': max(r['tv_u'] for r in later),
                           'final_rmse': rows[-1]['rmse']}
    sweep, _ = run_sweep(base, SWEEP_TRIALS, runner)
    sweep_rows = [{'scenario': r['scenario'], **methods.summary_row(r)} for r in sweep]
    tuned = gains.tuned_gains(gains.packaged_tuned_folder(), base)
    cells = matrix.run_matrix(base, list(TABLE_METHODS), tuned, MATRIX_TRIALS, runner)
    return {'format': 'readme-tables/1', 'compare': compare, 'shaping': shaping,
            'sweep': sweep_rows, 'matrix': [_slim(c) for c in cells],
            'tuned': sorted(tuned)}


def _sci(value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return '—'
    return f'{value:.2e}'.replace('e-0', 'e-').replace('e+0', 'e')


def _um(value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return 'div.'
    return f'{value * 1e6:.3g}'


def _amps(value: float) -> str:
    return f'{value:.0f}' if value >= 100 else f'{value:.2g}'


def _converges(value: int | None, best: float | None = None) -> str:
    if value is None:
        return f'never (best {_sci(best)})' if best is not None else '—'
    return str(value)


def render(record: dict[str, Any]) -> dict[str, str]:
    """Return each README table as Markdown."""
    out = {}
    lines = ['| Method | Converges at | Final RMSE (m) | Final MaxAE (m) | Final tv_u (A) | '
             'Peak current (A) |', '| --- | --- | --- | --- | --- | --- |']
    for s in record['compare']:
        lines.append(f'| {NAMES[s["method"]]} | '
                     f'{_converges(s["iterations_to_converge"], s["best_rmse"])} | '
                     f'{_sci(s["final_rmse"])} | {_sci(s["final_maxae"])} | '
                     f'{_amps(s["final_tv_u"])} | {s["max_peak_current"]:.2f} |')
    out['compare'] = '\n'.join(lines)
    paper, shaped = record['shaping']['gist_ilc'], record['shaping']['gist_ilc_q']
    out['shaping'] = '\n'.join([
        f'| Over {COMPARE_TRIALS} iterations | Paper\'s law | Memory shaping |',
        '| --- | --- | --- |',
        f'| highest MaxAE, iterations 4–{COMPARE_TRIALS} | {_sci(paper["worst_maxae"])} m | '
        f'{_sci(shaped["worst_maxae"])} m |',
        f'| tv_u, iteration 4 → {COMPARE_TRIALS} (highest) | {paper["tv_u_4"]:.0f} → '
        f'{paper["tv_u_last"]:.0f} A ({paper["tv_u_max"]:.0f}) | {shaped["tv_u_4"]:.0f} → '
        f'{shaped["tv_u_last"]:.0f} A ({shaped["tv_u_max"]:.0f}) |',
        f'| RMSE at iteration {COMPARE_TRIALS} | {_sci(paper["final_rmse"])} m | '
        f'{_sci(shaped["final_rmse"])} m |'])
    lines = ['| Scenario | Final RMSE (m) | Final MaxAE (m) | Converges at | Final tv_u (A) |',
             '| --- | --- | --- | --- | --- |']
    for s in record['sweep']:
        if s['status'] != 'complete':
            status = re.sub(r'(\d+\.\d{3})\d+', r'\1', s['status'])  # 3 decimals suffice
            lines.append(f'| {SCENARIO_NAMES[s["scenario"]]} | {status} | | | |')
            continue
        lines.append(f'| {SCENARIO_NAMES[s["scenario"]]} | {_sci(s["final_rmse"])} | '
                     f'{_sci(s["final_maxae"])} | {_converges(s["iterations_to_converge"])} | '
                     f'{s["final_tv_u"]:.0f} |')
    out['sweep'] = '\n'.join(lines)
    labels, grid = matrix.pivot(record['matrix'], 'worst_maxae')
    lines = ['| Method / gains | ' + ' | '.join(SCENARIO_NAMES[s] for s in
                                                scenarios.MATRIX_SCENARIOS) + ' |',
             '| --- |' + ' --- |' * len(scenarios.MATRIX_SCENARIOS)]
    for label, row in zip(labels, grid):
        lines.append(f'| {label} | ' + ' | '.join(_um(v) for v in row) + ' |')
    out['matrix'] = '\n'.join(lines)
    out['goals'] = render_goals(goals(record))
    return out


def _cells(record: dict[str, Any], method: str, gains: str) -> dict[str, dict[str, Any]]:
    return {c['scenario']: c for c in record['matrix']
            if c['method'] == method and c['gains'] == gains}


def goals(record: dict[str, Any]) -> dict[str, Any]:
    """Return the issue's goals for tuned GIST-ILC: the measured values and whether met."""
    gist = _cells(record, 'gist_ilc', matrix.TUNED)
    if not gist or not _cells(record, 'pid', matrix.TUNED):
        return {}
    mismatch = {s: gist[s]['worst_maxae'] for s in scenarios.MISMATCH_SCENARIOS}
    worst = max(mismatch, key=mismatch.get)
    drift = max(c['tv_u_drift'] for c in gist.values())
    out = {'nominal': gist['nominal']['worst_maxae'], 'mismatch': mismatch[worst],
           'mismatch_scenario': worst, 'tv_u_drift': drift,
           'met': {'nominal': gist['nominal']['worst_maxae'] <= GOALS['nominal_um'] * 1e-6,
                   'mismatch': mismatch[worst] <= GOALS['mismatch_um'] * 1e-6,
                   'tv_u_drift': drift <= GOALS['tv_u_drift']}}
    for key, label in (('pid_tuned', matrix.TUNED), ('pid_paper', matrix.PAPER)):
        pid = _cells(record, 'pid', label)
        there = max(scenarios.MISMATCH_SCENARIOS, key=lambda s: pid[s]['worst_maxae'])
        out[key] = {'scenario': there, 'pid': pid[there]['worst_maxae'],
                    'gist': gist[there]['worst_maxae']}
        out['met'][key] = gist[there]['worst_maxae'] < pid[there]['worst_maxae']
    return out


def render_goals(g: dict[str, Any]) -> str:
    """Return the goals table."""
    if not g:
        return ''
    yes = {True: 'met', False: '**not met**'}
    return '\n'.join([
        '| Goal (tuned GIST-ILC, one gain set) | Measured | |', '| --- | --- | --- |',
        f'| worst MaxAE over iterations 4–{MATRIX_TRIALS}, nominal, ≤ 1 µm | '
        f'{_um(g["nominal"])} µm | {yes[g["met"]["nominal"]]} |',
        f'| worst MaxAE on every mismatch scenario ≤ 3 µm | {_um(g["mismatch"])} µm '
        f'({SCENARIO_NAMES[g["mismatch_scenario"]]}) | {yes[g["met"]["mismatch"]]} |',
        f'| tv_u within 10 % of iteration 4\'s (every scenario) | '
        f'+{100 * g["tv_u_drift"]:.1f} % at most | {yes[g["met"]["tv_u_drift"]]} |',
        *(f'| beats the {what} on that PID\'s worst mismatch scenario '
          f'({SCENARIO_NAMES[g[key]["scenario"]]}) | {_um(g[key]["gist"])} µm vs '
          f'{_um(g[key]["pid"])} µm | {yes[g["met"][key]]} |'
          for key, what in (('pid_paper', 'PID designed on the nominal model (30 Hz)'),
                            ('pid_tuned', 'PID tuned like it (gantry-tune, same budget)')))])


def main(argv: list[str] | None = None) -> int:
    """Print the tables; with --write-record also store the numbers."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--write-record', action='store_true')
    parser.add_argument('--jobs', type=int, default=parallel.default_jobs())
    args = parser.parse_args(argv)
    with parallel.connect(parallel.Plan(jobs=args.jobs, quiet=True)) as runner:
        record = compute(runner)
    if args.write_record:
        RECORD.parent.mkdir(parents=True, exist_ok=True)
        RECORD.write_text(json.dumps(record, indent=1) + '\n')
    for name, text in render(record).items():
        print(f'<!-- {name} -->\n{text}\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
