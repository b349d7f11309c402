"""
The robustness sweep of ``gantry-sweep``: GIST-ILC with fixed gains over perturbed plants.

Every scenario keeps the controller gains (and the learning options) of the base
scenario and changes only the plant: masses (m_e, m_c, m_1, m_2) x0.7 and x1.3, damping
(Gamma_1, Gamma_2, Gamma_e) x0.7 and x1.3, flexure stiffness Kv x0.5 and x2, Coulomb
friction x0.5 and x2, the non-repeating disturbance on (1 N std per sample and axis),
a 1 um encoder, and the paper's literal (unstable) flexure sign. ``sweep.md``/``sweep.csv``
hold, per scenario, the final-iteration RMSE and MaxAE, the worst MaxAE of e_d, e_x and e_y
and the final tv_u of each axis (:mod:`gantry_experiments.studies.scores`), iterations to
converge (the rule of :mod:`gantry_experiments.studies.compare`) and the summed tv_u, and
``sweep.json`` the wall time of the sweep and the time of each scenario. With
``--monte-carlo N`` it runs N random plants instead
(:mod:`gantry_experiments.studies.montecarlo`). The scenarios
(:mod:`gantry_experiments.studies.scenarios`) run as batched Dask tasks
(:mod:`gantry_experiments.studies.parallel`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, Sequence

from gantry_common.interface import AXES
from gantry_experiments.studies import montecarlo, parallel
from gantry_experiments.studies.methods import CONVERGENCE_NOTE, run_method, summary_row
from gantry_experiments.studies.outputs import TV_U_SUM_NOTE, column, write_table
from gantry_experiments.studies.scores import SCORE_KEYS, SCORE_NOTE
from gantry_experiments.studies.scenarios import (FORCE_STD_MAX, LOG_RANGE, LOG_UNIFORM, SPREAD,
                                                  UNIFORM, draw_plants, monte_carlo_scenario,
                                                  sweep_scenarios)
from ilc_core.scenario import Scenario


def _run_one(name: str, scenario: Scenario, trials: int, method: str) -> dict[str, Any]:
    result = run_method(method, scenario, trials)
    result['scenario'] = name
    return result


def run_sweep(base: Scenario, trials: int, runner: parallel.Runner | None = None,
              method: str = 'gist_ilc', names: Sequence[str] | None = None
              ) -> tuple[list[dict[str, Any]], float]:
    """Run the sweep on ``runner`` (default: serially); return the results and wall time."""
    runner = runner or parallel.Runner()
    scenarios = sweep_scenarios(base)
    chosen = list(names) if names is not None else list(scenarios)
    start = time.perf_counter()
    results = runner.map(_run_one, [(n, scenarios[n], trials, method) for n in chosen],
                         'scenarios')
    return results, time.perf_counter() - start


def run_monte_carlo(base: Scenario, count: int, seed: int, trials: int,
                    runner: parallel.Runner | None = None, method: str = 'gist_ilc'
                    ) -> tuple[list[dict[str, Any]], float]:
    """Draw ``count`` plants from ``seed``, run each; return them (with ``draw``), wall time."""
    runner = runner or parallel.Runner()
    draws = draw_plants(count, seed)
    jobs = [(i, monte_carlo_scenario(base, d), trials, method) for i, d in enumerate(draws)]
    start = time.perf_counter()
    plants = runner.map(montecarlo.run_plant, jobs, 'plants')
    for plant, draw in zip(plants, draws):
        plant['draw'] = draw
    return plants, time.perf_counter() - start


def sweep_rows(results: Sequence[dict[str, Any]]) -> tuple[list[str], list[list[Any]]]:
    """Return the header and rows of the sweep table."""
    scored = (*SCORE_KEYS.values(), *(f'final_tv_u_{a}' for a in AXES))
    header = ['scenario', 'status', 'trials_run', 'final_rmse', 'final_maxae', *scored,
              'iterations_to_converge', 'final_tv_u', 'max_peak_current', 'seconds']
    rows = []
    for r in results:
        s = summary_row(r)
        rows.append([r['scenario'], r['status'], len(r['rows']), s['final_rmse'],
                     s['final_maxae'], *(s[k] for k in scored), s['iterations_to_converge'],
                     s['final_tv_u'], s['max_peak_current'], r['seconds']])
    return header, rows


def print_rows(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    """Print each row as ``name=value`` pairs."""
    for row in rows:
        print(' '.join(f'{column(h)}={v:.3g}' if isinstance(v, float) else f'{column(h)}={v}'
                       for h, v in zip(header, row)))


def write_monte_carlo(out: Path, base: Scenario, trials: int, method: str, seed: int,
                      plants: list[dict[str, Any]], wall: float, where: str, batch: int,
                      started: float, figures: bool = True) -> None:
    """Write and print the Monte Carlo outputs."""
    summary = montecarlo.summarize(plants)
    total = time.perf_counter() - started
    montecarlo.write_outputs(out, {
        'format': 'gist-ilc-montecarlo/1', 'seed': seed, 'trials': trials,
        'method': method, 'runner': where, 'batch_size': batch,
        'wall_seconds': wall, 'total_seconds': total,
        'plant_seconds_sum': sum(p['seconds'] for p in plants),
        'ranges': {'uniform': list(UNIFORM), 'spread': SPREAD,
                   'log_uniform': list(LOG_UNIFORM),
                   'log_range': list(LOG_RANGE),
                   'random_force_std_max': FORCE_STD_MAX},
        'base_config': base.to_dict(), 'convergence_rule': CONVERGENCE_NOTE,
        'summary': summary, 'plants': plants}, figures)
    stats = summary['percentiles']
    print_rows(['statistic', *montecarlo.METRICS],
               [[s, *[stats[m][s] for m in montecarlo.METRICS]]
                for s in montecarlo.STATISTICS])
    print(f'{summary["plants"]} plants: {summary["complete"]} complete '
          f'({summary["never_converged"]} never converged), {summary["diverged"]} diverged; '
          f'runs {wall:.2f} s, total {total:.2f} s on {where}; '
          f'table: {out / "montecarlo.md"}')


def write_sweep(out: Path, base: Scenario, trials: int, method: str, jobs: int,
                results: list[dict[str, Any]], wall: float, where: str, started: float) -> None:
    """Write and print the sweep table and sweep.json."""
    header, rows = sweep_rows(results)
    busy = sum(r['seconds'] for r in results)
    note = (f'GIST-ILC ({method}), gains fixed, {trials} trials per scenario, '
            f'{where}: wall {wall:.2f} s, sum of scenario times {busy:.2f} s.\n\n'
            + CONVERGENCE_NOTE + '\n\n' + SCORE_NOTE + '.\n\n' + TV_U_SUM_NOTE)
    write_table(out, 'sweep', header, rows, note)
    (out / 'sweep.json').write_text(json.dumps({
        'format': 'gist-ilc-sweep/1', 'trials': trials, 'jobs': jobs,
        'runner': where, 'method': method, 'wall_seconds': wall,
        'total_seconds': time.perf_counter() - started, 'scenario_seconds_sum': busy,
        'base_config': base.to_dict(), 'convergence_rule': CONVERGENCE_NOTE,
        'results': results}, indent=1) + '\n')
    print_rows(header, rows)
    print(f'wall {wall:.2f} s on {where}; sum of scenario times {busy:.2f} s; '
          f'table: {out / "sweep.md"}')
