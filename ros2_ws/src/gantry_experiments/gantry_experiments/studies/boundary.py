"""
Where learning starts to pay: tuned methods against a growing delay and a falling resonance.

:func:`run_boundary` runs each method, with each of its tuned gain sets (tuned on ideal
plants, tuned on realistic ones), on the nominal plant with one plant limit at a time
stepped through a range: the command delay through
:data:`DELAYS` samples, and a structural mode on every axis through :data:`MODE_FREQUENCIES`
(damping and mass fraction of :mod:`gantry_experiments.studies.scenarios`). Each cell is a
matrix cell (:func:`gantry_experiments.studies.matrix.cell`: the worst MaxAE of e_d, e_x and
e_y, the final tv_u per axis), :data:`BOUNDARY_TRIALS` trials each. :func:`run_long_row` runs
one step, :data:`LONG_STEP`, for :data:`LONG_TRIALS` trials: long enough to show a slow drift
of each learning law. :func:`first_win` finds the first step at which one method beats another
by a factor in a worst MaxAE.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

from gantry_experiments.studies import parallel
from gantry_experiments.studies.gains import GainSet
from gantry_experiments.studies.matrix import run_cell
from gantry_experiments.studies.methods import METHOD_LAWS
from gantry_experiments.studies.scenarios import mode_change, with_plant
from ilc_core.scenario import Scenario

DELAYS = (0, 1, 2, 3, 4)
"""Samples of command delay the boundary steps through."""
MODE_FREQUENCIES = (1000.0, 500.0, 300.0, 200.0, 100.0, 70.0, 50.0)
"""Hz of the structural mode the boundary steps through, from stiff to soft."""
BOUNDARY_TRIALS = 50
"""Trials per cell of the boundary study."""
LONG_STEP = ('command_delay', 1.0)
"""The step of the long row: (limit, value) of :func:`steps`."""
LONG_TRIALS = 100
"""Trials per cell of the long row."""


def steps() -> list[tuple[str, float, dict[str, Any]]]:
    """Return (limit, value, plant change) of every step: the delays, then the modes."""
    return ([('command_delay', float(d), {'command_delay': d}) for d in DELAYS]
            + [('mode_frequency', f, mode_change(f)) for f in MODE_FREQUENCIES])


def run_step(method: str, label: str, limit: str, value: float, scenario: Scenario,
             trials: int) -> dict[str, Any]:
    """Run one cell of the boundary study (one Dask job): a matrix cell without its rows."""
    cell = run_cell(method, label, f'{limit}={value:g}', scenario, trials)
    cell.pop('rows')
    return {'limit': limit, 'value': value, 'trials': trials, **cell}


def boundary_jobs(base: Scenario, methods: Sequence[str],
                  gain_sets: Mapping[str, Mapping[str, GainSet]], trials: int,
                  chosen: Sequence[tuple[str, float, dict[str, Any]]] | None = None
                  ) -> list[tuple[Any, ...]]:
    """Return the :func:`run_step` jobs of every method, gain set of its law and step."""
    jobs = []
    for method in methods:
        law = METHOD_LAWS.get(method, (method, None))[0]
        for label, found in gain_sets.items():
            if law not in found:
                continue
            for limit, value, change in steps() if chosen is None else chosen:
                scenario = found[law].apply(with_plant(base, change), law)
                jobs.append((method, label, limit, value, scenario, trials))
    return jobs


def run_boundary(base: Scenario, methods: Sequence[str],
                 gain_sets: Mapping[str, Mapping[str, GainSet]],
                 trials: int = BOUNDARY_TRIALS,
                 runner: parallel.Runner | None = None) -> list[dict[str, Any]]:
    """
    Run every method at every step with each gain set of its law; cells in job order.

    ``gain_sets`` maps a gains label (``tuned_ideal``, ``tuned``) to {law: gain set}; a
    method runs only with the sets that hold its law.
    """
    runner = runner or parallel.Runner()
    return runner.map(run_step, boundary_jobs(base, methods, gain_sets, trials),
                      'boundary cells')


def long_row_jobs(base: Scenario, methods: Sequence[str],
                  gain_sets: Mapping[str, Mapping[str, GainSet]],
                  trials: int = LONG_TRIALS, step: tuple[str, float] = LONG_STEP
                  ) -> list[tuple[Any, ...]]:
    """Return the :func:`run_step` jobs of the long row: one step, ``trials`` trials."""
    chosen = [s for s in steps() if s[:2] == step]
    if not chosen:
        raise ValueError(f'the long row: {step[0]}={step[1]:g} is not a step of the boundary')
    return boundary_jobs(base, methods, gain_sets, trials, chosen)


def run_long_row(base: Scenario, methods: Sequence[str],
                 gain_sets: Mapping[str, Mapping[str, GainSet]],
                 trials: int = LONG_TRIALS, step: tuple[str, float] = LONG_STEP,
                 runner: parallel.Runner | None = None) -> list[dict[str, Any]]:
    """Run every method with each gain set of its law at one step (:data:`LONG_STEP`)."""
    runner = runner or parallel.Runner()
    return runner.map(run_step, long_row_jobs(base, methods, gain_sets, trials, step),
                      'long row cells')


def first_win(cells: Sequence[Mapping[str, Any]], limit: str, winner: tuple[str, str],
              loser: tuple[str, str], factor: float, key: str = 'worst_maxae'
              ) -> float | None:
    """
    Return the first value of ``limit`` (in step order) at which ``winner`` beats ``loser``.

    Both are (method, gains label); "beats" means a worst MaxAE (``key``: of e_d by default,
    ``worst_error`` for the worst of e_d, e_x, e_y) at least ``factor`` times lower. None if
    it never does.
    """
    by = {(c['method'], c['gains'], c['limit'], c['value']): c[key] for c in cells}
    for step_limit, value, _ in steps():
        if step_limit != limit:
            continue
        win, lose = by.get((*winner, limit, value)), by.get((*loser, limit, value))
        if win is not None and lose is not None and win * factor <= lose:
            return value
    return None
