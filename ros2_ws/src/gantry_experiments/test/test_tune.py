"""gantry-tune and the comparison matrix: scores, constraints, the study, the gain files."""

from __future__ import annotations

import json
import math
import sqlite3
import types

import pytest

from gantry_common.spec import ConfigError
from gantry_experiments.cli import compare, report, tune
from gantry_experiments.studies import gains, scenarios, scores
from gantry_experiments.tune import objective as tune_objective
from gantry_experiments.tune import study as tune_study
from gantry_experiments.tune import two_stage
from ilc_core.scenario_file import load_scenario
from gantry_experiments.tune.objective import Settings

TINY = ['samples_per_trial:=300', 'timing.allow_short_trial:=true']
SMALL = ['--trials', '4', '--training-draws', '1', '--evaluation-draws', '1', '--jobs', '0',
         '--set', TINY[0], '--set', TINY[1], '--quiet', '--no-figures']


def rows(maxae, tv_u):
    """Return per-iteration rows with these MaxAE and tv_u, iterations from 1."""
    return [{'iteration': i + 1, 'maxae': m, 'tv_u': t} for i, (m, t) in
            enumerate(zip(maxae, tv_u))]


def test_worst_maxae_counts_iterations_four_on():
    """The score ignores the learning transient (iterations 1-3) and takes the maximum."""
    r = rows([9.0, 8.0, 7.0, 1.0, 3.0, 2.0], [1.0] * 6)
    assert scores.worst_maxae(r) == 3.0
    assert scores.worst_maxae(r[:2]) == 9.0  # shorter runs: every iteration counts
    assert scores.worst_maxae(rows([1.0, 1.0, 1.0, 1.0, math.nan], [1.0] * 5)) == math.inf


def test_tv_u_drift_is_relative_to_iteration_four():
    """Drift = the largest tv_u from iteration 4 on over iteration 4's, minus one."""
    r = rows([1.0] * 6, [50.0, 40.0, 30.0, 100.0, 108.0, 104.0])
    assert scores.tv_u_drift(r) == pytest.approx(0.08)
    assert scores.tv_u_drift(r[:3]) == 0.0


def settings(**caps) -> Settings:
    """Return study settings with these constraint caps."""
    return Settings('gist', tune_objective.DEFAULT_SPACES['gist'], 10, 1, 1, 0.0, 1, 2, **caps)


def test_constraints_penalise_and_divergence_scores_worst():
    """A feasible candidate scores its worst MaxAE; a violation costs PENALTY + excess."""
    scores = [{'worst_maxae': 2e-6, 'worst_maxae_ex': 1e-6, 'worst_maxae_ey': 1e-6,
               'max_tv_u': 100.0, 'peak_current': 1.0, 'tv_u_drift': 0.05},
              {'worst_maxae': 5e-6, 'worst_maxae_ex': 4e-6, 'worst_maxae_ey': 3e-6,
               'max_tv_u': 150.0, 'peak_current': 2.0, 'tv_u_drift': 0.2}]
    assert tune_objective.objective_value(scores, settings()) == 5e-6
    assert tune_objective.objective_value(scores, settings(max_tv_u=200.0, max_peak=3.0)) == 5e-6
    assert tune_objective.objective_value(scores, settings(max_tv_u=120.0)) == pytest.approx(
        tune_objective.PENALTY + 0.25)
    assert tune_objective.objective_value(scores, settings(max_tv_drift=0.1)) == pytest.approx(
        tune_objective.PENALTY + 0.1)
    scores[0]['worst_maxae'] = math.inf
    assert tune_objective.objective_value(scores, settings()) == tune_objective.DIVERGED


def test_the_objective_judges_by_the_tracking_errors_too():
    """A lag common to both axes hides from e_d: the objective is the worst of e_d, e_x, e_y."""
    common_lag = {'worst_maxae': 1e-6, 'worst_maxae_ex': 40e-6, 'worst_maxae_ey': 30e-6,
                  'max_tv_u': 1.0, 'peak_current': 1.0, 'tv_u_drift': 0.0}
    assert tune_objective.objective_value([common_lag], settings()) == 40e-6
    common_lag['worst_maxae_ey'] = 50e-6
    assert tune_objective.objective_value([common_lag], settings()) == 50e-6


def test_evaluation_scenarios_are_held_out():
    """No evaluation scenario is a training scenario, with or without the training encoder."""
    base = load_scenario(None, TINY)
    for encoder in (0.0, 1e-6):
        s = Settings('pid', tune_objective.DEFAULT_SPACES['pid'], 4, 3, 1, encoder, 5, 2)
        training = tune_objective.training_scenarios(base, s)
        held_out = tune_objective.evaluation_scenarios(base, s)
        assert len(training) == 4 + (encoder > 0)
        assert not any(e == t for e in held_out.values() for t in training.values())
        assert ('encoder_1um' in held_out) == (encoder == 0.0)
        assert len(held_out) == len(scenarios.MISMATCH_SCENARIOS) + 5 - (encoder > 0)


def test_training_on_the_limits_draws_them_and_holds_out_the_realistic_scenarios():
    """--training-limits: the draws carry limits, the matrix's realistic cases are held out."""
    base = load_scenario(None, TINY)
    s = Settings('pid', tune_objective.DEFAULT_SPACES['pid'], 4, 3, 1, 0.0, 5, 2,
                 training_limits=True)
    training = tune_objective.training_scenarios(base, s)
    held_out = tune_objective.evaluation_scenarios(base, s)
    for i, draw in enumerate(scenarios.draw_limits(3, 1)):
        plant = training[f'train_{i}'].plant
        assert plant == scenarios.monte_carlo_scenario(base, draw).plant
        assert plant.amplifier_bandwidth > 0 and plant.mode_frequency[0] > 0
    assert set(scenarios.REALISTIC_SCENARIOS) <= set(held_out)
    assert len(held_out) == (len(scenarios.MISMATCH_SCENARIOS)
                             + len(scenarios.REALISTIC_SCENARIOS) + 5)
    assert not any(e == t for e in held_out.values() for t in training.values())
    assert all(held_out[f'eval_{i}'].plant.amplifier_bandwidth > 0 for i in range(5))


def test_space_and_settings_are_checked(tmp_path):
    """Bad ranges, a plugin law without a space and shared seeds are refused, by name."""
    with pytest.raises(ConfigError, match='NAME:LOW:HIGH'):
        tune_objective.parse_space(['k1:1'])
    with pytest.raises(ConfigError, match='LOW > 0 with :log'):
        tune_objective.parse_space(['k1:0:1:log'])
    assert tune_objective.parse_space(['k1:0.5:2:log']) == (('k1', 0.5, 2.0, True),)
    out = str(tmp_path / 'x')
    assert tune.main(['--law', 'pid', '--out', out, '--training-seed', '3',
                      '--evaluation-seed', '3']) == 2
    assert tune.main(['--law', 'nope', '--out', out]) == 2
    assert tune.main(['--law', 'pid', '--out', out, '--space', 'no_such_gain:1:2']) == 2
    with pytest.raises(ConfigError, match='not a float or integer gain of law pid'):
        tune.settings_from(tune.build_parser().parse_args(
            ['--law', 'pid', '--out', out, '--space', 'no_such_gain:1:2']))
    assert not (tmp_path / 'x').exists()


def test_a_study_is_reproducible_and_continues(tmp_path):
    """Same seed, same study; the same command again continues up to the budget."""
    first, second = tmp_path / 'a', tmp_path / 'b'
    assert tune.main(['--law', 'pid', '--out', str(first), '--budget', '4', *SMALL]) == 0
    assert tune.main(['--law', 'pid', '--out', str(second), '--budget', '4', *SMALL]) == 0
    a = json.loads((first / 'tune.json').read_text())
    b = json.loads((second / 'tune.json').read_text())
    assert a['best'] == b['best'] and a['evaluation'] == b['evaluation']
    assert a['start'] == {'bandwidth': 30.0, 'derivative_filter': 10.0}  # enqueued first
    assert tune.main(['--law', 'pid', '--out', str(first), '--budget', '6', *SMALL]) == 0
    with sqlite3.connect(first / 'study.db') as db:
        states = [s for (s,) in db.execute('select state from trials order by number')]
    assert states == ['COMPLETE'] * 6
    assert tune.main(['--law', 'gist', '--out', str(first), '--budget', '6', *SMALL]) == 2


def test_tuned_files_load_back_to_the_best_gains(tmp_path):
    """gains.yaml (for the matrix) and tuned.yaml (a scenario) hold the best trial's gains."""
    out = tmp_path / 'run'
    assert tune.main(['--law', 'pid_ilc', '--out', str(out), '--budget', '3', *SMALL,
                      '--force']) == 0  # the files of the best, even if not the start's
    report = json.loads((out / 'tune.json').read_text())
    base = load_scenario(None, TINY)
    law, tuned = gains.read_gain_file(out / 'gains.yaml', base)
    assert law == 'pid_ilc' and tuned.learning is None
    for name, value in report['best']['params'].items():
        assert getattr(tuned.gains, name) == value  # floats round-trip exactly
    scenario = load_scenario(out / 'tuned.yaml')
    assert scenario.law == 'pid_ilc' and scenario.law_gains == tuned.gains
    assert scenario.timing == base.timing  # the --set overrides are in the scenario too
    nominal = next(s for s in report['training'] if s['scenario'] == 'nominal')
    assert tune_objective.score_run('nominal', scenario, 4) == nominal  # the same floats


def test_the_memory_shaping_can_be_tuned_with_the_gains(tmp_path):
    """learning.* in the space goes into the gain file and back into the scenario."""
    out = tmp_path / 'run'
    assert tune.main(['--law', 'gist', '--out', str(out), '--budget', '2', '--space',
                      'q:0.1:1:log', '--space', 'learning.memory_filter_cutoff:5:50:log',
                      '--force', *SMALL]) == 0  # two candidates: worse than the start here
    report = json.loads((out / 'tune.json').read_text())
    assert report['start'] == {'q': 1.5, 'learning.memory_filter_cutoff': 0.0}
    law, tuned = gains.read_gain_file(out / 'gains.yaml', load_scenario(None, TINY))
    assert tuned.learning.memory_filter_cutoff == \
        report['best']['params']['learning.memory_filter_cutoff']
    scenario = load_scenario(out / 'tuned.yaml')
    assert scenario.learning == tuned.learning and scenario.law_gains == tuned.gains


def test_gain_files_are_validated(tmp_path):
    """A gain file holds controller.law and that law's block only, named after the law."""
    base = load_scenario(None, TINY)
    bad = tmp_path / 'pid.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    controller:\n      law: pid\n'
                   '    pid:\n      bandwidth: 20.0\n    plant:\n      k_v: 1.0\n')
    with pytest.raises(ConfigError, match=r'one law block \(and learning\); also found plant.k_v'):
        gains.read_gain_file(bad, base)
    bad.write_text('/**:\n  ros__parameters:\n    controller:\n      law: st\n'
                   '    st:\n      k1: 2.0\n')
    with pytest.raises(ConfigError, match='holds law .st.; name it st.yaml'):
        gains.tuned_gains(tmp_path, base)
    bad.unlink()
    (tmp_path / 'st.yaml').write_text('/**:\n  ros__parameters:\n    controller:\n'
                                      '      law: st\n    st:\n      k1: -2.0\n')
    with pytest.raises(ConfigError, match='st.k1'):
        gains.tuned_gains(tmp_path, base)


def test_matrix_runs_every_cell(tmp_path):
    """Every method x gain set x scenario is a cell; the tuned row uses the tuned gains."""
    tuned_dir = tmp_path / 'tuned'
    tuned_dir.mkdir()
    (tuned_dir / 'pid.yaml').write_text('/**:\n  ros__parameters:\n    controller:\n'
                                        '      law: pid\n    pid:\n      bandwidth: 20.0\n')
    out = tmp_path / 'm'
    assert compare.main(['--matrix', '--out', str(out), '--trials', '2', '--methods',
                         'pid,st', '--tuned', str(tuned_dir), '--jobs', '0', '--quiet',
                         '--set', TINY[0], '--set', TINY[1]]) == 0
    cells = json.loads((out / 'matrix.json').read_text())['cells']
    n = len(scenarios.MATRIX_SCENARIOS)
    assert [(c['method'], c['gains']) for c in cells[::n]] == [
        ('pid', 'paper'), ('pid', 'tuned'), ('st', 'paper')]
    assert len(cells) == 3 * n and all(c['status'] == 'complete' for c in cells)
    nominal = {(c['method'], c['gains']): c for c in cells if c['scenario'] == 'nominal'}
    assert nominal['pid', 'tuned']['final_rmse'] != nominal['pid', 'paper']['final_rmse']
    assert nominal['pid', 'paper']['final_maxae'] < nominal['st', 'paper']['final_maxae']
    assert (out / 'matrix.png').stat().st_size > 1000
    assert 'worst maxae' in (out / 'matrix_worst_maxae.md').read_text().lower()
    for key, error in (('worst_maxae_ex', 'e_x'), ('worst_maxae_ey', 'e_y'),
                       ('worst_error', 'the worst of e_d, e_x, e_y')):
        assert f'Worst MaxAE of {error}' in (out / f'matrix_{key}.md').read_text()
    for c in cells:  # the judge is the worst of the three errors, named
        worst = {e: c[k] for e, k in scores.SCORE_KEYS.items()}
        assert c['worst_error'] == max(worst.values()) == worst[c['judged_by']] > 0.0
    assert {c['judged_by'] for c in cells} <= {'e_d', 'e_x', 'e_y'}
    (out / 'report.md').unlink()
    assert report.main([str(out)]) == 0  # gantry-report renders a matrix folder
    text = (out / 'report.md').read_text()
    assert '![matrix](matrix.png)' in text and '| pid / tuned |' in text


def test_the_cma_es_sampler_runs_the_same_objective(tmp_path):
    """--sampler cmaes tunes too; its first candidate is the scenario's gains, as with TPE."""
    out = tmp_path / 'cma'
    assert tune.main(['--law', 'gst', '--out', str(out), '--budget', '3', '--sampler', 'cmaes',
                      *SMALL]) == 0
    report = json.loads((out / 'tune.json').read_text())
    assert report['sampler'] == 'cmaes' and report['finished_candidates'] == 3
    assert report['start'] == {'lam': 5.0, 'k1': 0.1, 'k2': 0.1, 'kc': 0.1}


def test_two_processes_share_one_study(tmp_path):
    """Two gantry-tune processes on one storage fill one study up to the budget together."""
    import subprocess
    import sys
    from pathlib import Path
    storage = f'sqlite:///{tmp_path / "shared.db"}'
    command = [str(Path(sys.prefix) / 'bin' / 'gantry-tune'), '--law', 'pid', '--budget', '8',
               '--storage', storage, '--study-name', 'shared', '--force', *SMALL]
    workers = [subprocess.Popen(command + ['--out', str(tmp_path / f'w{i}'), '--seed', str(i)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
               for i in range(2)]
    try:
        errors = [w.communicate(timeout=600)[1] for w in workers]
    finally:
        for w in workers:
            w.kill()
    assert [w.returncode for w in workers] == [0, 0], errors
    with sqlite3.connect(tmp_path / 'shared.db') as db:
        complete = db.execute("select count(*) from trials where state = 'COMPLETE'").fetchone()
    assert 8 <= complete[0] <= 9  # each stops at the budget; one may finish its last trial
    reports = [json.loads((tmp_path / f'w{i}' / 'tune.json').read_text()) for i in range(2)]
    assert all(r['study_name'] == 'shared' and r['finished_candidates'] >= 8 for r in reports)
    assert not list(tmp_path.rglob('*.lock'))


def lock_files(folder):
    """Return the lock files (and SQLite journals) left under ``folder``."""
    return [p for p in folder.rglob('*') if p.name.endswith(('.lock', '-journal', '-wal'))]


def test_a_worse_result_than_the_start_writes_no_gain_file_without_force(tmp_path, capsys):
    """Tuned worse than the start on the held-out worst case: a warning, status 3, no gains."""
    # A space that excludes the good start (30 Hz): every candidate is a poor 5-6 Hz PID.
    poor = ['--law', 'pid', '--budget', '1', '--space', 'bandwidth:5:6', *SMALL]
    out = tmp_path / 'worse'
    assert tune.main([*poor, '--out', str(out)]) == tune_study.WORSE_THAN_START == 3
    warning = capsys.readouterr().err
    report = json.loads((out / 'tune.json').read_text())
    worst = report['held_out_worst_error']
    assert worst['tuned'] > worst['start'] and report['worse_than_start']
    for side in ('start', 'tuned'):  # judged by the worst of e_d, e_x and e_y, not e_d alone
        assert worst[side] == max(max(s[k] for k in ('worst_maxae', 'worst_maxae_ex',
                                                      'worst_maxae_ey'))
                                  for s in report['evaluation'][side])
    tables = (out / 'tune.md').read_text()
    assert '| scenario | worst_error | judged_by | worst_maxae | worst_maxae_ex |' in tables
    assert '| scenario | worst_error start | worst_error tuned | judged_by tuned |' in tables
    assert f'{worst["tuned"]:.3e} m tuned vs {worst["start"]:.3e} m start' in warning
    assert 'WORSE' in warning and 'NOT written' in warning and len(warning.splitlines()) == 1
    assert not (out / 'gains.yaml').exists() and not (out / 'tuned.yaml').exists()
    assert 'were not written' in (out / 'tune.md').read_text()
    # --force writes them (same study: it continues, with nothing left to run).
    assert tune.main([*poor, '--out', str(out), '--force']) == 0
    assert 'written anyway (--force)' in capsys.readouterr().err
    assert (out / 'gains.yaml').is_file() and (out / 'tuned.yaml').is_file()
    # Without --force again: the pair just written is removed, not left to pass for a result.
    assert tune.main([*poor, '--out', str(out)]) == 3
    assert not (out / 'gains.yaml').exists()


def test_the_start_alone_is_not_worse_than_itself(tmp_path):
    """--budget 1 holds only the start: tuned == start, so the gain files are written."""
    out = tmp_path / 'start'
    assert tune.main(['--law', 'pid', '--budget', '1', '--out', str(out), *SMALL]) == 0
    report = json.loads((out / 'tune.json').read_text())
    assert report['best']['params'] == report['start'] and not report['worse_than_start']
    assert report['best']['candidate'] == 1 and report['finished_candidates'] == 1
    assert (out / 'gains.yaml').is_file()


def test_no_lock_file_is_left_on_success_failure_or_ctrl_c(tmp_path, monkeypatch):
    """The study's creation lock is the folder itself: nothing is left, however it ends."""
    args = ['--law', 'pid', '--budget', '1', *SMALL]
    ok = tmp_path / 'ok'
    assert tune.main([*args, '--out', str(ok)]) == 0
    assert (ok / 'study.db').is_file() and not lock_files(ok)
    (ok / 'study.db.lock').write_text('')  # as an older version left it: removed on continuing
    assert tune.main([*args, '--out', str(ok)]) == 0
    assert not lock_files(ok)

    def fail(*_):
        raise RuntimeError('a failing run')

    monkeypatch.setattr(tune_study, 'evaluate', fail)
    with pytest.raises(RuntimeError, match='a failing run'):
        tune.main([*args, '--out', str(tmp_path / 'failed')])
    assert (tmp_path / 'failed' / 'study.db').is_file() and not lock_files(tmp_path / 'failed')

    def ctrl_c(*_):
        raise KeyboardInterrupt

    monkeypatch.setattr(tune_study, 'evaluate', ctrl_c)
    assert tune.main([*args, '--out', str(tmp_path / 'stopped')]) == 130
    assert not lock_files(tmp_path / 'stopped')


def test_the_outputs_say_candidate_for_an_optuna_trial(tmp_path, capsys):
    """Progress, summary, tune.md and gains.yaml call a candidate a candidate."""
    out = tmp_path / 'words'
    quiet_free = [a for a in SMALL if a != '--quiet']
    assert tune.main(['--law', 'pid', '--budget', '2', '--out', str(out), *quiet_free]) == 0
    printed = capsys.readouterr().out
    assert 'candidate 1/2: objective ' in printed and ', elapsed ' in printed
    assert 'after 2 candidates' in printed and 'trial' not in printed.lower()
    text = (out / 'tune.md').read_text()
    assert '2 finished candidates (Optuna trials) of 4 experiment trials' in text
    assert 'tv_u_sum = tv_u summed over the 3 axes' in text
    assert '(candidate ' in (out / 'gains.yaml').read_text()


def parsed(*argv):
    """Return the settings gantry-tune makes of these arguments."""
    return tune.settings_from(tune.build_parser().parse_args(['--out', 'x', *argv]))


def test_a_learning_law_searches_only_its_learning_by_default():
    """Two-stage spaces: the learning parameters only, integer leads and delays, wide weights."""
    expected = {'pid_ilc': ['learning_gain', 'lead', 'q_cutoff'],
                'noilc': ['model_delay', 'input_weight', 'change_weight'],
                'gist': ['q', 'epsilon', 'learning.memory_filter_cutoff',
                         'learning.gain_decay']}
    for law, names in expected.items():
        space = {name: (low, high, log) for name, low, high, log in parsed('--law', law).space}
        assert list(space) == names
        assert not set(space) & set(two_stage.feedback_fields(law))
        joint = parsed('--law', law, '--joint').space
        assert joint == tune_objective.DEFAULT_SPACES[law]
    assert two_stage.feedback_fields('pid_ilc') == two_stage.feedback_fields('noilc') == (
        'bandwidth', 'derivative_filter', 'u_max', 'lam', 'model_mass', 'model_damping',
        'model_k_f')
    # GIST-ILC's sliding feedback is the GST law's; q, beta, epsilon are its learning.
    assert two_stage.feedback_fields('gist') == ('lam', 'k1', 'k2', 'kc', 'u_max')
    space = {name: (low, high, log) for name, low, high, log in parsed('--law', 'noilc').space}
    assert space['input_weight'][1] >= 1e5 and space['input_weight'][2]
    assert space['model_delay'] == (0, 4, False)
    # The ranges docs/tuning.md states (the two-stage table).
    assert {law: {n: (lo, hi) for n, lo, hi, _ in space}
            for law, space in two_stage.LEARNING_SPACES.items()} == {
        'pid_ilc': {'learning_gain': (0.05, 2.0), 'lead': (0, 5), 'q_cutoff': (2.0, 200.0)},
        'noilc': {'model_delay': (0, 4), 'input_weight': (1e-4, 1e6),
                  'change_weight': (1e-3, 1e5)},
        'gist': {'q': (0.01, 10.0), 'epsilon': (1e-6, 1e-2),
                 'learning.memory_filter_cutoff': (1.0, 100.0),
                 'learning.gain_decay': (0.3, 1.0)}}
    assert two_stage.integer_names('noilc') >= {'model_delay', 'learning.start_trial'}
    assert 'lead' in two_stage.integer_names('pid_ilc')
    assert 'input_weight' not in two_stage.integer_names('noilc')
    for law in ('pid', 'st', 'gst'):  # no separate feedback: tuned as one space, as before
        settings = parsed('--law', law)
        assert settings.space == tune_objective.DEFAULT_SPACES[law]
        assert type(settings) is Settings


def test_the_two_stage_options_are_checked():
    """A feedback range, a non-integer lead, --joint or --feedback where they mean nothing."""
    with pytest.raises(ConfigError, match='bandwidth: a feedback gain of pid_ilc'):
        parsed('--law', 'pid_ilc', '--space', 'bandwidth:5:80:log')
    assert parsed('--law', 'pid_ilc', '--joint', '--space', 'bandwidth:5:80:log').space == (
        ('bandwidth', 5.0, 80.0, True),)
    with pytest.raises(ConfigError, match='lead: an integer gain'):
        parsed('--law', 'pid_ilc', '--space', 'lead:0.5:3')
    with pytest.raises(ConfigError, match='--joint: law pid has no separate feedback'):
        parsed('--law', 'pid', '--joint')
    with pytest.raises(ConfigError, match='--feedback: the fixed feedback'):
        parsed('--law', 'pid', '--feedback', 'pid.yaml')
    with pytest.raises(ConfigError, match='--feedback: the fixed feedback'):
        parsed('--law', 'noilc', '--joint', '--feedback', 'pid.yaml')


class Recorder:
    """Wraps the study's evaluate: records (law, gains) of every call, then runs it."""

    def __init__(self, evaluate):
        self.calls = []
        self.evaluate = evaluate

    def __call__(self, law, gains, scenarios, trials, runner):
        self.calls.append((law, gains))
        return self.evaluate(law, gains, scenarios, trials, runner)


def pid_file(path, bandwidth):
    """Write a PID gain file of this bandwidth; return its path."""
    path.write_text('/**:\n  ros__parameters:\n    controller:\n      law: pid\n'
                    f'    pid:\n      bandwidth: {bandwidth}\n      derivative_filter: 3.0\n')
    return path


def test_the_candidates_run_on_the_feedback_file_exactly(tmp_path, monkeypatch):
    """Every candidate of a two-stage study has the feedback file's gains, bit for bit."""
    base = load_scenario(None, TINY)
    packaged = gains.read_gain_file(gains.packaged_tuned_folder() / 'pid.yaml', base)[1].gains
    own = gains.read_gain_file(pid_file(tmp_path / 'pid.yaml', 12.5), base)[1].gains
    assert packaged.bandwidth != 30.0 and own.bandwidth == 12.5  # neither is the scenario's
    for law, extra, feedback in (('pid_ilc', [], packaged),
                                 ('noilc', ['--feedback', str(tmp_path / 'pid.yaml')], own)):
        recorder = Recorder(tune_study.evaluate)
        monkeypatch.setattr(tune_study, 'evaluate', recorder)
        out = tmp_path / law
        assert tune.main(['--law', law, '--out', str(out), '--budget', '3', '--force', *extra,
                          *SMALL]) == 0
        runs = [g for called, g in recorder.calls if called == law and g is not None]
        assert len(runs) == 3 + 1  # the candidates, then the tuned gains on the held-out
        alone = [g for called, g in recorder.calls if called == 'pid']
        assert len(alone) == 1  # the feedback alone, on the held-out scenarios
        for candidate in runs + alone:
            for name in two_stage.feedback_fields(law):
                assert getattr(candidate.gains, name) == getattr(feedback, name), name
        integer = 'lead' if law == 'pid_ilc' else 'model_delay'
        assert all(isinstance(getattr(g.gains, integer), int) for g in runs)
        report = json.loads((out / 'tune.json').read_text())
        assert report['design']['kind'] == 'two-stage'
        assert report['design']['feedback']['bandwidth'] == feedback.bandwidth
        assert set(report['evaluation']) == {'start', 'tuned', 'feedback'}
        assert 'worst_error feedback alone' in (out / 'tune.md').read_text()
        written = gains.read_gain_file(out / 'gains.yaml', base)[1].gains
        assert all(getattr(written, name) == getattr(feedback, name)
                   for name in two_stage.feedback_fields(law))


def test_a_feedback_gain_set_by_hand_or_a_wrong_feedback_file_is_refused(tmp_path, capsys):
    """--set of a feedback gain would be overridden by the feedback file: refused, by name."""
    out = str(tmp_path / 'x')
    assert tune.main(['--law', 'pid_ilc', '--out', out, '--set',
                      'pid_ilc.bandwidth:=20.0']) == 2
    assert 'pid_ilc.bandwidth is a feedback gain' in capsys.readouterr().err
    st_file = tmp_path / 'st.yaml'
    st_file.write_text('/**:\n  ros__parameters:\n    controller:\n      law: st\n')
    assert tune.main(['--law', 'gist', '--out', out, '--feedback', str(st_file)]) == 2
    assert 'holds law st; the feedback of gist is a gain file of law gst' in \
        capsys.readouterr().err
    assert not (tmp_path / 'x').exists()


def test_screened_out_candidates_are_not_run_and_are_reported(tmp_path, monkeypatch, capsys):
    """A screen's rejections are not run, not in the budget, and reported apart from divergence."""
    def screen(scenario):
        lead = scenario.law_gains.lead
        return lead < 3, f'lead {lead} is 3 samples or more'

    monkeypatch.setattr(tune.two_stage, 'screen_for', lambda settings: screen)
    recorder = Recorder(tune_study.evaluate)
    monkeypatch.setattr(tune_study, 'evaluate', recorder)
    out = tmp_path / 'screened'
    loud = [a for a in SMALL if a != '--quiet']
    assert tune.main(['--law', 'pid_ilc', '--out', str(out), '--budget', '4', '--force',
                      *loud]) == 0
    report = json.loads((out / 'tune.json').read_text())
    screened = report['screened']
    assert len(screened) >= 1 and report['finished_candidates'] == 4
    assert all(s['params']['lead'] >= 3 and s['reason'] == f'lead {s["params"]["lead"]} is '
               '3 samples or more' for s in screened)
    ran = [g.gains.lead for law, g in recorder.calls if law == 'pid_ilc' and g is not None]
    assert len(ran) == 4 + 1 and max(ran) < 3  # the candidates that ran, then the tuned
    diverged = sum(1 for t in training_values(out) if t == tune_objective.DIVERGED)
    assert report['diverged_candidates'] == diverged
    with sqlite3.connect(out / 'study.db') as db:
        states = [s for (s,) in db.execute('select state from trials')]
    assert states.count('PRUNED') == len(screened) and states.count('COMPLETE') == 4
    assert f'{len(screened)} were screened out before running' in (out / 'tune.md').read_text()
    assert 'screened out, not run: lead' in capsys.readouterr().out


def training_values(out):
    """Return the objective of every finished candidate of the study in ``out``."""
    with sqlite3.connect(out / 'study.db') as db:
        return [v for (v,) in db.execute('select value from trial_values')]


def test_a_study_whose_every_candidate_is_screened_out_writes_no_gain_file(tmp_path,
                                                                             monkeypatch):
    """Nothing ran: status 4, the screened candidates in tune.json, no gain file."""
    monkeypatch.setattr(tune.two_stage, 'screen_for',
                        lambda settings: lambda scenario: (False, 'never converges'))

    def never(*_):
        raise AssertionError('a screened-out candidate ran')

    monkeypatch.setattr(tune_study, 'evaluate', never)
    out = tmp_path / 'none'
    assert tune.main(['--law', 'noilc', '--out', str(out), '--budget', '2', *SMALL]) == \
        tune_study.ALL_SCREENED == 4
    report = json.loads((out / 'tune.json').read_text())
    assert report['finished_candidates'] == 0
    assert len(report['screened']) == two_stage.SCREENED_LIMIT_FACTOR * 2
    assert {s['reason'] for s in report['screened']} == {'never converges'}
    assert not (out / 'gains.yaml').exists() and not (out / 'tuned.yaml').exists()


def test_the_convergence_screen_runs_only_designs_the_condition_accepts(tmp_path, monkeypatch,
                                                                        capsys):
    """PD-ILC candidates with a divergent condition are screened out, named with their bands."""
    recorder = Recorder(tune_study.evaluate)
    monkeypatch.setattr(tune_study, 'evaluate', recorder)
    out = tmp_path / 'screen'
    loud = [a for a in SMALL if a != '--quiet']
    assert tune.main(['--law', 'pid_ilc', '--out', str(out), '--budget', '3', '--force',
                      '--space', 'learning_gain:0.3:2.0', '--space', 'q_cutoff:5:200:log',
                      *loud]) == 0
    report = json.loads((out / 'tune.json').read_text())
    assert report['screened'], 'no candidate of this space was screened out'
    assert all(s['reason'].startswith('convergence condition: pid_ilc: |Q (1 - L PS)|')
               and ' Hz (peak ' in s['reason'] for s in report['screened'])
    ran = [g for law, g in recorder.calls if law == 'pid_ilc' and g is not None]
    base = load_scenario(None, TINY)
    assert ran and all(two_stage.convergence_screen(g.apply(base, 'pid_ilc'))[0] for g in ran)
    assert 'screened out, not run: convergence condition: pid_ilc' in capsys.readouterr().out
    assert two_stage.screen_for(types.SimpleNamespace(law='gist')) is None  # not covered
