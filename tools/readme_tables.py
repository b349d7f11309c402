"""
The manual's comparison, shaping, sweep and matrix tables, computed from the code.

    .venv/bin/python tools/readme_tables.py                 # print the tables
    .venv/bin/python tools/readme_tables.py --write-record  # and refresh the record

Every number of those tables comes from :func:`compute` (the same runs as
``gantry-compare --trials 20``, the shaping study, ``gantry-sweep --trials 10`` and
``gantry-compare --matrix --trials 20`` with the packaged tuned gains), and :func:`render`
formats it. ``PAGES`` names the page of the manual that shows each table.
``tests/test_readme_tables.py`` runs :func:`compute` again, checks the numbers against the
record ``tests/records/readme_tables.json`` and checks that each page holds its rendered
tables, so neither the code nor the manual can drift from the other.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path
from typing import Any

from gantry_common.interface import AXES
from gantry_experiments.studies import (boundary, gains, matrix, methods, parallel, scenarios,
                                        scores)
from ilc_core.scenario_file import load_scenario
from gantry_experiments.studies.sweep import run_sweep

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / 'tests' / 'records' / 'readme_tables.json'
COMPARE_TRIALS, SWEEP_TRIALS, MATRIX_TRIALS = 20, 10, 20
NAMES = {'pid': 'PID', 'st': 'super-twisting, no learning',
         'gst': 'generalized super-twisting, no learning', 'pid_ilc': 'PID + PD-ILC',
         'gist_ilc': 'GIST-ILC (paper)', 'gist_ilc_q': 'GIST-ILC + memory shaping',
         'noilc': 'PID + norm-optimal ILC'}
SCENARIO_NAMES = {
    'nominal': 'nominal', 'mass_x0.7': 'masses ×0.7', 'mass_x1.3': 'masses ×1.3',
    'damping_x0.7': 'dampings ×0.7', 'damping_x1.3': 'dampings ×1.3',
    'k_v_x0.5': 'flexure Kv ×0.5', 'k_v_x2': 'flexure Kv ×2', 'friction_x0.5': 'friction ×0.5',
    'friction_x2': 'friction ×2', 'random_force_1N': 'non-repeating force, σ = 1 N',
    'encoder_1um': 'encoder 1 µm', 'flexure_literal': 'literal flexure sign',
    'delay_1': 'delay 1 sample', 'delay_2': 'delay 2 samples',
    'current_loop_1kHz': 'current loop 1 kHz', 'current_loop_2kHz': 'current loop 2 kHz',
    'encoder_noise_10nm': 'encoder noise 10 nm', 'mode_300Hz': 'mode 300 Hz',
    'mode_50Hz': 'mode 50 Hz', 'delay_1_loop_2kHz': 'delay 1 + loop 2 kHz',
    'realistic': 'realistic (delay 1, loop 2 kHz, noise, mode 300 Hz)',
    'realistic_mode_50Hz': 'realistic, mode 50 Hz',
    'realistic_delay_2': 'realistic, delay 2, loop 1 kHz'}
BOUNDARY_METHODS = ('pid', 'pid_ilc', 'noilc', 'gist_ilc')
"""The tuned methods of the boundary table: the PID, the two model-based ILCs, GIST-ILC."""
VERDICT_METHODS = ('pid', 'st', 'gst', 'pid_ilc', 'noilc', 'gist_ilc')
"""The tuned methods of the verdict tables (every law, with its own tuned gain file)."""
GOAL_FACTOR, GOAL_TV_U = 2.0, 10.0
"""Tuned GIST-ILC against tuned PID on the worst realistic scenario: MaxAE, tv_u factors."""
GOALS = {'nominal_um': 1.0, 'mismatch_um': 3.0, 'tv_u_drift': 0.10}
PAGES = {'compare': 'docs/tuning.md', 'shaping': 'docs/tuning.md', 'sweep': 'docs/tuning.md',
         'matrix': 'docs/tuning.md', 'matrix_realistic': 'docs/tuning.md',
         'goals': 'docs/tuning.md', 'verdict': 'docs/tuning.md',
         'realistic_goal': 'docs/tuning.md', 'boundary': 'docs/tuning.md'}
"""The page of the manual (relative to the repository) that shows each table of :func:`render`."""


def _slim(cell: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in cell.items() if k != 'rows'}


def compute(runner: parallel.Runner | None = None) -> dict[str, Any]:
    """Run everything the tables show; return JSON-ready numbers."""
    runner = runner or parallel.Runner()
    base = load_scenario()
    compare = [methods.summary_row(r) for r in methods.run_all(base, COMPARE_TRIALS,
                                                               runner=runner)]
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
    ideal = gains.tuned_gains(gains.packaged_ideal_folder(), base)
    cells = matrix.run_matrix(base, list(methods.METHODS), tuned, MATRIX_TRIALS, runner, ideal)
    edge = boundary.run_boundary(base, BOUNDARY_METHODS,
                                 {matrix.IDEAL: ideal, matrix.TUNED: tuned}, MATRIX_TRIALS,
                                 runner)
    return {'format': 'readme-tables/2', 'compare': compare, 'shaping': shaping,
            'sweep': sweep_rows, 'matrix': [_slim(c) for c in cells], 'boundary': edge,
            'tuned': sorted(tuned), 'tuned_ideal': sorted(ideal)}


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
    """Return each table of the manual as Markdown, by name (the keys of ``PAGES``)."""
    out = {}
    lines = ['| Method | Converges at | Final RMSE (m) | Final MaxAE (m) | '
             'Final tv_u, sum of the 3 axes (A) | '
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
    lines = ['| Scenario | Final RMSE (m) | Final MaxAE (m) | Converges at | '
             'Final tv_u, sum of the 3 axes (A) |',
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
    for name, names in (('matrix', scenarios.MODEL_SCENARIOS),
                        ('matrix_realistic', scenarios.REALISTIC_SCENARIOS)):
        columns = [scenarios.MATRIX_SCENARIOS.index(s) for s in names]
        lines = ['| Method / gains | ' + ' | '.join(SCENARIO_NAMES[s] for s in names) + ' |',
                 '| --- |' + ' --- |' * len(names)]
        for label, row in zip(labels, grid):
            lines.append(f'| {label} | ' + ' | '.join(_um(row[j]) for j in columns) + ' |')
        out[name] = '\n'.join(lines)
    out['goals'] = render_goals(goals(record))
    out['verdict'] = render_verdict(verdict(record))
    out['realistic_goal'] = render_realistic_goal(realistic_goal(record))
    out['boundary'] = render_boundary(record['boundary'])
    return out


def _cells(record: dict[str, Any], method: str, gains: str) -> dict[str, dict[str, Any]]:
    return {c['scenario']: c for c in record['matrix']
            if c['method'] == method and c['gains'] == gains}


def goals(record: dict[str, Any]) -> dict[str, Any]:
    """Return the issue's goals for tuned GIST-ILC: the measured values and whether met."""
    gist = _cells(record, 'gist_ilc', matrix.IDEAL)
    if not gist or not _cells(record, 'pid', matrix.IDEAL):
        return {}
    mismatch = {s: gist[s]['worst_maxae'] for s in scenarios.MISMATCH_SCENARIOS}
    worst = max(mismatch, key=mismatch.get)
    drift = max(gist[s]['tv_u_drift'] for s in scenarios.MODEL_SCENARIOS)
    out = {'nominal': gist['nominal']['worst_maxae'], 'mismatch': mismatch[worst],
           'mismatch_scenario': worst, 'tv_u_drift': drift,
           'met': {'nominal': gist['nominal']['worst_maxae'] <= GOALS['nominal_um'] * 1e-6,
                   'mismatch': mismatch[worst] <= GOALS['mismatch_um'] * 1e-6,
                   'tv_u_drift': drift <= GOALS['tv_u_drift']}}
    for key, label in (('pid_tuned', matrix.IDEAL), ('pid_paper', matrix.PAPER)):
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


def verdict(record: dict[str, Any]) -> dict[tuple[str, str], dict[str, Any]]:
    """
    Return, per (method, tuned gains label), its worst realistic case and its tv_u cost.

    ``worst``: the highest worst MaxAE over the realistic scenarios, and where;
    ``tv_u``: per axis, the highest final tv_u over them; ``ideal``: the highest worst MaxAE
    over the ideal-plant scenarios, for contrast.
    """
    out = {}
    for method, label in ((m, g) for g in (matrix.IDEAL, matrix.TUNED) for m in VERDICT_METHODS):
        cells = _cells(record, method, label)
        if not cells:
            continue
        real = {s: cells[s]['worst_maxae'] for s in scenarios.REALISTIC_SCENARIOS}
        where = max(real, key=real.get)
        out[method, label] = {
            'worst': real[where], 'scenario': where,
            'ideal': max(cells[s]['worst_maxae'] for s in scenarios.MODEL_SCENARIOS),
            'tv_u': {a: max(cells[s][f'final_tv_u_{a}'] for s in scenarios.REALISTIC_SCENARIOS)
                     for a in AXES}}
    return out


TUNED_NAMES = {**NAMES, 'gist_ilc': 'GIST-ILC'}
"""Method names where the gains are tuned (``gist_ilc`` is then not the paper's gains)."""
GAIN_NAMES = {matrix.IDEAL: 'tuned on ideal plants', matrix.TUNED: 'tuned on realistic plants'}


def render_verdict(v: dict[tuple[str, str], dict[str, Any]]) -> str:
    """Return the verdict table: each tuned method's worst case, ideal and realistic."""
    lines = ['| Method | Gains | Worst MaxAE, ideal plants (µm) | Worst MaxAE, realistic (µm) '
             '| Where | Final tv_u per axis X1 / X2 / Y, highest over realistic (A) |',
             '| --- | --- | --- | --- | --- | --- |']
    for (method, label), row in v.items():
        tv = ' / '.join(_amps(row['tv_u'][a]) for a in AXES)
        lines.append(f'| {TUNED_NAMES[method]} | {GAIN_NAMES[label]} | {_um(row["ideal"])} | '
                     f'{_um(row["worst"])} | {SCENARIO_NAMES[row["scenario"]]} | {tv} |')
    return '\n'.join(lines)


def realistic_goal(record: dict[str, Any]) -> dict[str, Any]:
    """
    Return the goal on the worst realistic scenario: tuned GIST-ILC against tuned PID.

    The worst scenario is the tuned PID's (its highest worst MaxAE among the realistic
    ones); there GIST-ILC must be ``GOAL_FACTOR`` times lower in worst MaxAE with a tv_u of
    at most ``GOAL_TV_U`` times the PID's on every axis.
    """
    gist, pid = _cells(record, 'gist_ilc', matrix.TUNED), _cells(record, 'pid', matrix.TUNED)
    if not gist or not pid:
        return {}
    there = max(scenarios.REALISTIC_SCENARIOS, key=lambda s: pid[s]['worst_maxae'])
    ratio = pid[there]['worst_maxae'] / gist[there]['worst_maxae']
    tv = {a: gist[there][f'final_tv_u_{a}'] / pid[there][f'final_tv_u_{a}']
          for a in AXES}
    return {'scenario': there, 'pid': pid[there]['worst_maxae'],
            'gist': gist[there]['worst_maxae'], 'ratio': ratio, 'tv_u_ratio': tv,
            'met': {'maxae': ratio >= GOAL_FACTOR,
                    'tv_u': max(tv.values()) <= GOAL_TV_U}}


def render_realistic_goal(g: dict[str, Any]) -> str:
    """Return the table of the realistic goal."""
    if not g:
        return ''
    yes = {True: 'met', False: '**not met**'}
    tv = ' / '.join(f'{g["tv_u_ratio"][a]:.3g}×' for a in AXES)
    return '\n'.join([
        '| Goal: tuned GIST-ILC against tuned PID on the PID\'s worst realistic scenario '
        f'({SCENARIO_NAMES[g["scenario"]]}) | Measured | |', '| --- | --- | --- |',
        f'| worst MaxAE over iterations 4–{MATRIX_TRIALS} at least {GOAL_FACTOR:g}× lower | '
        f'{_um(g["gist"])} µm vs {_um(g["pid"])} µm: {g["ratio"]:.3g}× | '
        f'{yes[g["met"]["maxae"]]} |',
        f'| final tv_u at most {GOAL_TV_U:g}× the PID\'s, per axis X1 / X2 / Y | {tv} | '
        f'{yes[g["met"]["tv_u"]]} |'])


def render_boundary(cells: list[dict[str, Any]]) -> str:
    """Return the boundary table: worst MaxAE (µm) of each tuned method at each step."""
    by = {(c['method'], c['gains'], c['limit'], c['value']): c['worst_maxae'] for c in cells}
    shown = [(m, g) for g in (matrix.IDEAL, matrix.TUNED) for m in BOUNDARY_METHODS
             if any(c['method'] == m and c['gains'] == g for c in cells)]
    lines = ['| Plant limit (nominal plant otherwise) | '
             + ' | '.join(f'{TUNED_NAMES[m]}, {GAIN_NAMES[g]}' for m, g in shown) + ' |',
             '| --- |' + ' --- |' * len(shown)]
    for limit, value, _ in boundary.steps():
        label = (f'delay {value:g} samples' if limit == 'command_delay'
                 else f'mode {value:g} Hz')
        lines.append(f'| {label} | ' + ' | '.join(_um(by.get((m, g, limit, value)))
                                                for m, g in shown) + ' |')
    return '\n'.join(lines)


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
