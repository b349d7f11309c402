"""
The manual's comparison, shaping, sweep, matrix, verdict and boundary tables are what the code
computes.

``tools/readme_tables.py`` computes every number of those tables offline; the whole of it
(the matrix at 50 trials, the boundary study at 50 and its long row at 100) takes longer than
the suite can give it, so this module recomputes the comparison, shaping and sweep in full and
every :data:`STRIDE`-th cell of the matrix, the boundary study and its long row, and checks:

- the recomputed numbers equal the record ``tests/records/readme_tables.json`` within a
  relative 1e-6 (the runs are deterministic: on the machine that wrote the record they agree
  bit for bit; the tolerance only allows for another libm), and the record holds every cell
  of the study, no more. The record was written by
  ``.venv/bin/python tools/readme_tables.py --write-record``; refresh it the same way after a
  change that is meant to move the numbers, and update the manual from its output;
  ``tools/readme_tables.py --check`` recomputes every cell against it;
- the page of the manual that ``readme_tables.PAGES`` names for each table holds it exactly as
  rendered from the record;
- the orderings and statements the manual makes in words, on the record.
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

from gantry_experiments.studies import boundary, gains, matrix, methods, scores  # noqa: E402

STRIDE = 3
"""The suite recomputes every STRIDE-th cell of the matrix, the boundary and its long row."""


@pytest.fixture(scope='module')
def sample() -> dict:
    """Recompute the tables on the sample once for the module (serially, in this process)."""
    return json.loads(json.dumps(readme_tables.compute(stride=STRIDE)))  # as the record does


@pytest.fixture(scope='module')
def computed() -> dict:
    """Return the stored record: the statements are checked on it, the sample checks it."""
    return json.loads(readme_tables.RECORD.read_text())


def test_numbers_equal_the_record(sample, computed):
    """Every recomputed number (the full comparison, shaping, sweep; sampled cells) is recorded."""
    assert sample['stride'] == STRIDE and computed['stride'] == 1
    for part in readme_tables.SAMPLED:
        assert len(sample[part]) == len(computed[part][::STRIDE]) > 0, part
    assert readme_tables.check(sample, computed) == []


def test_the_record_holds_every_cell_of_the_study(computed):
    """The record's cells are the jobs of the matrix, the boundary and the long row, in order."""
    base = readme_tables.load_scenario()
    tuned = gains.tuned_gains(gains.packaged_tuned_folder(), base)
    ideal = gains.tuned_gains(gains.packaged_ideal_folder(), base)
    sets = {matrix.IDEAL: ideal, matrix.TUNED: tuned}
    jobs = matrix.matrix_jobs(base, list(methods.METHODS), tuned, readme_tables.MATRIX_TRIALS,
                              ideal)
    assert [(c['method'], c['gains'], c['scenario']) for c in computed['matrix']] == \
        [job[:3] for job in jobs]
    for part, found in (
            ('boundary', boundary.boundary_jobs(base, readme_tables.BOUNDARY_METHODS, sets,
                                                readme_tables.BOUNDARY_TRIALS)),
            ('long_row', boundary.long_row_jobs(base, readme_tables.BOUNDARY_METHODS, sets,
                                                readme_tables.LONG_TRIALS))):
        assert [(c['method'], c['gains'], c['limit'], c['value'], c['trials'])
                for c in computed[part]] == [(*job[:4], job[5]) for job in found], part
    assert computed['trials'] == {'compare': 20, 'sweep': 10, 'matrix': 50, 'boundary': 50,
                                  'long_row': 100}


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
    """On the nominal plant, ideal-plant gains give a lower worst MaxAE of e_d, e_x and e_y."""
    cells = {(c['method'], c['gains'], c['scenario']): c for c in computed['matrix']}
    tuned_methods = {m for m, g, _ in cells if g == matrix.IDEAL}
    assert {'gist_ilc', 'pid', 'pid_ilc', 'st', 'gst'} <= tuned_methods
    for method in tuned_methods:
        for key in scores.SCORE_KEYS.values():
            paper = cells[method, matrix.PAPER, 'nominal'][key]
            tuned = cells[method, matrix.IDEAL, 'nominal'][key]
            assert tuned < paper, (method, key)


def test_the_goals_are_reported_as_measured(computed):
    """The goals table says met exactly where the numbers meet the goal."""
    goals = readme_tables.goals(computed)
    assert goals['met']['nominal'] == (goals['nominal'] <= 1e-6)
    assert goals['met']['mismatch'] == (goals['mismatch'] <= 3e-6)
    for key in ('pid_paper', 'pid_tuned'):
        assert goals['met'][key] == (goals[key]['gist'] < goals[key]['pid'])
    text = readme_tables.render_goals(goals, readme_tables.MATRIX_TRIALS)
    assert text.count('**not met**') == sum(not v for v in goals['met'].values())


def test_the_realistic_goal_is_reported_as_measured(computed):
    """Met exactly where tuned GIST-ILC is 2x better in each error with tv_u within 10x."""
    goal = readme_tables.realistic_goal(computed)
    pid = {c['scenario']: c for c in computed['matrix']
           if c['method'] == 'pid' and c['gains'] == matrix.TUNED}
    worst = max(readme_tables.scenarios.REALISTIC_SCENARIOS,
                key=lambda s: max(pid[s][k] for k in scores.SCORE_KEYS.values()))
    assert goal['scenario'] == worst
    for error, key in scores.SCORE_KEYS.items():
        assert goal['met'][error] == (goal['pid'][key] >= 2.0 * goal['gist'][key])
    assert goal['met']['tv_u'] == all(r <= 10.0 for r in goal['tv_u_ratio'].values())
    text = readme_tables.render_realistic_goal(goal, readme_tables.MATRIX_TRIALS)
    assert text.count('**not met**') == sum(not v for v in goal['met'].values())


def test_the_verdict_table_judges_by_the_worst_of_e_d_e_x_e_y(computed):
    """Each verdict row: the highest of e_d, e_x, e_y over the realistic scenarios, and where."""
    real = readme_tables.scenarios.REALISTIC_SCENARIOS
    for (method, label), row in readme_tables.verdict(computed).items():
        cells = {c['scenario']: c for c in computed['matrix']
                 if c['method'] == method and c['gains'] == label}
        every = {(s, e): cells[s][k] for s in real for e, k in scores.SCORE_KEYS.items()}
        assert row['worst'] == max(every.values()) == every[row['scenario'], row['judged_by']]
        for error, key in scores.SCORE_KEYS.items():
            assert row['errors'][key] == max(v for (s, e), v in every.items() if e == error)
        for axis in ('x1', 'x2', 'y'):
            assert row['tv_u'][axis] == max(cells[s][f'final_tv_u_{axis}'] for s in real)
    text = readme_tables.render_verdict(readme_tables.verdict(computed))
    assert 'Judged by: the worst of the three' in text


def _worst(computed: dict, key: str = 'worst_error') -> dict:
    """Return {(method, gains, scenario): worst MaxAE} of the matrix (default: the judge)."""
    return {(c['method'], c['gains'], c['scenario']): c[key] for c in computed['matrix']}


def _edge(computed: dict, key: str = 'worst_error') -> dict:
    """Return {(method, gains, limit, value): worst MaxAE} of the boundary study."""
    return {(c['method'], c['gains'], c['limit'], c['value']): c[key]
            for c in computed['boundary']}


def _span(values) -> tuple[float, float]:
    """Return (min, max) of some worst MaxAE, in µm."""
    values = list(values)
    return min(values) * 1e6, max(values) * 1e6


def test_the_ideal_plant_orderings_the_pages_state(computed):
    """The paper's law drifts; tuned GIST-ILC holds; ST/GST and NO-ILC are better (ideal)."""
    w, ed, ex = _worst(computed), _worst(computed, 'worst_maxae'), _worst(computed,
                                                                        'worst_maxae_ex')
    model = readme_tables.scenarios.MODEL_SCENARIOS
    mismatch = readme_tables.scenarios.MISMATCH_SCENARIOS
    physical = [s for s in mismatch if s not in ('encoder_1um', 'random_force_1N')]
    ideal, paper, tuned = matrix.IDEAL, matrix.PAPER, matrix.TUNED
    low, high = _span(ed['gist_ilc', paper, s] for s in model)
    assert 0.75e3 < low < 0.8e3 and 1.85e3 < high < 1.95e3  # 0.78-1.9 mm of e_d
    low, high = _span(w['gist_ilc', paper, s] for s in model)
    assert 1.0e3 < low < 1.1e3 and 2.05e3 < high < 2.15e3  # 1.1-2.1 mm of the worst error
    assert ed['gist_ilc', ideal, 'nominal'] < 0.25e-6 and ex['gist_ilc', ideal, 'nominal'] < 0.5e-6
    assert max(ed['gist_ilc', ideal, s] for s in mismatch) < 2.15e-6
    assert max(w['gist_ilc', ideal, s] for s in mismatch) == ex['gist_ilc', ideal, 'encoder_1um']
    assert 3.8e-6 < ex['gist_ilc', ideal, 'encoder_1um'] < 3.9e-6
    assert max(ed['gist_ilc', ideal, s] for s in physical) < 1.45e-6
    assert max(ex['gist_ilc', ideal, s] for s in physical) < 2.95e-6
    assert readme_tables.goals(computed)['tv_u_drift'] < 0.024
    # Against the PIDs: friction x2 for the 30 Hz one; the tuned one trails in e_x.
    assert ed['gist_ilc', ideal, 'friction_x2'] < 1.45e-6 < 2.0e-6 < ed['pid', paper,
                                                                        'friction_x2']
    assert ex['gist_ilc', ideal, 'friction_x2'] < 2.95e-6 < 7.75e-6 < ex['pid', paper,
                                                                        'friction_x2']
    assert sum(ed['gist_ilc', ideal, s] > ed['pid', ideal, s] for s in mismatch) == 4
    better = [s for s in model if w['gist_ilc', ideal, s] < w['pid', ideal, s]]
    assert better == [s for s in model if s != 'encoder_1um']
    assert ex['gist_ilc', ideal, 'nominal'] < 0.475e-6 and 1.65e-6 < ex['pid', ideal, 'nominal']
    assert w['pid', ideal, 'nominal'] == ex['pid', ideal, 'nominal'] < 1.7e-6
    for s in model:  # no learning, a lower worst error
        assert min(w['st', ideal, s], w['gst', ideal, s]) < w['gist_ilc', ideal, s], s
    best = {s: min(v for (m, g, sc), v in w.items() if sc == s) for s in model}
    assert sum(min(w['noilc', tuned, s], w['noilc', paper, s]) == best[s] for s in model) == 7
    assert w['noilc', paper, 'nominal'] == ex['noilc', paper, 'nominal'] < 0.125e-6
    assert 34.5 < w['pid', paper, 'nominal'] / w['noilc', paper, 'nominal'] < 35.5


def test_the_realistic_verdict_the_pages_state(computed):
    """Every factor, win and divergence of the verdict on a realistic plant, by the judge."""
    w, e = _worst(computed), _edge(computed)
    ed, ex, ey = (_worst(computed, k) for k in ('worst_maxae', 'worst_maxae_ex',
                                                  'worst_maxae_ey'))
    real = readme_tables.scenarios.REALISTIC_SCENARIOS
    ideal, tuned = matrix.IDEAL, matrix.TUNED
    # Ideal-plant gains on a real plant: the PID and PD-ILC fail, GIST-ILC and ST hold.
    assert 1.65e-6 < w['pid', ideal, 'nominal'] < 1.7e-6
    assert 174e-6 < w['pid', ideal, 'delay_1'] < 175e-6
    assert 615e-6 < w['pid', ideal, 'mode_300Hz'] < 617e-6
    assert 638e-6 < w['pid_ilc', ideal, 'delay_1'] < 640e-6
    assert 860e-6 < w['pid_ilc', ideal, 'mode_300Hz'] < 862e-6
    assert 2.45e-6 < w['gist_ilc', ideal, 'delay_1'] < 2.47e-6
    assert 70 < w['pid', ideal, 'delay_1'] / w['gist_ilc', ideal, 'delay_1'] < 72
    assert 7.7e-6 < w['gist_ilc', ideal, 'delay_2'] < 7.8e-6 < 984e-6 < w['pid', ideal,
                                                                           'delay_2'] < 986e-6
    assert 104e-6 < w['gist_ilc', ideal, 'mode_300Hz'] < 105e-6
    assert 2.45e-6 < w['st', ideal, 'delay_1'] < 2.55e-6
    # The boundary, by the judge: ideal GIST-ILC 2x better at every delay, modes down to 300.
    for limit, value, _ in readme_tables.boundary.steps():
        wins = e['gist_ilc', ideal, limit, value] * 2 <= e['pid', ideal, limit, value]
        assert wins == (limit == 'command_delay' or value >= 300.0), (limit, value)
    # The PID tuned for the worst plant: its e_d hides a common lag; the best worst case.
    assert all(20e-6 < ed['pid', tuned, s] < 24e-6 for s in real)
    assert all(115e-6 < ex['pid', tuned, s] < 121e-6 for s in real)
    assert all(91.5e-6 < ey['pid', tuned, s] < 97e-6 for s in real)
    pid_gains = readme_tables.gains.tuned_gains(readme_tables.gains.packaged_tuned_folder(),
                                                readme_tables.load_scenario())['pid']
    assert 7.5 < pid_gains.gains.bandwidth < 8.0  # Hz, down from the ideal-plant 44 Hz
    verdict = readme_tables.verdict(computed)
    ranked = sorted(verdict, key=lambda k: verdict[k]['worst'])
    assert ranked[:3] == [('noilc', tuned), ('pid_ilc', tuned), ('pid', tuned)]
    assert 120e-6 < verdict['pid', tuned]['worst'] < 121e-6
    # NO-ILC designed on that PID: the best worst case, 5x below it, by e_y at the 50 Hz mode.
    best = verdict['noilc', tuned]
    assert best['scenario'] == 'mode_50Hz' and best['judged_by'] == 'e_y'
    assert 23.7e-6 < best['worst'] < 23.9e-6
    assert 5.0 < verdict['pid', tuned]['worst'] / best['worst'] < 5.1
    assert all(w['noilc', tuned, s] < w['pid', tuned, s] / 4.0 for s in real)
    assert [s for s in real if w['noilc', tuned, s] > 10e-6] == ['mode_50Hz',
                                                                'realistic_mode_50Hz']
    assert max(w['noilc', tuned, s] for s in real if 'mode_50Hz' not in s) < 8.05e-6
    assert all(ed['noilc', tuned, s] < ed['pid', tuned, s] / 10.0 for s in real
               if 'mode_50Hz' not in s)
    assert 1.13 < verdict['pid', tuned]['worst'] / verdict['pid_ilc', tuned]['worst'] < 1.15
    assert 68.5 < w['pid', tuned, 'nominal'] / w['pid', ideal, 'nominal'] < 69.5
    better = [s for s in real if w['gist_ilc', tuned, s] < w['pid', tuned, s]]
    assert len(better) == 7 and 'delay_1' in better
    assert 2.2 < w['pid', tuned, 'delay_1'] / w['gist_ilc', tuned, 'delay_1'] < 2.3
    assert [s for s in real if ed['gist_ilc', tuned, s] < ed['pid', tuned, s]] == [
        'delay_1', 'delay_1_loop_2kHz']
    first = readme_tables.boundary.first_win
    assert first(computed['boundary'], 'command_delay', ('gist_ilc', tuned), ('pid', tuned),
                 2.0, 'worst_error') == 1.0
    assert [v for (m, g, limit, v), x in e.items() if (m, g, limit) == ('gist_ilc', tuned,
                                                                       'command_delay')
            and 2 * x <= e['pid', tuned, limit, v]] == [1.0, 4.0]
    assert 680e-6 < e['gist_ilc', tuned, 'command_delay', 4.0] < 683e-6
    assert 6.7e-3 < e['pid', tuned, 'command_delay', 4.0] < 6.75e-3
    assert first(computed['boundary'], 'mode_frequency', ('gist_ilc', tuned), ('pid', tuned),
                 2.0, 'worst_error') is None
    # Model-based learning fails where its model is wrong; realistic GIST-ILC never diverges.
    model = readme_tables.scenarios.MISMATCH_SCENARIOS
    physical = [s for s in model if s not in ('encoder_1um', 'random_force_1N')]
    for method, at, bound in (('noilc', 'friction_x2', 14.1e-6),
                              ('pid_ilc', 'damping_x1.3', 125e-6)):
        there = max(physical, key=lambda s: w[method, tuned, s])
        assert there == at and w[method, tuned, there] == ex[method, tuned, there]
        assert 0.99 * bound < w[method, tuned, there] < bound
    # Designed on the fixed PID, both complete every scenario of the matrix.
    cells = [c for c in computed['matrix'] if c['gains'] == tuned
             and c['method'] in ('noilc', 'pid_ilc')]
    assert len(cells) == 44 and all(c['status'] == 'complete' for c in cells)
    # Model-based learning with the ideal-tuned PID fails where its model is wrong.
    assert all(w['pid_ilc', ideal, s] > 600e-6 for s in ('delay_1', 'mode_300Hz'))
    gist_edge = [v for (m, g, _, _), v in e.items() if (m, g) == ('gist_ilc', tuned)]
    assert max(gist_edge) == max(w['gist_ilc', tuned, s] for s in real) \
        == ex['gist_ilc', tuned, 'mode_50Hz']
    assert 873e-6 < ex['gist_ilc', tuned, 'mode_50Hz'] < 875e-6
    # Long runs: 100 trials hold the worst error of 50, for every design.
    for c in computed['long_row']:
        at_50 = e[c['method'], c['gains'], c['limit'], c['value']]
        assert c['status'] == 'complete' and c['worst_error'] == at_50, c['method']
    long = {(c['method'], c['gains']): c['worst_error'] for c in computed['long_row']}
    assert 5.55e-6 < long['noilc', tuned] < 5.57e-6
    assert 104e-6 < long['pid_ilc', tuned] < 105e-6
    # The boundary: NO-ILC on the fixed PID holds up to three samples of delay and every mode.
    noilc_edge = {(limit, v): x for (m, g, limit, v), x in e.items() if (m, g) == ('noilc', tuned)}
    assert [v for (limit, v), x in noilc_edge.items()
            if limit == 'command_delay' and x == math.inf] == [4.0]
    assert 19.2e-6 < noilc_edge['command_delay', 3.0] < 19.4e-6
    assert all(math.isfinite(x) for (limit, _), x in noilc_edge.items()
               if limit == 'mode_frequency')
    assert 2.46e-6 < long['gist_ilc', ideal] < 2.47e-6
    assert 51.6e-6 < long['gist_ilc', tuned] < 51.7e-6
    # ... while the e_d of ideal-tuned GIST-ILC drifts, below its e_x.
    e_d_at_50 = _edge(computed, 'worst_maxae')['gist_ilc', ideal, 'command_delay', 1.0]
    e_d_at_100 = next(c['worst_maxae'] for c in computed['long_row']
                      if (c['method'], c['gains']) == ('gist_ilc', ideal))
    assert 1.05e-6 < e_d_at_50 < 1.07e-6 < 1.31e-6 < e_d_at_100 < 1.33e-6
    assert e_d_at_100 < long['gist_ilc', ideal]
    # tv_u per axis: the PID at most 2.3 A, GIST-ILC 11 A, the ideal PID chattering.
    assert max(verdict['pid', tuned]['tv_u'].values()) < 2.3
    assert max(verdict['noilc', tuned]['tv_u'].values()) < 1.6
    assert 10.5 < min(verdict['gist_ilc', tuned]['tv_u'].values())
    assert max(verdict['gist_ilc', tuned]['tv_u'].values()) < 11.0
    laws = [verdict[m, tuned]['tv_u'][a] for m in ('st', 'gst') for a in ('x1', 'x2', 'y')]
    assert 8.8 < min(laws) and max(laws) < 19.0
    assert min(verdict['pid', ideal]['tv_u'].values()) > 16000
    # The goal, on the PID's worst scenario, by e_x.
    goal = readme_tables.realistic_goal(computed)
    assert goal['scenario'] == 'mode_50Hz' and goal['pid']['judged_by'] == 'e_x'
    assert 7.1 < 1 / goal['ratio']['e_x'] < 7.3
    assert all(1 / r > 7.1 for r in goal['ratio'].values())
    assert 4.6 < min(goal['tv_u_ratio'].values()) and max(goal['tv_u_ratio'].values()) < 5.6
