"""
The manual's comparison, shaping, sweep and matrix tables, computed from the code.

    .venv/bin/python tools/readme_tables.py                 # print the tables
    .venv/bin/python tools/readme_tables.py --write-record  # and refresh the record
    .venv/bin/python tools/readme_tables.py --check         # recompute, compare with it

Every number of those tables comes from :func:`compute` (the same runs as
``gantry-compare --trials 20``, the shaping study, ``gantry-sweep --trials 10``,
``gantry-compare --matrix --trials 50`` with the packaged tuned gains, the boundary study at
:data:`BOUNDARY_TRIALS` trials and its long row at :data:`LONG_TRIALS`), and :func:`render`
formats it. Every score is the worst MaxAE of e_d, of e_x and of e_y
(:mod:`gantry_experiments.studies.scores`), with tv_u per axis. ``PAGES`` names the page of
the manual that shows each table. ``tests/test_readme_tables.py`` runs :func:`compute` again
on a sample of the cells (``stride``), checks the numbers against the record
``tests/records/readme_tables.json`` and checks that each page holds its rendered tables, so
neither the code nor the manual can drift from the other; ``--check`` recomputes every cell
and compares it with the record.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path
from typing import Any

from gantry_experiments.studies import (boundary, gains, matrix, methods, parallel, scenarios,
                                        scores)
from gantry_experiments.studies.sweep import run_sweep
from ilc_core.scenario_file import load_scenario
from readme_verdict import (BOUNDARY_METHODS, NAMES, SCENARIO_NAMES, TRIPLE, goals, per_axis,
                            realistic_goal, render_boundary, render_goals, render_realistic_goal,
                            render_verdict, triple, verdict)

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / 'tests' / 'records' / 'readme_tables.json'
COMPARE_TRIALS, SWEEP_TRIALS = 20, 10
MATRIX_TRIALS, BOUNDARY_TRIALS = matrix.MATRIX_TRIALS, boundary.BOUNDARY_TRIALS
LONG_TRIALS = boundary.LONG_TRIALS
"""Trials per cell: the verdict's statements on learning stand on at least 50 trials and
the long row of the boundary study on 100."""
PAGES = {'compare': 'docs/tuning.md', 'shaping': 'docs/tuning.md', 'sweep': 'docs/tuning.md',
         'matrix': 'docs/tuning.md', 'matrix_realistic': 'docs/tuning.md',
         'goals': 'docs/tuning.md', 'verdict': 'docs/tuning.md',
         'realistic_goal': 'docs/tuning.md', 'boundary': 'docs/tuning.md'}
"""The page of the manual (relative to the repository) that shows each table of :func:`render`."""


def _slim(cell: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in cell.items() if k != 'rows'}


def compute(runner: parallel.Runner | None = None, stride: int = 1) -> dict[str, Any]:
    """
    Run everything the tables show; return JSON-ready numbers.

    With ``stride`` k > 1 only every k-th cell of the matrix, of the boundary study and of its
    long row runs (in job order, from the first): a sample to check against the record.
    """
    runner = runner or parallel.Runner()
    base = load_scenario()
    compare = [methods.summary_row(r) for r in methods.run_all(base, COMPARE_TRIALS,
                                                               runner=runner)]
    shaping = {}
    for method in ('gist_ilc', 'gist_ilc_q'):
        rows = methods.run_method(method, base, COMPARE_TRIALS)['rows']
        later = [r for r in rows if r['iteration'] >= scores.FIRST_SCORED]
        shaping[method] = {**scores.run_score(rows).as_dict(),
                           'tv_u_4': later[0]['tv_u'], 'tv_u_last': rows[-1]['tv_u'],
                           'tv_u_max': max(r['tv_u'] for r in later),
                           'final_rmse': rows[-1]['rmse']}
    sweep, _ = run_sweep(base, SWEEP_TRIALS, runner)
    sweep_rows = [{'scenario': r['scenario'], **methods.summary_row(r)} for r in sweep]
    tuned = gains.tuned_gains(gains.packaged_tuned_folder(), base)
    ideal = gains.tuned_gains(gains.packaged_ideal_folder(), base)
    sets = {matrix.IDEAL: ideal, matrix.TUNED: tuned}
    jobs = matrix.matrix_jobs(base, list(methods.METHODS), tuned, MATRIX_TRIALS, ideal)
    cells = runner.map(matrix.run_cell, jobs[::stride], 'cells')
    edge = runner.map(boundary.run_step, boundary.boundary_jobs(
        base, BOUNDARY_METHODS, sets, BOUNDARY_TRIALS)[::stride], 'boundary cells')
    long_row = runner.map(boundary.run_step, boundary.long_row_jobs(
        base, BOUNDARY_METHODS, sets, LONG_TRIALS)[::stride], 'long row cells')
    return {'format': 'readme-tables/3', 'stride': stride,
            'trials': {'compare': COMPARE_TRIALS, 'sweep': SWEEP_TRIALS,
                       'matrix': MATRIX_TRIALS, 'boundary': BOUNDARY_TRIALS,
                       'long_row': LONG_TRIALS},
            'compare': compare, 'shaping': shaping,
            'sweep': sweep_rows, 'matrix': [_slim(c) for c in cells], 'boundary': edge,
            'long_row': long_row, 'tuned': sorted(tuned), 'tuned_ideal': sorted(ideal)}


def _sci(value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return '—'
    return f'{value:.2e}'.replace('e-0', 'e-').replace('e+0', 'e')


def _converges(value: int | None, best: float | None = None) -> str:
    if value is None:
        return f'never (best {_sci(best)})' if best is not None else '—'
    return str(value)


def render(record: dict[str, Any]) -> dict[str, str]:
    """Return each table of the manual as Markdown, by name (the keys of ``PAGES``)."""
    out = {}
    trials = record['trials']
    lines = ['| Method | Converges at | Final RMSE (m) | Final MaxAE (m) | '
             f'Worst MaxAE {TRIPLE}, iterations 4–{trials["compare"]} (µm) | '
             'Final tv_u per axis X1 / X2 / Y (A) | Peak current (A) |',
             '| --- | --- | --- | --- | --- | --- | --- |']
    for s in record['compare']:
        lines.append(f'| {NAMES[s["method"]]} | '
                     f'{_converges(s["iterations_to_converge"], s["best_rmse"])} | '
                     f'{_sci(s["final_rmse"])} | {_sci(s["final_maxae"])} | {triple(s)} | '
                     f'{per_axis(s)} | {s["max_peak_current"]:.2f} |')
    out['compare'] = '\n'.join(lines)
    paper, shaped = record['shaping']['gist_ilc'], record['shaping']['gist_ilc_q']
    last = trials['compare']
    out['shaping'] = '\n'.join([
        f'| Over {last} iterations | Paper\'s law | Memory shaping |',
        '| --- | --- | --- |',
        *(f'| highest MaxAE of {e}, iterations 4–{last} | {_sci(paper[k])} m | '
          f'{_sci(shaped[k])} m |' for e, k in scores.SCORE_KEYS.items()),
        f'| tv_u summed over the 3 axes, iteration 4 → {last} (highest) | '
        f'{paper["tv_u_4"]:.0f} → {paper["tv_u_last"]:.0f} A ({paper["tv_u_max"]:.0f}) | '
        f'{shaped["tv_u_4"]:.0f} → {shaped["tv_u_last"]:.0f} A ({shaped["tv_u_max"]:.0f}) |',
        f'| tv_u per axis X1 / X2 / Y at iteration {last} | {per_axis(paper)} A | '
        f'{per_axis(shaped)} A |',
        f'| RMSE at iteration {last} | {_sci(paper["final_rmse"])} m | '
        f'{_sci(shaped["final_rmse"])} m |'])
    lines = ['| Scenario | Final RMSE (m) | Final MaxAE (m) | '
             f'Worst MaxAE {TRIPLE}, iterations 4–{trials["sweep"]} (µm) | Converges at | '
             'Final tv_u per axis X1 / X2 / Y (A) |', '| --- | --- | --- | --- | --- | --- |']
    for s in record['sweep']:
        if s['status'] != 'complete':
            status = re.sub(r'(\d+\.\d{3})\d+', r'\1', s['status'])  # 3 decimals suffice
            lines.append(f'| {SCENARIO_NAMES[s["scenario"]]} | {status} | | | | |')
            continue
        lines.append(f'| {SCENARIO_NAMES[s["scenario"]]} | {_sci(s["final_rmse"])} | '
                     f'{_sci(s["final_maxae"])} | {triple(s)} | '
                     f'{_converges(s["iterations_to_converge"])} | {per_axis(s)} |')
    out['sweep'] = '\n'.join(lines)
    for name, names in (('matrix', scenarios.MODEL_SCENARIOS),
                        ('matrix_realistic', scenarios.REALISTIC_SCENARIOS)):
        lines = ['| Method / gains | ' + ' | '.join(SCENARIO_NAMES[s] for s in names) + ' |',
                 '| --- |' + ' --- |' * len(names)]
        by = {(f'{c["method"]} / {c["gains"]}', c['scenario']): c for c in record['matrix']}
        for label in dict.fromkeys(f'{c["method"]} / {c["gains"]}' for c in record['matrix']):
            lines.append(f'| {label} | ' + ' | '.join(triple(by.get((label, s)))
                                                      for s in names) + ' |')
        out[name] = '\n'.join(lines)
    out['goals'] = render_goals(goals(record), trials['matrix'])
    out['verdict'] = render_verdict(verdict(record))
    out['realistic_goal'] = render_realistic_goal(realistic_goal(record), trials['matrix'])
    out['boundary'] = render_boundary(record['boundary'], record['long_row'])
    return out


def _key(cell: dict[str, Any]) -> tuple[Any, ...]:
    """Return what names a matrix or boundary cell: method, gains, scenario (and trials)."""
    return (cell['method'], cell['gains'], cell['scenario'], cell.get('trials'))


def sampled_cells(record: dict[str, Any], sample: dict[str, Any], part: str
                  ) -> list[tuple[dict[str, Any], dict[str, Any]]]:
    """Return (recorded, recomputed) of every cell of ``part`` that ``sample`` holds."""
    recorded = {_key(c): c for c in record[part]}
    missing = [_key(c) for c in sample[part] if _key(c) not in recorded]
    if missing:
        raise KeyError(f'{part}: the record has no cell {missing[0]}')
    return [(recorded[_key(c)], c) for c in sample[part]]


SAMPLED = ('matrix', 'boundary', 'long_row')
"""The parts of a record of which a ``stride`` sample holds only some cells."""
RELATIVE = 1e-6
"""How close a recomputed number must be to the recorded one (another libm)."""


def differences(a: Any, b: Any, where: str = 'record') -> list[str]:
    """Return where two JSON values differ: floats beyond RELATIVE, anything else at all."""
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return [f'{where}: keys {sorted(a)} != {sorted(b)}']
        return [d for k in a for d in differences(a[k], b[k], f'{where}.{k}')]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f'{where}: {len(a)} != {len(b)} items']
        return [d for i, (x, y) in enumerate(zip(a, b))
                for d in differences(x, y, f'{where}[{i}]')]
    if isinstance(a, float) and isinstance(b, float):
        if math.isfinite(a) and math.isfinite(b):
            return [] if abs(a - b) <= RELATIVE * abs(b) else [f'{where}: {a!r} != {b!r}']
        return [] if (math.isnan(a) and math.isnan(b)) or a == b else [f'{where}: {a} != {b}']
    return [] if a == b else [f'{where}: {a!r} != {b!r}']


def check(sample: dict[str, Any], record: dict[str, Any]) -> list[str]:
    """Return where a (sampled) recomputation differs from the record."""
    found = differences({k: v for k, v in sample.items() if k not in (*SAMPLED, 'stride')},
                        {k: v for k, v in record.items() if k not in (*SAMPLED, 'stride')})
    for part in SAMPLED:
        for recorded, again in sampled_cells(record, sample, part):
            found += differences(again, recorded, f'{part}[{_key(again)}]')
    return found


def main(argv: list[str] | None = None) -> int:
    """Print the tables; --write-record stores the numbers, --check compares with them."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument('--write-record', action='store_true')
    mode.add_argument('--check', action='store_true',
                      help='recompute and compare with the record (exit 1 where it differs)')
    parser.add_argument('--stride', type=int, default=1, metavar='K',
                        help='with --check: only every K-th cell of the matrix, the boundary '
                        'study and its long row (1: all)')
    parser.add_argument('--jobs', type=int, default=parallel.default_jobs())
    args = parser.parse_args(argv)
    if args.stride < 1 or (args.stride > 1 and not args.check):
        parser.error('--stride K needs K >= 1, and K > 1 only with --check')
    with parallel.connect(parallel.Plan(jobs=args.jobs, quiet=True)) as runner:
        record = compute(runner, args.stride)
    if args.check:
        found = check(record, json.loads(RECORD.read_text()))
        print('\n'.join(found) or f'{RECORD}: every recomputed number is the recorded one')
        return 1 if found else 0
    if args.write_record:
        RECORD.parent.mkdir(parents=True, exist_ok=True)
        RECORD.write_text(json.dumps(record, indent=1) + '\n')
    for name, text in render(record).items():
        print(f'<!-- {name} -->\n{text}\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
