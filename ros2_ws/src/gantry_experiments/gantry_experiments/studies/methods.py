"""
The methods of the comparisons: which law (and shaping) each runs, one run, its summary.

:func:`run_method` runs one method through :func:`ilc_core.offline.run_offline`
and returns its per-iteration rows; :func:`summary_row` condenses them with the
convergence rule of :func:`iterations_to_converge`. ``gantry-compare``, ``gantry-sweep``, the
Monte Carlo, the comparison matrix and ``gantry-tune`` all run methods through here. The
methods and the rule are documented in :mod:`gantry_experiments.studies.compare`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Sequence

import numpy as np

from gantry_common.interface import AXES
from gantry_experiments.studies import parallel
from gantry_experiments.studies.scores import run_score
from ilc_core.offline import TrialAborted, run_offline
from gist_controller.laws import BUILT_IN_LAWS, law_names
from ilc_core.learning import LearningOptions
from ilc_core.memory import InvalidMemory, LearningMemory
from ilc_core.scenario import Scenario
from ilc_core.trial import TrialRecord

CONVERGENCE_FACTOR = 2.0
"""The convergence band: RMSE within this factor of the run's best RMSE."""
HOLD_ITERATIONS = 3
"""The band must hold for at least this many iterations (fewer only in shorter runs)."""
SHAPED_LEARNING = LearningOptions(memory_filter_cutoff=10.0, gain_decay=0.7, start_trial=3)
"""The memory shaping of ``gist_ilc_q`` (chosen in the study of ``learning``)."""

METHOD_LAWS: dict[str, tuple[str, LearningOptions | None]] = {
    'pid': ('pid', None), 'st': ('st', None), 'gst': ('gst', None),
    'pid_ilc': ('pid_ilc', None), 'gist_ilc': ('gist', None),
    'gist_ilc_q': ('gist', SHAPED_LEARNING), 'noilc': ('noilc', None),
}
"""Method -> (the law it runs, the learning options it imposes; None = the scenario's)."""
METHODS = tuple(METHOD_LAWS)


def known_methods() -> tuple[str, ...]:
    """Return the methods: the built-in ones, then every plugin law by its name."""
    return METHODS + tuple(n for n in law_names() if n not in BUILT_IN_LAWS)


def method_scenario(method: str, scenario: Scenario) -> Scenario:
    """Return ``scenario`` running ``method``'s law (its gains from the scenario's block)."""
    law, learning = METHOD_LAWS.get(method, (method, None))
    if method not in METHOD_LAWS and method not in law_names():
        raise ValueError(f'unknown method {method!r}; one of {", ".join(known_methods())}')
    out = scenario.with_law(law)
    return out if learning is None else dataclasses.replace(out, learning=learning)


def iteration_row(record: TrialRecord) -> dict[str, float]:
    """Return the per-iteration numbers of the comparison for one trial."""
    m = record.metrics()
    u = record.diagnostic('u')
    return {
        'iteration': record.trial, 'rmse': m['rmse'], 'maxae': m['maxae'],
        'rmse_ex': m['rmse_ex'], 'rmse_ey': m['rmse_ey'],
        'maxae_ex': m['maxae_ex'], 'maxae_ey': m['maxae_ey'],
        'tv_u': m['tv_u_x1'] + m['tv_u_x2'] + m['tv_u_y'],
        **{f'tv_u_{a}': m[f'tv_u_{a}'] for a in AXES},
        'peak_current': float(np.max(np.abs(u))),
    }


def run_method(method: str, scenario: Scenario, trials: int) -> dict[str, Any]:
    """
    Run one method for ``trials`` trials; return its rows, wall time and status.

    A run that diverges (non-finite state or memory, or a trial tripped by the plant's
    safety envelope) stops there with status ``diverged: ...`` and keeps the rows of the
    trials it finished.
    """
    setup_scenario = method_scenario(method, scenario)
    rows: list[dict[str, float]] = []
    status = 'complete'

    def on_trial(record: TrialRecord, memory: LearningMemory) -> None:
        rows.append(iteration_row(record))

    start = time.perf_counter()
    try:
        with np.errstate(all='ignore'):
            run_offline(setup_scenario, trials, on_trial)
    except (TrialAborted, InvalidMemory, OverflowError, ValueError, ZeroDivisionError) as exc:
        status = f'diverged: {exc}'.splitlines()[0][:200]
    if rows and not all(math.isfinite(r['rmse']) for r in rows):
        status = 'diverged: non-finite error'
    return {'method': method, 'rows': rows, 'status': status,
            'seconds': time.perf_counter() - start}


def iterations_to_converge(rmse: Sequence[float],
                           factor: float = CONVERGENCE_FACTOR) -> int | None:
    """
    Return i* (from 1): the first iteration after which RMSE stays <= factor * best.

    None when the last iteration is outside the band (or any value is not finite).
    """
    values = list(rmse)
    if not values or not all(math.isfinite(v) for v in values):
        return None
    bound = factor * min(values)
    converged = None
    for i in range(len(values), 0, -1):
        if values[i - 1] <= bound:
            converged = i
        else:
            break
    hold = min(HOLD_ITERATIONS, len(values))
    if converged is None or converged > len(values) - hold + 1:
        return None
    return converged


def summary_row(result: dict[str, Any]) -> dict[str, Any]:
    """Return the one-line summary of a method's run, with its :class:`~.scores.Score`."""
    rows = result['rows']
    rmse = [r['rmse'] for r in rows]
    last = rows[-1] if rows else {}
    nan = float('nan')
    return {
        'method': result['method'], 'status': result['status'],
        'iterations_to_converge': iterations_to_converge(rmse),
        'best_rmse': min(rmse) if rmse else nan,
        'final_rmse': last.get('rmse', nan), 'final_maxae': last.get('maxae', nan),
        'final_tv_u': last.get('tv_u', nan),
        'max_peak_current': max((r['peak_current'] for r in rows), default=nan),
        **run_score(rows, result['status'] == 'complete').as_dict(),
    }


def run_all(scenario: Scenario, trials: int, methods: Sequence[str] = METHODS,
            runner: parallel.Runner | None = None) -> list[dict[str, Any]]:
    """Run every method on ``runner`` (default: serially); results in ``methods`` order."""
    runner = runner or parallel.Runner()
    return runner.map(run_method, [(m, scenario, trials) for m in methods], 'methods')


CONVERGENCE_NOTE = (
    f'Convergence rule: iterations to converge = the first iteration i* after which every '
    f'later RMSE stays within a factor {CONVERGENCE_FACTOR:g} of the best RMSE of the run '
    f'(RMSE_j <= {CONVERGENCE_FACTOR:g} min RMSE for all j >= i*), held for at least '
    f'{HOLD_ITERATIONS} iterations (fewer only in shorter runs); empty = the RMSE has left '
    'that band again by the last iterations (not converged). Methods without learning repeat '
    'one trial and so converge at 1, at their own level.')
