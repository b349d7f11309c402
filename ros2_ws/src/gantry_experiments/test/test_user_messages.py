"""
Messages that point at the user's own mistake: each one as the tools print it.

An override names itself (not the packaged file), an unknown name gets the closest names,
a single ``=`` gets the syntax, a block of another law is refused where one law runs,
gantry-compare names the unknown method, and no third-party warning reaches the console.
"""

import json
import re
import subprocess
import sys

import pytest
import yaml

from gantry_common.spec import ConfigError
from gantry_experiments.cli import compare, experiment, sweep, tune
from gantry_experiments.tune import notes
from ilc_core import results
from ilc_core.scenario_file import (SHARED_BLOCK, default_scenario_path, load_scenario,
                                    parse_override)

TINY = ['--set', 'samples_per_trial:=50', '--set', 'timing.allow_short_trial:=true']


def refusal(main, argv, capsys):
    """Return what ``main(argv)`` printed on stderr, checking it refused (status 2)."""
    assert main(argv) == 2
    return capsys.readouterr().err.strip()


def offline(tmp_path, *more):
    """Return gantry-experiment arguments for a tiny offline run into a new folder."""
    return ['--backend', 'offline', '--trials', '1', '--quiet', '--out',
            str(tmp_path / 'run'), *TINY, *more]


def copy_of_scenario(tmp_path, edit=None):
    """Write the packaged scenario (with ``edit(params)`` applied) as a user's --config."""
    tree = yaml.safe_load(default_scenario_path().read_text())
    if edit is not None:
        edit(tree[SHARED_BLOCK]['ros__parameters'])
    path = tmp_path / 'mine.yaml'
    path.write_text(yaml.safe_dump(tree))
    return path


def test_a_failing_override_names_itself_not_the_packaged_file(tmp_path, capsys):
    """--set sample_time:=-0.001 is the user's text; the packaged file is not blamed."""
    err = refusal(experiment.main, offline(tmp_path, '--set', 'sample_time:=-0.001'), capsys)
    assert err.startswith('gantry-experiment: --set sample_time:=-0.001: sample_time = '
                          '-0.001: must be > 0.0')
    assert 'experiment.yaml' not in err
    err = refusal(experiment.main, offline(
        tmp_path, '--set', 'plant.coulomb_friction:=[1.0, -1.0, 2.0]'), capsys)
    assert '--set plant.coulomb_friction:=[1.0, -1.0, 2.0]: plant.coulomb_friction[1]' in err


def test_a_bad_value_in_the_users_file_names_that_file(tmp_path, capsys):
    """A bad value in a --config file names the file (the overrides did nothing wrong)."""
    path = copy_of_scenario(tmp_path, lambda p: p['plant'].update(k_v=-1.0))
    err = refusal(experiment.main, offline(tmp_path, '--config', str(path)), capsys)
    assert err.startswith(f'gantry-experiment: {path}: plant.k_v = -1.0: must be')


def test_a_trial_shorter_than_the_move_and_its_settle_is_refused(tmp_path, capsys):
    """
    Halving Ts alone halves the trial (N stays 1500): refused, naming Ts, N and the move.

    0.0005 s x 1500 = 0.75 s < 1.0 s x 1.1; N = 2200 reaches 1.1 s exactly and runs, and so
    does the short trial when timing.allow_short_trial says it is meant.
    """
    argv = ['--backend', 'offline', '--trials', '1', '--quiet', '--out', str(tmp_path / 'a'),
            '--set', 'sample_time:=0.0005']
    err = refusal(experiment.main, argv, capsys)
    assert err == ('gantry-experiment: --set sample_time:=0.0005: samples_per_trial = 1500 '
                   'at sample_time = 0.0005 s is a 0.75 s trial, shorter than the move '
                   '(reference.move_time = 1.0 s) and a settle of 0.1 s: set '
                   'samples_per_trial to at least 2200, or timing.allow_short_trial:=true '
                   'to run only its first 0.75 s')
    assert load_scenario(None, ['sample_time:=0.0005', 'samples_per_trial:=2200']) \
        .timing.duration == pytest.approx(1.1)
    with pytest.raises(ConfigError, match='at least 2200'):
        load_scenario(None, ['sample_time:=0.0005', 'samples_per_trial:=2199'])
    with pytest.raises(ConfigError, match=r'--set reference.move_time:=2.0: samples_per_trial '
                       r'= 1500 at sample_time = 0.001 s is a 1.5 s trial.*at least 2200'):
        load_scenario(None, ['reference.move_time:=2.0'])
    assert load_scenario(None, ['sample_time:=0.0005', 'timing.allow_short_trial:=true']) \
        .timing.duration == 0.75


def test_a_packaged_tuned_gain_file_runs_as_it_is(tmp_path, capsys):
    """
    --config tuned/pid.yaml layers the tuned law and gains on the packaged scenario; the
    results folder says where each value came from.
    """
    tuned = default_scenario_path().parent / 'tuned' / 'pid.yaml'
    out = tmp_path / 'run'
    assert experiment.main(['--backend', 'offline', '--trials', '1', '--quiet', '--out',
                            str(out), *TINY, '--config', str(tuned), '--set',
                            'controller.law:=pid']) == 0
    summary = results.load_summary(out)
    file_values = yaml.safe_load(tuned.read_text())[SHARED_BLOCK]['ros__parameters']
    assert summary['config']['pid'] == file_values['pid']
    sources = json.loads((out / results.SOURCES).read_text())
    assert sources['pid.bandwidth'] == str(tuned)
    assert sources['controller.law'] == '--set controller.law:=pid'
    assert sources['samples_per_trial'] == '--set samples_per_trial:=50'
    assert sources['plant.k_v'] == 'experiment.yaml (packaged)'
    # Its own law is named in the file: --set controller.law is not needed, and the tuned
    # block under another law is refused as every block of another law is.
    assert experiment.main(['--backend', 'offline', '--trials', '1', '--quiet', '--out',
                            str(tmp_path / 'b'), *TINY, '--config', str(tuned)]) == 0
    err = refusal(experiment.main, ['--backend', 'offline', '--trials', '1', '--quiet',
                                    '--out', str(tmp_path / 'c'), *TINY, '--config',
                                    str(tuned), '--set', 'controller.law:=gist'], capsys)
    assert f'{tuned}: pid.' in err and 'read by law pid, but controller.law is gist' in err


def test_an_unknown_name_gets_the_closest_names(tmp_path, capsys):
    """controller.k11 -> did you mean controller.k1?, and where to list every name."""
    err = refusal(experiment.main, offline(tmp_path, '--set', 'controller.k11:=0.2'), capsys)
    assert err == ('gantry-experiment: unknown parameter controller.k11 (--set '
                   'controller.k11:=0.2); did you mean controller.k1? (gantry-params lists '
                   'every parameter)')
    with pytest.raises(ConfigError, match='did you mean plant.k_v'):
        load_scenario(None, ['plant.kv:=1.0'])
    with pytest.raises(ConfigError, match=r'did you mean controller.k1 or st.k1 or gst.k1\?'):
        load_scenario(None, ['k1:=0.2'])


def test_a_single_equals_sign_is_refused_with_the_syntax(tmp_path, capsys):
    """k1=0.2 is refused with NAME:=VALUE and the name it most likely means."""
    err = refusal(experiment.main, offline(tmp_path, '--set', 'k1=0.2'), capsys)
    assert err == ('gantry-experiment: --set k1=0.2: use NAME:=VALUE, e.g. --set '
                   'controller.k1:=0.2')
    with pytest.raises(ConfigError, match='e.g. --set plant.k_v:=4000.0'):
        parse_override('plant.k_v=4000.0')


def test_a_value_may_hold_an_equals_sign_after_the_separator():
    """Only the first := separates: the value keeps its = (and its :=)."""
    assert parse_override('timing.mode:=a=b') == ('timing.mode', 'a=b')
    assert parse_override('timing.mode:=a:=b') == ('timing.mode', 'a:=b')


def test_a_block_of_another_law_is_refused_where_one_law_runs(tmp_path, capsys):
    """st.k1 under gist changes nothing: gantry-experiment names the law that reads it."""
    err = refusal(experiment.main, offline(tmp_path, '--set', 'st.k1:=0.3'), capsys)
    assert err == ('gantry-experiment: --set st.k1:=0.3: st.k1 is read by law st, but '
                   'controller.law is gist; add --set controller.law:=st or drop it')
    err = refusal(experiment.main, offline(tmp_path, '--set', 'controller.law:=st',
                                           '--set', 'learning.gain_decay:=0.5'), capsys)
    assert ('learning.gain_decay is read by the laws gist, pid_ilc, noilc, but controller.law '
            'is st; add --set controller.law:=gist (or another of them) or drop it') in err
    mine = copy_of_scenario(tmp_path, lambda p: p['pid'].update(bandwidth=40.0))
    err = refusal(experiment.main, offline(tmp_path, '--config', str(mine)), capsys)
    assert err.startswith(f'gantry-experiment: {mine}: pid.bandwidth is read by law pid')


def test_the_law_s_own_block_and_a_copy_of_the_packaged_file_load(tmp_path, capsys):
    """The packaged file holds every law's block: a copy of it, and st under st, still run."""
    mine = copy_of_scenario(tmp_path)
    assert experiment.main(offline(tmp_path, '--config', str(mine), '--set',
                                   'controller.law:=st', '--set', 'st.k1:=0.3')) == 0
    assert 'results:' in capsys.readouterr().out


def test_gantry_tune_and_sweep_check_the_law_they_run(tmp_path, capsys):
    """gantry-tune: against --law; gantry-sweep: against the law of --method."""
    err = refusal(tune.main, ['--law', 'pid', '--out', str(tmp_path / 't'), '--set',
                              'controller.k1:=0.2'], capsys)
    assert err == ('gantry-tune: --set controller.k1:=0.2: controller.k1 is read by law '
                   'gist, but --law is pid; add --law gist or drop it')
    err = refusal(sweep.main, ['--out', str(tmp_path / 's'), '--set', 'pid.bandwidth:=40'],
                  capsys)
    assert err == ('gantry-sweep: --set pid.bandwidth:=40: pid.bandwidth is read by law pid, '
                   'but --method gist_ilc runs law gist; add --method pid or drop it')
    err = refusal(sweep.main, ['--out', str(tmp_path / 's'), '--method', 'pid',
                               '--set', 'controller.q:=1'], capsys)
    assert err.endswith('add --method gist_ilc or drop it')


def test_gantry_compare_takes_every_laws_block(tmp_path, capsys):
    """gantry-compare runs several laws from one scenario: st.k1 there is not refused."""
    assert compare.main(['--out', str(tmp_path / 'c'), '--methods', 'st', '--trials', '1',
                         '--jobs', '0', '--quiet', '--no-figures', *TINY,
                         '--set', 'st.k1:=0.3']) == 0


def test_gantry_compare_names_the_unknown_method(tmp_path, capsys):
    """--methods pid,foo names foo and the known methods."""
    err = refusal(compare.main, ['--out', str(tmp_path / 'c'), '--methods', 'pid,foo'], capsys)
    assert err.startswith('gantry-compare: unknown method foo; known: pid, st, gst, ')
    err = refusal(compare.main, ['--out', str(tmp_path / 'c'), '--trials', '0'], capsys)
    assert err == 'gantry-compare: need --trials >= 1'


def test_gantry_tune_turns_optunas_warnings_into_notes(tmp_path):
    """A study of one candidate: Optuna's importance UserWarning is one note of ours."""
    done = subprocess.run(
        [sys.executable, '-m', 'gantry_experiments.cli.tune', '--law', 'pid', '--out',
         str(tmp_path / 'tune'), '--budget', '1', '--trials', '2', '--training-draws', '1',
         '--evaluation-draws', '1', '--jobs', '0', '--set', 'samples_per_trial:=300', '--set',
         'timing.allow_short_trial:=true'],
        capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert 'Warning' not in done.stderr + done.stdout, done.stderr
    assert done.stderr.strip() == f'gantry-tune: note: {notes.IMPORTANCE_NOTE}'


def test_only_the_known_warnings_are_rerouted():
    """ExperimentalWarning is dropped, the importance ones are notes, others pass as they are."""
    assert notes.note_for('plot_optimization_history is experimental (supported from v2.2.0).'
                          ' The interface can change in the future.') == ''
    assert notes.note_for('Some regimes for parameter `bandwidth` have less than 2 trials. '
                          'The importance of the parameter may be inaccurate.') == (
        'importance.png: the importance of bandwidth is rough (fewer than 2 candidates in a '
        'regime)')
    assert notes.note_for('something else') is None


def test_use_sim_time_goes_to_every_node_of_the_graph_only(tmp_path, capsys, monkeypatch):
    """--use-sim-time adds use_sim_time:=true to the nodes' overrides; offline refuses it."""
    err = refusal(experiment.main, offline(tmp_path, '--use-sim-time'), capsys)
    assert err.startswith('gantry-experiment: --use-sim-time: the offline backend has no nodes')
    given = {}

    def run_graph(params_file, overrides, trials, out, *args, **kwargs):
        given['overrides'] = list(overrides)
        out.mkdir()  # as the graph's run does
        return 0

    monkeypatch.setattr(experiment, 'run_graph', run_graph)
    out = tmp_path / 'graph'
    assert experiment.main(['--trials', '1', '--quiet', '--out', str(out), *TINY,
                            '--use-sim-time']) == 0
    assert given['overrides'] == [*TINY[1::2], 'use_sim_time:=true']
    assert experiment.main(['--trials', '1', '--quiet', '--out', str(tmp_path / 'plain'),
                            *TINY]) == 0
    assert given['overrides'] == TINY[1::2]


def test_a_saturation_above_the_plants_current_limit_is_warned_of(tmp_path, capsys):
    """controller.u_max:=1e9 above plant.current_limit (10 A): the run warns, and still runs."""
    assert experiment.main(offline(tmp_path, '--set', 'controller.u_max:=1e9')) == 0
    assert capsys.readouterr().err == (
        'gantry-experiment: warning: controller.u_max = 1000000000.0 A is above '
        'plant.current_limit = 10.0 A: a command beyond the limit trips the trial instead of '
        'saturating (set controller.u_max to at most 10.0)\n')
    (tmp_path / 'equal').mkdir()
    assert experiment.main(offline(tmp_path / 'equal', '--set', 'controller.u_max:=10.0')) == 0
    assert capsys.readouterr().err == ''


def test_the_usage_line_says_a_run_needs_out():
    """--out is required unless --list-params: the usage shows both forms, --out unbracketed."""
    usage = experiment.build_parser().format_usage()
    first, second = usage.splitlines()
    assert first.startswith('usage: gantry-experiment --out DIR ') and '[--out' not in usage
    assert second.strip().startswith('gantry-experiment --list-params')
    assert max(len(line) for line in usage.splitlines()) <= 99


@pytest.mark.parametrize('tool', [experiment, compare, sweep, tune])
def test_each_tool_states_its_trials_default(tool):
    """--trials defaults differ by tool (8, 20, 10, 10): each help states its own."""
    action = next(a for a in tool.build_parser()._actions if '--trials' in a.option_strings)
    # gantry-compare's default depends on --matrix: None in the parser, resolved in main.
    default = tool.COMPARE_TRIALS if action.default is None else action.default
    assert f'(default {default}' in action.help


def test_realtime_sets_the_parameter_and_lock_step_ignores_it(tmp_path):
    """--realtime is timing.realtime:=true; a lock-step run gives the same numbers with it."""
    plain, realtime = tmp_path / 'plain', tmp_path / 'realtime'
    assert experiment.main(['--backend', 'offline', '--trials', '2', '--quiet', '--out',
                            str(plain), *TINY]) == 0
    assert experiment.main(['--backend', 'offline', '--trials', '2', '--quiet', '--out',
                            str(realtime), *TINY, '--realtime']) == 0
    first, second = (results.load_summary(folder)
                     for folder in (plain, realtime))
    assert first['config']['timing']['realtime'] is False
    assert second['config']['timing']['realtime'] is True
    assert second['iterations'] == first['iterations']  # floats compared exactly


def test_a_learning_design_that_violates_its_convergence_condition_is_warned_of(tmp_path,
                                                                                capsys):
    """PD-ILC with a 200 Hz Q: a warning before the run names the bands in Hz; 8 Hz: none."""
    design = ['--set', 'controller.law:=pid_ilc', '--set', 'pid_ilc.bandwidth:=7.8', '--set',
              'pid_ilc.derivative_filter:=2.0', '--set', 'pid_ilc.lead:=2']
    assert experiment.main(offline(tmp_path, *design, '--set', 'pid_ilc.q_cutoff:=200.0')) == 0
    lines = [line for line in capsys.readouterr().err.splitlines() if 'convergence' in line]
    assert len(lines) == 2, lines  # on the design model and on the scenario's plant
    assert all(line.startswith('gantry-experiment: warning: the learning design violates its '
                               'convergence condition: pid_ilc') for line in lines)
    assert 'on the design model' in lines[0] and "on the scenario's plant" in lines[1]
    assert all(re.search(r'>= 1 in [XY]\d? \d+(\.\d+)?-\d+(\.\d+)? Hz', line) for line in lines)
    (tmp_path / 'b').mkdir()
    assert experiment.main(offline(tmp_path / 'b', *design, '--set',
                                   'pid_ilc.q_cutoff:=8.0')) == 0
    assert 'convergence' not in capsys.readouterr().err
