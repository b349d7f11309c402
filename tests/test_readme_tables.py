"""
The manual's comparison, shaping, sweep and matrix tables are what the code computes.

``tools/readme_tables.py`` computes every number of those tables (offline, about a minute
here). This module runs it once and checks three things:

- the numbers equal the record ``tests/records/readme_tables.json`` within a relative 1e-6
  (the runs are deterministic: on the machine that wrote the record they agree bit for bit;
  the tolerance only allows for another libm). The record was written by
  ``.venv/bin/python tools/readme_tables.py --write-record``; refresh it the same way after a
  change that is meant to move the numbers, and update the manual from its output;
- the page of the manual that ``readme_tables.PAGES`` names for each table holds it exactly as
  rendered from these numbers;
- the orderings the manual states in words hold.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tools'))
import readme_tables  # noqa: E402

from gantry_experiments.studies import matrix  # noqa: E402

RELATIVE = 1e-6


@pytest.fixture(scope='module')
def computed() -> dict:
    """Compute the tables once for the module (serially, in this process)."""
    return json.loads(json.dumps(readme_tables.compute()))  # as the record stores them


@pytest.fixture(scope='module')
def record() -> dict:
    """Return the stored record."""
    return json.loads(readme_tables.RECORD.read_text())


def assert_close(a, b, where: str) -> None:
    """Compare nested JSON values; floats within RELATIVE, everything else equal."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for key in a:
            assert_close(a[key], b[key], f'{where}.{key}')
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_close(x, y, f'{where}[{i}]')
    elif isinstance(a, float) and isinstance(b, float):
        if math.isfinite(a) or math.isfinite(b):
            assert a == pytest.approx(b, rel=RELATIVE, abs=0.0), where
        else:  # inf or nan (a run that diverged): the same kind of non-number
            assert (math.isnan(a) and math.isnan(b)) or a == b, where
    else:
        assert a == b, where


def test_numbers_equal_the_record(computed, record):
    """Every number of the tables is the recorded one."""
    assert_close(computed, record, 'record')


def test_the_manual_shows_these_tables(computed):
    """Each rendered table is shown verbatim on the page that readme_tables.PAGES names."""
    rendered = readme_tables.render(computed)
    assert set(rendered) <= set(readme_tables.PAGES), 'a table has no page in PAGES'
    for name, text in rendered.items():
        page = readme_tables.PAGES[name]
        assert text and text in (ROOT / page).read_text(), \
            f'{page} does not show the {name} table as computed'


def test_every_table_page_exists():
    """PAGES names pages of the manual that exist."""
    for name, page in readme_tables.PAGES.items():
        assert (ROOT / page).is_file() and page.startswith('docs/'), name


def _summary(computed: dict, method: str) -> dict:
    return next(s for s in computed['compare'] if s['method'] == method)


def test_the_orderings_the_manual_states(computed):
    """PID beats the un-tuned sliding modes; learning converges; the paper's law drifts."""
    pid, st, gst = (_summary(computed, m) for m in ('pid', 'st', 'gst'))
    assert pid['final_rmse'] * 1000 < min(st['final_rmse'], gst['final_rmse'])
    assert _summary(computed, 'pid_ilc')['final_rmse'] < pid['final_rmse']
    paper = _summary(computed, 'gist_ilc')
    assert paper['best_rmse'] < 2e-5 and paper['iterations_to_converge'] is None
    assert paper['final_rmse'] > 3 * paper['best_rmse']  # it drifts after its best
    assert pid['final_rmse'] * 10 < paper['final_rmse']
    shaping = computed['shaping']
    assert shaping['gist_ilc_q']['worst_maxae'] * 5 < shaping['gist_ilc']['worst_maxae']
    assert shaping['gist_ilc_q']['tv_u_max'] < 1.05 * shaping['gist_ilc_q']['tv_u_4']
    assert shaping['gist_ilc']['tv_u_last'] > 3 * shaping['gist_ilc']['tv_u_4']
    literal = [s for s in computed['sweep'] if s['scenario'] == 'flexure_literal'][0]
    assert literal['status'].startswith('diverged')
    assert all(s['status'] == 'complete' and s['final_rmse'] < 1e-4
               for s in computed['sweep'] if s['scenario'] != 'flexure_literal')


def test_every_method_tuned_on_ideal_plants_beats_its_paper_gains(computed):
    """On the nominal plant, ideal-plant gains give a lower worst MaxAE (4-20) than the paper's."""
    cells = {(c['method'], c['gains'], c['scenario']): c for c in computed['matrix']}
    tuned_methods = {m for m, g, _ in cells if g == matrix.IDEAL}
    assert {'gist_ilc', 'pid', 'pid_ilc', 'st', 'gst'} <= tuned_methods
    for method in tuned_methods:
        paper = cells[method, matrix.PAPER, 'nominal']['worst_maxae']
        tuned = cells[method, matrix.IDEAL, 'nominal']['worst_maxae']
        assert tuned < paper, method


def test_the_goals_are_reported_as_measured(computed):
    """The goals table says met exactly where the numbers meet the goal."""
    goals = readme_tables.goals(computed)
    assert goals['met']['nominal'] == (goals['nominal'] <= 1e-6)
    assert goals['met']['mismatch'] == (goals['mismatch'] <= 3e-6)
    for key in ('pid_paper', 'pid_tuned'):
        assert goals['met'][key] == (goals[key]['gist'] < goals[key]['pid'])
    text = readme_tables.render_goals(goals)
    assert text.count('**not met**') == sum(not v for v in goals['met'].values())


def test_the_realistic_goal_is_reported_as_measured(computed):
    """Met exactly where tuned GIST-ILC is 2x better than tuned PID with tv_u within 10x."""
    goal = readme_tables.realistic_goal(computed)
    pid = {c['scenario']: c for c in computed['matrix']
           if c['method'] == 'pid' and c['gains'] == matrix.TUNED}
    worst = max(readme_tables.scenarios.REALISTIC_SCENARIOS,
                key=lambda s: pid[s]['worst_maxae'])
    assert goal['scenario'] == worst
    assert goal['met']['maxae'] == (goal['pid'] >= 2.0 * goal['gist'])
    assert goal['met']['tv_u'] == all(r <= 10.0 for r in goal['tv_u_ratio'].values())
    text = readme_tables.render_realistic_goal(goal)
    assert text.count('**not met**') == sum(not v for v in goal['met'].values())


def test_the_verdict_table_holds_each_tuned_methods_worst_realistic_case(computed):
    """Each verdict row is the highest worst MaxAE over the realistic scenarios, and where."""
    for (method, label), row in readme_tables.verdict(computed).items():
        cells = {c['scenario']: c for c in computed['matrix']
                 if c['method'] == method and c['gains'] == label}
        real = {s: cells[s]['worst_maxae'] for s in readme_tables.scenarios.REALISTIC_SCENARIOS}
        assert row['worst'] == max(real.values()) == real[row['scenario']]
        for axis in ('x1', 'x2', 'y'):
            assert row['tv_u'][axis] == max(cells[s][f'final_tv_u_{axis}'] for s in real)


def _worst(computed: dict) -> dict:
    """Return {(method, gains, scenario): worst MaxAE} of the matrix."""
    return {(c['method'], c['gains'], c['scenario']): c['worst_maxae']
            for c in computed['matrix']}


def _edge(computed: dict) -> dict:
    """Return {(method, gains, limit, value): worst MaxAE} of the boundary study."""
    return {(c['method'], c['gains'], c['limit'], c['value']): c['worst_maxae']
            for c in computed['boundary']}


def test_the_ideal_plant_orderings_the_pages_state(computed):
    """Tuned PID within 2x of GIST-ILC, ST and GST as accurate, NO-ILC the most accurate."""
    w = _worst(computed)
    model = readme_tables.scenarios.MODEL_SCENARIOS
    ideal = matrix.IDEAL
    for s in model:
        assert w['pid', ideal, s] < 2.0 * w['gist_ilc', ideal, s], s
        if s != 'encoder_1um':
            assert min(w['st', ideal, s], w['gst', ideal, s]) < 1.2 * w['gist_ilc', ideal, s], s
    best = {s: min(v for (m, g, sc), v in w.items() if sc == s) for s in model}
    assert sum(w['noilc', matrix.TUNED, s] == best[s] for s in model) == 7
    assert w['noilc', matrix.TUNED, 'nominal'] == best['nominal']
    assert w['noilc', matrix.TUNED, 'nominal'] * 12 < w['pid', matrix.PAPER, 'nominal']
    assert max(w['noilc', matrix.TUNED, s] for s in model) < 2.2e-6
    assert max(w['pid_ilc', matrix.TUNED, s] for s in model) < 1.7e-6


def test_the_realistic_verdict_the_pages_state(computed):
    """Every factor, win and divergence of the verdict on a realistic plant."""
    w, e = _worst(computed), _edge(computed)
    real = readme_tables.scenarios.REALISTIC_SCENARIOS
    ideal, tuned = matrix.IDEAL, matrix.TUNED
    # Ideal-plant gains on a real plant: the PID and PD-ILC fail, GIST-ILC and ST hold.
    assert w['pid', ideal, 'delay_1'] > 400 * w['pid', ideal, 'nominal']
    assert w['pid', ideal, 'mode_300Hz'] > 1000 * w['pid', ideal, 'nominal']
    assert min(w['pid_ilc', ideal, 'delay_1'], w['pid_ilc', ideal, 'mode_300Hz']) > 3e-4
    assert w['gist_ilc', ideal, 'delay_1'] * 170 < w['pid', ideal, 'delay_1']
    assert w['gist_ilc', ideal, 'delay_2'] * 100 < w['pid', ideal, 'delay_2']
    assert w['st', ideal, 'delay_1'] < 1.5e-6
    # The boundary: where GIST-ILC first beats the PID by 2x, with each gain set.
    first = readme_tables.boundary.first_win
    assert first(computed['boundary'], 'command_delay', ('gist_ilc', ideal), ('pid', ideal),
                 2.0) == 1.0
    assert first(computed['boundary'], 'mode_frequency', ('gist_ilc', ideal), ('pid', ideal),
                 2.0) == 300.0
    assert first(computed['boundary'], 'command_delay', ('gist_ilc', tuned), ('pid', tuned),
                 2.0) == 4.0
    assert first(computed['boundary'], 'mode_frequency', ('gist_ilc', tuned), ('pid', tuned),
                 2.0) is None
    # The PID tuned for the worst plant: flat, the best worst case, far worse nominally.
    assert all(20e-6 < w['pid', tuned, s] < 24e-6 for s in real)
    pid_gains = readme_tables.gains.tuned_gains(readme_tables.gains.packaged_tuned_folder(),
                                                readme_tables.load_scenario())['pid']
    assert 7.5 < pid_gains.gains.bandwidth < 8.0  # Hz, down from the ideal-plant 44 Hz
    verdict = readme_tables.verdict(computed)
    assert min(verdict.values(), key=lambda v: v['worst']) is verdict['pid', tuned]
    assert w['pid', tuned, 'nominal'] > 50 * w['pid', ideal, 'nominal']
    better = [s for s in real if w['gist_ilc', tuned, s] < w['pid', tuned, s]]
    assert better == ['delay_1', 'encoder_noise_10nm', 'delay_1_loop_2kHz']
    # Model-based learning fails where its model is wrong; realistic GIST-ILC never diverges.
    for method, scenario in (('noilc', 'delay_2'), ('noilc', 'mode_300Hz'),
                             ('noilc', 'mode_50Hz'), ('pid_ilc', 'delay_2'),
                             ('pid_ilc', 'mode_50Hz')):
        assert w[method, tuned, scenario] == math.inf, (method, scenario)
    assert w['noilc', tuned, 'delay_1'] > 5e-3
    assert all(w['noilc', tuned, s] < 1e-7 for s in
               ('current_loop_1kHz', 'current_loop_2kHz', 'encoder_noise_10nm'))
    gist_real = [w['gist_ilc', tuned, s] for s in real]
    gist_edge = [v for (m, g, _, _), v in e.items() if (m, g) == ('gist_ilc', tuned)]
    assert max(gist_real) < 3e-4 and max(gist_edge) < 4.2e-4
    # tv_u per axis: the PID at most 2.3 A, GIST-ILC about 10 A, the ideal PID chattering.
    assert max(verdict['pid', tuned]['tv_u'].values()) < 2.5
    assert 9.0 < min(verdict['gist_ilc', tuned]['tv_u'].values())
    assert max(verdict['gist_ilc', tuned]['tv_u'].values()) < 11.0
    assert min(verdict['pid', ideal]['tv_u'].values()) > 16000
