"""
The goals, the verdict and the boundary tables of the manual, from a readme_tables record.

Each is judged by the worst MaxAE of the trajectory error e_d and of the tracking errors e_x
and e_y (:mod:`gantry_experiments.studies.scores`): the verdict by the worst of the three
(``worst_error``) and names which one it is; :mod:`readme_tables` computes the record and
renders the other tables.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

from gantry_common.interface import AXES
from gantry_experiments.studies import boundary, matrix, scenarios
from gantry_experiments.studies.scores import SCORE_KEYS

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
TUNED_NAMES = {**NAMES, 'gist_ilc': 'GIST-ILC'}
"""Method names where the gains are tuned (``gist_ilc`` is then not the paper's gains)."""
GAIN_NAMES = {matrix.IDEAL: 'tuned on ideal plants', matrix.TUNED: 'tuned on realistic plants'}
BOUNDARY_METHODS = ('pid', 'pid_ilc', 'noilc', 'gist_ilc')
"""The tuned methods of the boundary table: the PID, the two model-based ILCs, GIST-ILC."""
VERDICT_METHODS = ('pid', 'st', 'gst', 'pid_ilc', 'noilc', 'gist_ilc')
"""The tuned methods of the verdict tables (every law, with its own tuned gain file)."""
GOAL_FACTOR, GOAL_TV_U = 2.0, 10.0
"""Tuned GIST-ILC against tuned PID on the worst realistic scenario: MaxAE, tv_u factors."""
GOALS = {'nominal_um': 1.0, 'mismatch_um': 3.0, 'tv_u_drift': 0.10}
ERRORS = tuple(SCORE_KEYS)
"""The judged errors: e_d, e_x, e_y."""
TRIPLE = 'e_d / e_x / e_y'
YES = {True: 'met', False: '**not met**'}


def um(value: float | None) -> str:
    """Return a length in µm, 3 significant digits; ``div.`` for a run that diverged."""
    if value is None or not math.isfinite(value):
        return 'div.'
    return f'{value * 1e6:.3g}'


def amps(value: float) -> str:
    """Return a tv_u in A: whole amperes from 100 A on, 2 significant digits below."""
    return f'{value:.0f}' if value >= 100 else f'{value:.2g}'


def triple(values: Mapping[str, Any] | None) -> str:
    """Return the worst MaxAE of e_d / e_x / e_y in µm (one ``div.`` when all diverged)."""
    if values is None:
        return 'div.'
    shown = [um(values[SCORE_KEYS[e]]) for e in ERRORS]
    return 'div.' if set(shown) == {'div.'} else ' / '.join(shown)


def per_axis(values: Mapping[str, float], prefix: str = 'final_tv_u_') -> str:
    """Return the tv_u of X1 / X2 / Y in A."""
    return ' / '.join(amps(values[f'{prefix}{a}']) for a in AXES)


def cells_of(record: dict[str, Any], method: str, gains: str) -> dict[str, dict[str, Any]]:
    """Return {scenario: matrix cell} of one method with one gain set."""
    return {c['scenario']: c for c in record['matrix']
            if c['method'] == method and c['gains'] == gains}


def goals(record: dict[str, Any]) -> dict[str, Any]:
    """
    Return the ideal-plant goals for tuned GIST-ILC: the measured values and whether met.

    The goals are set on e_d; the measured e_x and e_y are given beside them.
    """
    gist = cells_of(record, 'gist_ilc', matrix.IDEAL)
    if not gist or not cells_of(record, 'pid', matrix.IDEAL):
        return {}
    mismatch = {s: gist[s]['worst_maxae'] for s in scenarios.MISMATCH_SCENARIOS}
    worst = max(mismatch, key=mismatch.get)
    drift = max(gist[s]['tv_u_drift'] for s in scenarios.MODEL_SCENARIOS)
    out = {'nominal': gist['nominal']['worst_maxae'], 'mismatch': mismatch[worst],
           'nominal_cell': gist['nominal'], 'mismatch_cell': gist[worst],
           'mismatch_scenario': worst, 'tv_u_drift': drift,
           'met': {'nominal': gist['nominal']['worst_maxae'] <= GOALS['nominal_um'] * 1e-6,
                   'mismatch': mismatch[worst] <= GOALS['mismatch_um'] * 1e-6,
                   'tv_u_drift': drift <= GOALS['tv_u_drift']}}
    for key, label in (('pid_tuned', matrix.IDEAL), ('pid_paper', matrix.PAPER)):
        pid = cells_of(record, 'pid', label)
        there = max(scenarios.MISMATCH_SCENARIOS, key=lambda s: pid[s]['worst_maxae'])
        out[key] = {'scenario': there, 'pid': pid[there]['worst_maxae'],
                    'gist': gist[there]['worst_maxae'], 'pid_cell': pid[there],
                    'gist_cell': gist[there]}
        out['met'][key] = gist[there]['worst_maxae'] < pid[there]['worst_maxae']
    return out


def render_goals(g: dict[str, Any], trials: int) -> str:
    """Return the goals table (the goals on e_d; e_d / e_x / e_y measured)."""
    if not g:
        return ''
    return '\n'.join([
        f'| Goal (tuned GIST-ILC, one gain set), on e_d | Measured, {TRIPLE} (µm) | |',
        '| --- | --- | --- |',
        f'| worst MaxAE over iterations 4–{trials}, nominal, ≤ 1 µm | '
        f'{triple(g["nominal_cell"])} | {YES[g["met"]["nominal"]]} |',
        f'| worst MaxAE on every mismatch scenario ≤ 3 µm | {triple(g["mismatch_cell"])} '
        f'({SCENARIO_NAMES[g["mismatch_scenario"]]}) | {YES[g["met"]["mismatch"]]} |',
        f'| tv_u within 10 % of iteration 4\'s (every scenario) | '
        f'+{100 * g["tv_u_drift"]:.1f} % at most | {YES[g["met"]["tv_u_drift"]]} |',
        *(f'| beats the {what} on that PID\'s worst mismatch scenario '
          f'({SCENARIO_NAMES[g[key]["scenario"]]}) | {triple(g[key]["gist_cell"])} vs '
          f'{triple(g[key]["pid_cell"])} | {YES[g["met"][key]]} |'
          for key, what in (('pid_paper', 'PID designed on the nominal model (30 Hz)'),
                            ('pid_tuned', 'PID tuned like it (gantry-tune, same budget)')))])


def verdict(record: dict[str, Any]) -> dict[tuple[str, str], dict[str, Any]]:
    """
    Return, per (method, tuned gains label), its worst realistic case and its tv_u cost.

    ``errors``: per error (e_d, e_x, e_y), the highest worst MaxAE over the realistic
    scenarios; ``worst``: the highest ``worst_error`` (the worst of the three) over them, with
    ``scenario`` (where) and ``judged_by`` (which error it is); ``ideal``: per error, the
    highest over the ideal-plant scenarios; ``tv_u``: per axis, the highest final tv_u over
    the realistic scenarios.
    """
    out = {}
    for method, label in ((m, g) for g in (matrix.IDEAL, matrix.TUNED) for m in VERDICT_METHODS):
        cells = cells_of(record, method, label)
        if not cells:
            continue
        real = scenarios.REALISTIC_SCENARIOS
        where = max(real, key=lambda s: cells[s]['worst_error'])
        out[method, label] = {
            'worst': cells[where]['worst_error'], 'scenario': where,
            'judged_by': cells[where]['judged_by'],
            'errors': {k: max(cells[s][k] for s in real) for k in SCORE_KEYS.values()},
            'ideal': {k: max(cells[s][k] for s in scenarios.MODEL_SCENARIOS)
                      for k in SCORE_KEYS.values()},
            'tv_u': {a: max(cells[s][f'final_tv_u_{a}'] for s in real) for a in AXES}}
    return out


def render_verdict(v: dict[tuple[str, str], dict[str, Any]]) -> str:
    """Return the verdict table: each tuned method's worst case, ideal and realistic."""
    lines = [f'| Method | Gains | Worst MaxAE {TRIPLE}, ideal plants (µm) | '
             f'Worst MaxAE {TRIPLE}, realistic (µm) | Judged by: the worst of the three, '
             'realistic (µm) | Where | Final tv_u per axis X1 / X2 / Y, highest over '
             'realistic (A) |', '| --- | --- | --- | --- | --- | --- | --- |']
    for (method, label), row in v.items():
        tv = ' / '.join(amps(row['tv_u'][a]) for a in AXES)
        lines.append(f'| {TUNED_NAMES[method]} | {GAIN_NAMES[label]} | {triple(row["ideal"])} '
                     f'| {triple(row["errors"])} | {um(row["worst"])} ({row["judged_by"]}) | '
                     f'{SCENARIO_NAMES[row["scenario"]]} | {tv} |')
    return '\n'.join(lines)


def realistic_goal(record: dict[str, Any]) -> dict[str, Any]:
    """
    Return the goal on the worst realistic scenario: tuned GIST-ILC against tuned PID.

    The worst scenario is the tuned PID's (its highest worst error of e_d, e_x, e_y among the
    realistic ones); there GIST-ILC must be ``GOAL_FACTOR`` times lower in the worst MaxAE of
    each of e_d, e_x and e_y, with a tv_u of at most ``GOAL_TV_U`` times the PID's on every
    axis.
    """
    gist = cells_of(record, 'gist_ilc', matrix.TUNED)
    pid = cells_of(record, 'pid', matrix.TUNED)
    if not gist or not pid:
        return {}
    there = max(scenarios.REALISTIC_SCENARIOS, key=lambda s: pid[s]['worst_error'])
    ratio = {e: pid[there][k] / gist[there][k] for e, k in SCORE_KEYS.items()}
    tv = {a: gist[there][f'final_tv_u_{a}'] / pid[there][f'final_tv_u_{a}'] for a in AXES}
    return {'scenario': there, 'pid': pid[there], 'gist': gist[there], 'ratio': ratio,
            'tv_u_ratio': tv,
            'met': {**{e: r >= GOAL_FACTOR for e, r in ratio.items()},
                    'tv_u': max(tv.values()) <= GOAL_TV_U}}


def render_realistic_goal(g: dict[str, Any], trials: int) -> str:
    """Return the table of the realistic goal: one row per error, one for tv_u."""
    if not g:
        return ''
    tv = ' / '.join(f'{g["tv_u_ratio"][a]:.3g}×' for a in AXES)
    return '\n'.join([
        '| Goal: tuned GIST-ILC against tuned PID on the PID\'s worst realistic scenario '
        f'({SCENARIO_NAMES[g["scenario"]]}) | Measured | |', '| --- | --- | --- |',
        *(f'| worst MaxAE of {e} over iterations 4–{trials} at least {GOAL_FACTOR:g}× lower | '
          f'{um(g["gist"][k])} µm vs {um(g["pid"][k])} µm: {g["ratio"][e]:.3g}× | '
          f'{YES[g["met"][e]]} |' for e, k in SCORE_KEYS.items()),
        f'| final tv_u at most {GOAL_TV_U:g}× the PID\'s, per axis X1 / X2 / Y | {tv} | '
        f'{YES[g["met"]["tv_u"]]} |'])


def render_boundary(cells: list[dict[str, Any]], long_row: list[dict[str, Any]]) -> str:
    """Return the boundary table: e_d / e_x / e_y (µm) per tuned method and step, long row."""
    by = {(c['method'], c['gains'], c['limit'], c['value']): c for c in cells}
    shown = [(m, g) for g in (matrix.IDEAL, matrix.TUNED) for m in BOUNDARY_METHODS
             if any(c['method'] == m and c['gains'] == g for c in cells)]
    lines = ['| Plant limit (nominal plant otherwise) | '
             + ' | '.join(f'{TUNED_NAMES[m]}, {GAIN_NAMES[g]}' for m, g in shown) + ' |',
             '| --- |' + ' --- |' * len(shown)]

    def label(limit: str, value: float) -> str:
        return f'delay {value:g} samples' if limit == 'command_delay' else f'mode {value:g} Hz'

    for limit, value, _ in boundary.steps():
        lines.append(f'| {label(limit, value)} | ' + ' | '.join(
            triple(by.get((m, g, limit, value))) for m, g in shown) + ' |')
    long_by = {(c['method'], c['gains']): c for c in long_row}
    if long_row:
        limit, value = long_row[0]['limit'], long_row[0]['value']
        lines.append(f'| {label(limit, value)}, {long_row[0]["trials"]} trials | ' + ' | '.join(
            triple(long_by.get((m, g))) for m, g in shown) + ' |')
    return '\n'.join(lines)
