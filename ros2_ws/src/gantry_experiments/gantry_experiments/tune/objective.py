"""
What ``gantry-tune`` optimises: the search spaces, the scenarios, the scores and constraints.

Pure (no Optuna): :func:`objective_value` turns the per-scenario scores of one candidate gain
set into the number the study minimises; :mod:`gantry_experiments.cli.tune` documents it.

**What it judges by.** Each scenario's score (:func:`score_run`) holds the worst MaxAE over
iterations 4..N of the trajectory error e_d = |x - y|/sqrt(2) and of the tracking errors e_x
(the X carriages' mean) and e_y (the Y carriage), and which of them is the highest
(:class:`gantry_experiments.studies.scores.Score`). The objective is the highest of all three
over the scenarios: e_d alone cancels a lag common to both axes, so a candidate that keeps the
axes together but both behind the reference would score well on it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

from gantry_common.spec import ConfigError, to_mapping
from gantry_experiments.studies import parallel
from gantry_experiments.studies.gains import LEARNING_PREFIX, GainSet
from gantry_experiments.studies.methods import run_method
from gantry_experiments.studies.scenarios import (MISMATCH_SCENARIOS, REALISTIC_SCENARIOS,
                                                  draw_limits, draw_plants,
                                                  monte_carlo_scenario, named_scenarios,
                                                  with_plant)
from gantry_experiments.studies.scores import SCORE_KEYS, run_score, tv_u_drift
from ilc_core.scenario import Scenario

PENALTY = 1.0
"""Objective of a candidate that violates a constraint (m; plus the relative violation)."""
DIVERGED = 10.0
"""Objective of a candidate whose run diverged or tripped the plant's envelope (m)."""

DEFAULT_SPACES: dict[str, tuple[tuple[str, float, float, bool], ...]] = {
    'gist': (('lam', 1.0, 200.0, True), ('k1', 0.01, 100.0, True), ('k2', 0.01, 1000.0, True),
             ('kc', 1e-3, 10.0, True), ('q', 0.01, 10.0, True), ('epsilon', 1e-6, 1e-2, True),
             ('learning.memory_filter_cutoff', 1.0, 100.0, True),
             ('learning.gain_decay', 0.3, 1.0, False)),
    'st': (('lam', 1.0, 200.0, True), ('k1', 0.01, 100.0, True), ('k2', 0.01, 1000.0, True)),
    'gst': (('lam', 1.0, 200.0, True), ('k1', 0.01, 100.0, True), ('k2', 0.01, 1000.0, True),
            ('kc', 1e-3, 10.0, True)),
    'pid': (('bandwidth', 5.0, 80.0, True), ('derivative_filter', 2.0, 30.0, True)),
    'pid_ilc': (('bandwidth', 5.0, 80.0, True), ('derivative_filter', 2.0, 30.0, True),
                ('learning_gain', 0.05, 2.0, True), ('q_cutoff', 5.0, 200.0, True)),
    'noilc': (('bandwidth', 5.0, 80.0, True), ('derivative_filter', 2.0, 30.0, True),
              ('input_weight', 1e-6, 1e2, True), ('change_weight', 1e-3, 1e4, True)),
}
"""
The search space of each built-in law: (gain, low, high, log scale). GIST's includes the
memory shaping, as PD-ILC's includes its Q-filter and learning gain; NO-ILC's weights are
searched on a log scale (so its space never reaches r = 0 or q_s = 0 exactly).
"""


@dataclasses.dataclass(frozen=True)
class Settings:
    """What defines a study: the law, its space, the scenarios and the constraints."""

    law: str
    space: tuple[tuple[str, float, float, bool], ...]
    trials: int
    training_draws: int
    training_seed: int
    training_encoder: float
    evaluation_draws: int
    evaluation_seed: int
    max_tv_u: float | None = None
    max_peak: float | None = None
    max_tv_drift: float | None = None
    training_limits: bool = False


def parse_space(texts: Sequence[str]) -> tuple[tuple[str, float, float, bool], ...]:
    """Parse ``NAME:LOW:HIGH[:log]`` ranges."""
    out = []
    for text in texts:
        parts = text.split(':')
        if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3] != 'log'):
            raise ConfigError(f'--space {text!r}: expected NAME:LOW:HIGH or NAME:LOW:HIGH:log')
        try:
            low, high = float(parts[1]), float(parts[2])
        except ValueError:
            raise ConfigError(f'--space {text!r}: LOW and HIGH must be numbers') from None
        log = len(parts) == 4
        if not (math.isfinite(low) and math.isfinite(high) and low < high) or (log and low <= 0):
            raise ConfigError(f'--space {text!r}: need LOW < HIGH (and LOW > 0 with :log)')
        out.append((parts[0], low, high, log))
    return tuple(out)


def draws(count: int, seed: int, settings: Settings) -> list[dict[str, float]]:
    """Return the random plants of a study: with the plant limits when it trains on them."""
    return (draw_limits if settings.training_limits else draw_plants)(count, seed)


def training_scenarios(base: Scenario, settings: Settings) -> dict[str, Scenario]:
    """Return the nominal scenario (with the training encoder, if any) and the draws."""
    found = {'nominal': base}
    if settings.training_encoder > 0.0:
        found['nominal_encoder'] = with_plant(
            base, {'encoder_resolution': settings.training_encoder})
    for i, draw in enumerate(draws(settings.training_draws, settings.training_seed, settings)):
        found[f'train_{i}'] = monte_carlo_scenario(base, draw)
    return found


def evaluation_scenarios(base: Scenario, settings: Settings) -> dict[str, Scenario]:
    """
    Return the held-out scenarios: the matrix's mismatch cases plus the evaluation draws.

    With ``training_limits`` the matrix's realistic scenarios are held out too. A matrix case
    that is also a training scenario (the 1 um encoder, when it is the training encoder) is
    left out: it is not held out.
    """
    fixed = named_scenarios(base)
    training = list(training_scenarios(base, settings).values())
    names = MISMATCH_SCENARIOS + (REALISTIC_SCENARIOS if settings.training_limits else ())
    found = {name: fixed[name] for name in names if fixed[name] not in training}
    for i, draw in enumerate(draws(settings.evaluation_draws, settings.evaluation_seed,
                                   settings)):
        found[f'eval_{i}'] = monte_carlo_scenario(base, draw)
    return found


def start_values(base: Scenario, settings: Settings) -> dict[str, float]:
    """Return the scenario's value of every dimension of the search space."""
    values = {**to_mapping(base.with_law(settings.law).law_gains),
              **{LEARNING_PREFIX + k: v for k, v in to_mapping(base.learning).items()}}
    return {name: values[name] for name, *_ in settings.space}


def score_run(name: str, scenario: Scenario, trials: int) -> dict[str, Any]:
    """
    Run one scenario of a candidate (one Dask job); return its scores.

    The :class:`~gantry_experiments.studies.scores.Score` (worst MaxAE of e_d, e_x, e_y, the
    worst of them and which it is, the final tv_u per axis; inf if the run did not complete
    its trials), the final RMSE, the highest and the final tv_u summed over the axes, the
    tv_u drift and the peak current.
    """
    result = run_method(scenario.law, scenario, trials)
    rows = result['rows']
    complete = result['status'] == 'complete' and len(rows) == trials
    return {
        'scenario': name, 'status': result['status'], **run_score(rows, complete).as_dict(),
        'final_rmse': rows[-1]['rmse'] if complete else math.inf,
        'max_tv_u': max((r['tv_u'] for r in rows), default=math.inf),
        'final_tv_u': rows[-1]['tv_u'] if rows else math.inf,
        'tv_u_drift': tv_u_drift(rows) if complete else math.inf,
        'peak_current': max((r['peak_current'] for r in rows), default=math.inf),
    }


def violation(scores: Sequence[dict[str, Any]], settings: Settings) -> float:
    """Return the summed relative violation of the constraints (0 = feasible)."""
    total = 0.0
    for key, cap in (('max_tv_u', settings.max_tv_u), ('peak_current', settings.max_peak)):
        if cap is not None:
            total += sum(max(0.0, s[key] / cap - 1.0) for s in scores)
    if settings.max_tv_drift is not None:
        total += sum(max(0.0, s['tv_u_drift'] - settings.max_tv_drift) for s in scores)
    return total


def worst_error(scores: Sequence[dict[str, Any]]) -> float:
    """Return the highest worst MaxAE of e_d, e_x and e_y over the scenarios' scores (m)."""
    return max(s[key] for s in scores for key in SCORE_KEYS.values())


def objective_value(scores: Sequence[dict[str, Any]], settings: Settings) -> float:
    """
    Return the objective of a candidate from its per-scenario scores.

    The highest worst MaxAE of e_d, e_x and e_y over the scenarios (m, :func:`worst_error`)
    when the candidate is feasible; :data:`PENALTY` plus the relative violation when it breaks
    a constraint; :data:`DIVERGED` when a run diverged or tripped.
    """
    worst = worst_error(scores)
    if not math.isfinite(worst):
        return DIVERGED
    excess = violation(scores, settings)
    return PENALTY + excess if excess > 0.0 else worst


def evaluate(law: str, gains: GainSet | None, scenarios: dict[str, Scenario],
             trials: int, runner: parallel.Runner) -> list[dict[str, Any]]:
    """Return the scores of ``gains`` (None: the scenario's own) on every scenario."""
    jobs = [(name, s.with_law(law) if gains is None else gains.apply(s, law), trials)
            for name, s in scenarios.items()]
    return runner.map(score_run, jobs, 'scenarios')
