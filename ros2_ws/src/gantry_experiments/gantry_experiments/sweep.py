"""
``gantry-sweep``: GIST-ILC with fixed gains over perturbed plants (is it model-free?).

Example::

    gantry-sweep --out results/sweep --trials 10 --jobs 2

Every scenario keeps the controller gains (and the learning options) of the base
scenario and changes only the plant: masses (m_e, m_c, m_1, m_2) x0.7 and x1.3, damping
(Gamma_1, Gamma_2, Gamma_e) x0.7 and x1.3, flexure stiffness Kv x0.5 and x2, Coulomb
friction x0.5 and x2, the non-repeating disturbance on (1 N std per sample and axis),
a 1 um encoder, and the paper's literal (unstable) flexure sign. The scenarios run in
``--jobs`` worker processes (concurrent.futures); ``sweep.md``/``sweep.csv`` hold, per
scenario, the final-iteration RMSE and MaxAE, iterations to converge (the rule of
:mod:`gantry_experiments.compare`) and tv_u, and ``sweep.json`` the wall time of the sweep and
the time of each scenario.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, Callable, Sequence

from gantry_sim.plant import PlantParams
from gantry_common.spec import ConfigError
from gantry_experiments.compare import (CONVERGENCE_NOTE, check_new_folder, run_method,
                                        summary_row)
from gantry_experiments.compare_output import write_table
from gantry_experiments.scenario_file import load_scenario
from ilc_manager.scenario import Scenario


def _scale(names: Sequence[str], factor: float) -> Callable[[PlantParams], dict[str, Any]]:
    def change(p: PlantParams) -> dict[str, Any]:
        return {n: getattr(p, n) * factor for n in names}
    return change


MASSES = ('m_e', 'm_c', 'm_1', 'm_2')
DAMPING = ('gamma_1', 'gamma_2', 'gamma_e')

PERTURBATIONS: dict[str, Callable[[PlantParams], dict[str, Any]]] = {
    'nominal': lambda p: {},
    'mass_x0.7': _scale(MASSES, 0.7),
    'mass_x1.3': _scale(MASSES, 1.3),
    'damping_x0.7': _scale(DAMPING, 0.7),
    'damping_x1.3': _scale(DAMPING, 1.3),
    'k_v_x0.5': _scale(('k_v',), 0.5),
    'k_v_x2': _scale(('k_v',), 2.0),
    'friction_x0.5': lambda p: {'coulomb_friction': tuple(0.5 * f for f in p.coulomb_friction)},
    'friction_x2': lambda p: {'coulomb_friction': tuple(2.0 * f for f in p.coulomb_friction)},
    'random_force_1N': lambda p: {'random_force_std': 1.0},
    'encoder_1um': lambda p: {'encoder_resolution': 1e-6},
    'flexure_literal': lambda p: {'flexure_sign': 'literal'},
}
"""Scenario name -> the plant fields it changes (gains untouched)."""


def sweep_scenarios(base: Scenario) -> dict[str, Scenario]:
    """Return every sweep scenario, built from ``base`` with only the plant changed."""
    return {name: dataclasses.replace(base, plant=dataclasses.replace(base.plant,
                                                                      **change(base.plant)))
            for name, change in PERTURBATIONS.items()}


def _run_one(name: str, scenario: Scenario, trials: int, method: str) -> dict[str, Any]:
    result = run_method(method, scenario, trials)
    result['scenario'] = name
    return result


def run_sweep(base: Scenario, trials: int, jobs: int, method: str = 'gist_ilc',
              names: Sequence[str] | None = None) -> tuple[list[dict[str, Any]], float]:
    """Run the sweep in ``jobs`` processes; return the results (in order) and wall time."""
    scenarios = sweep_scenarios(base)
    chosen = list(names) if names is not None else list(scenarios)
    start = time.perf_counter()
    if jobs <= 1:
        results = [_run_one(n, scenarios[n], trials, method) for n in chosen]
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(_run_one, n, scenarios[n], trials, method) for n in chosen]
            results = [f.result() for f in futures]
    return results, time.perf_counter() - start


def sweep_rows(results: Sequence[dict[str, Any]]) -> tuple[list[str], list[list[Any]]]:
    """Return the header and rows of the sweep table."""
    header = ['scenario', 'status', 'trials_run', 'final_rmse', 'final_maxae',
              'iterations_to_converge', 'final_tv_u', 'max_peak_current', 'seconds']
    rows = []
    for r in results:
        s = summary_row(r)
        rows.append([r['scenario'], r['status'], len(r['rows']), s['final_rmse'],
                     s['final_maxae'], s['iterations_to_converge'], s['final_tv_u'],
                     s['max_peak_current'], r['seconds']])
    return header, rows


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='gantry-sweep', description='Robustness sweep of GIST-ILC with fixed gains.')
    parser.add_argument('--out', type=Path, required=True, help='output folder (new or empty)')
    parser.add_argument('--trials', type=int, default=10, help='trials per scenario (10)')
    parser.add_argument('--jobs', type=int, default=2, help='worker processes (default 2)')
    parser.add_argument('--method', default='gist_ilc',
                        help='method of gantry_experiments.compare to sweep (default gist_ilc)')
    parser.add_argument('--config', type=Path, default=None, help='base scenario YAML')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NAME:=VALUE', help='override one base scenario parameter')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status."""
    args = build_parser().parse_args(argv)
    if args.trials < 1 or args.jobs < 1:
        print('gantry-sweep: need --trials >= 1 and --jobs >= 1', file=sys.stderr)
        return 2
    try:
        base = load_scenario(args.config, args.overrides)
        check_new_folder(args.out, 'gantry-sweep')
    except ConfigError as exc:
        print(f'gantry-sweep: {exc}', file=sys.stderr)
        return 2
    results, wall = run_sweep(base, args.trials, args.jobs, args.method)
    args.out.mkdir(parents=True, exist_ok=True)
    header, rows = sweep_rows(results)
    busy = sum(r['seconds'] for r in results)
    note = (f'GIST-ILC ({args.method}), gains fixed, {args.trials} trials per scenario, '
            f'{args.jobs} worker(s): wall {wall:.2f} s, sum of scenario times {busy:.2f} s.\n\n'
            + CONVERGENCE_NOTE)
    write_table(args.out, 'sweep', header, rows, note)
    (args.out / 'sweep.json').write_text(json.dumps({
        'format': 'gist-ilc-sweep/1', 'trials': args.trials, 'jobs': args.jobs,
        'method': args.method, 'wall_seconds': wall, 'scenario_seconds_sum': busy,
        'base_config': base.to_dict(), 'convergence_rule': CONVERGENCE_NOTE,
        'results': results}, indent=1) + '\n')
    for row in rows:
        print(' '.join(f'{h}={v:.3g}' if isinstance(v, float) else f'{h}={v}'
                       for h, v in zip(header, row)))
    print(f'wall {wall:.2f} s with {args.jobs} job(s); sum of scenario times {busy:.2f} s; '
          f'table: {args.out / "sweep.md"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
