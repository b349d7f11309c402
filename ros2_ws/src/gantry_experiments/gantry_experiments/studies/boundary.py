"""
Where learning starts to pay: tuned methods against a growing delay and a falling resonance.

:func:`run_boundary` runs each method, with each of its tuned gain sets (tuned on ideal
plants, tuned on realistic ones), on the nominal plant with one plant limit at a time
stepped through a range: the command delay through
:data:`DELAYS` samples, and a structural mode on every axis through :data:`MODE_FREQUENCIES`
(damping and mass fraction of :mod:`gantry_experiments.studies.scenarios`). Each cell is a
matrix cell (:func:`gantry_experiments.studies.matrix.cell`). :func:`first_win` finds the
first step at which one method beats another by a factor in worst MaxAE.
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


def steps() -> list[tuple[str, float, dict[str, Any]]]:
    """Return (limit, value, plant change) of every step: the delays, then the modes."""
    return ([('command_delay', float(d), {'command_delay': d}) for d in DELAYS]
            + [('mode_frequency', f, mode_change(f)) for f in MODE_FREQUENCIES])


def _run(method: str, label: str, limit: str, value: float, scenario: Scenario,
         trials: int) -> dict[str, Any]:
    cell = run_cell(method, label, f'{limit}={value:g}', scenario, trials)
    cell.pop('rows')
    return {'limit': limit, 'value': value, **cell}


def run_boundary(base: Scenario, methods: Sequence[str],
                 gain_sets: Mapping[str, Mapping[str, GainSet]], trials: int,
                 runner: parallel.Runner | None = None) -> list[dict[str, Any]]:
    """
    Run every method at every step with each gain set of its law; cells in job order.

    ``gain_sets`` maps a gains label (``tuned_ideal``, ``tuned``) to {law: gain set}; a
    method runs only with the sets that hold its law.
    """
    runner = runner or parallel.Runner()
    jobs = []
    for method in methods:
        law = METHOD_LAWS.get(method, (method, None))[0]
        for label, found in gain_sets.items():
            if law not in found:
                continue
            for limit, value, change in steps():
                scenario = found[law].apply(with_plant(base, change), law)
                jobs.append((method, label, limit, value, scenario, trials))
    return runner.map(_run, jobs, 'boundary cells')


def first_win(cells: Sequence[Mapping[str, Any]], limit: str, winner: tuple[str, str],
              loser: tuple[str, str], factor: float) -> float | None:
    """
    Return the first value of ``limit`` (in step order) at which ``winner`` beats ``loser``.

    Both are (method, gains label); "beats" means a worst MaxAE at least ``factor`` times
    lower. None if it never does.
    """
    by = {(c['method'], c['gains'], c['limit'], c['value']): c['worst_maxae'] for c in cells}
    for step_limit, value, _ in steps():
        if step_limit != limit:
            continue
        win, lose = by.get((*winner, limit, value)), by.get((*loser, limit, value))
        if win is not None and lose is not None and win * factor <= lose:
            return value
    return None
