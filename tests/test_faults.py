"""
Faults injected into the running multi-process graph, and what must follow.

- A controller killed mid-trial: the plant aborts within its watchdog with zero force,
  the trial's memory is not stored, the respawned controller joins, the trial is run
  again, and the final summary equals an uninterrupted run's bit for bit.
- The plant killed mid-trial: with respawn, the new plant is told from the old one and
  the trial is run again, bit for bit; without, the run ends with the reason.
- The manager killed during or between trials: a restart on the same folder resumes at
  the next unfinished trial, and the finished summary equals an uninterrupted run's.
- SIGTERM to gantry-experiment mid-trial: every node of the run is gone once it exits
  (its stop escalates to SIGKILL within 3 x STOP_GRACE).

Each test watches the graph through its own subscriber (trial and sample numbers) and
waits on those conditions with deadlines derived from the configured timeouts; every
process is stopped on every way out of the test.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gantry_common import interface as api
from graph_harness import (GraphRun, Watcher, assert_same_iterations, deadline, run_deadline,
                           run_processes_of)
from gantry_experiments.cli import experiment as cli
from gantry_experiments.bags.read import bag_info
from ilc_core import results
from ilc_core.memory import memory_file_name
from ilc_core.scenario_file import default_scenario_path
from gantry_experiments.runner.graph import COMPOSED_NODE
from gantry_experiments.runner.supervisor import STOP_GRACE, GraphError, run_graph

pytestmark = pytest.mark.graph

TRIALS = 5
KILL_AT_SAMPLE = 400


@pytest.fixture(scope='module')
def uninterrupted(tmp_path_factory) -> list:
    """The iterations of an uninterrupted run (offline: the same numbers as the graph)."""
    out = tmp_path_factory.mktemp('reference') / 'run'
    assert cli.main(['--backend', 'offline', '--trials', str(TRIALS), '--out', str(out),
                     '--quiet']) == 0
    return results.load_summary(out)['iterations']


def aborts_of(out: Path, trial: int) -> list[dict]:
    """Return the aborted attempts of one trial listed in summary.json."""
    return [a for a in results.load_summary(out)['aborted_attempts'] if a['trial'] == trial]


def test_killed_controller_is_respawned_and_the_trial_rerun(ros, domain_id, tmp_path,
                                                            uninterrupted):
    """SIGKILL a controller in trial 2: abort, no memory stored, rerun, same numbers."""
    watcher = Watcher(ros())
    out = tmp_path / 'run'
    with GraphRun(out, domain_id, TRIALS, respawn=True) as run:
        trial = watcher.wait_for_sample(2, KILL_AT_SAMPLE, TRIALS - 1)
        run.kill(api.controller_node('x2'))
        watcher.harness.spin_until(lambda: aborts_of(out, trial) or run.finished_at,
                                   run.join_deadline(), 'the abort to be recorded')
        # The kill's abort (a spurious, recovered abort elsewhere would not fail the test).
        aborted = aborts_of(out, trial)
        assert 'no command from x2' in aborted[0]['reason']
        assert 'zero force' in aborted[0]['reason']
        # the trial is not stored...
        assert len(results.load_summary(out)['iterations']) == trial - 1
        assert not (out / results.MEMORY_DIR / memory_file_name(trial + 1)).exists()
        assert run.join() == 0
    summary = results.load_summary(out)
    assert summary['status'] == 'complete'
    assert_same_iterations(summary['iterations'], uninterrupted)


def test_killed_plant_is_respawned_and_the_trial_rerun(ros, domain_id, tmp_path,
                                                       uninterrupted):
    """SIGKILL the plant at sample 400 of trial 2: a new plant, the trial rerun, same numbers."""
    watcher = Watcher(ros())
    out = tmp_path / 'run'
    with GraphRun(out, domain_id, TRIALS, respawn=True) as run:
        trial = watcher.wait_for_sample(2, KILL_AT_SAMPLE, TRIALS - 1)
        run.kill(api.PLANT_NODE)
        assert run.join() == 0
    summary = results.load_summary(out)
    assert summary['status'] == 'complete', summary.get('reason')
    aborted = aborts_of(out, trial)
    assert aborted, summary['aborted_attempts']
    assert ('plant was restarted' in aborted[0]['reason']
            or f'plant {api.PLANT_NODE} left' in aborted[0]['reason']), aborted
    assert_same_iterations(summary['iterations'], uninterrupted)
    assert 'gantry_sim exited with status -9; restarting it' in run.console_path.read_text() \
        or 'respawn 1 of' in (out / 'logs' / f'{api.PLANT_NODE}.log').read_text()


def test_the_killed_process_of_the_composed_controllers_is_respawned(ros, domain_id, tmp_path,
                                                                     uninterrupted):
    """SIGKILL the one process of the three controllers in trial 2: all three restarted, rerun."""
    watcher = Watcher(ros())
    out = tmp_path / 'run'
    with GraphRun(out, domain_id, TRIALS, respawn=True, composed=True) as run:
        assert set(run.procs) <= {api.PLANT_NODE, COMPOSED_NODE, api.MANAGER_NODE}
        trial = watcher.wait_for_sample(2, KILL_AT_SAMPLE, TRIALS - 1)
        run.kill(COMPOSED_NODE)
        assert run.join() == 0
    summary = results.load_summary(out)
    assert summary['status'] == 'complete', summary.get('reason')
    assert aborts_of(out, trial), summary['aborted_attempts']
    assert_same_iterations(summary['iterations'], uninterrupted)
    assert 'respawn 1 of' in (out / 'logs' / f'{COMPOSED_NODE}.log').read_text()


def test_killed_plant_without_respawn_ends_the_run_with_the_reason(ros, domain_id, tmp_path):
    """SIGKILL the plant mid-trial without respawn: the run stops, naming the node."""
    watcher = Watcher(ros())
    out = tmp_path / 'run'
    with GraphRun(out, domain_id, TRIALS, respawn=False) as run:
        trial = watcher.wait_for_sample(2, KILL_AT_SAMPLE, TRIALS - 1)
        killed_at = run.kill(api.PLANT_NODE)
        with pytest.raises(GraphError, match=f'node {api.PLANT_NODE} exited with status -9'):
            run.join()
        # Seen by the supervisor, then every other process stopped.
        assert killed_at <= run.report.node_exit_seen_at <= run.finished_at
    assert len(results.load_summary(out)['iterations']) < trial
    assert not (out / results.SERIES_DIR / results.series_file_name(trial)).exists()
    assert not (out / results.MEMORY_DIR / memory_file_name(trial + 1)).exists()


@pytest.mark.parametrize('moment', ['during', 'between'])
def test_killed_manager_resumes_on_the_same_folder(ros, domain_id, tmp_path, uninterrupted,
                                                   moment):
    """SIGKILL the manager; a restart with resume completes the run with the same numbers."""
    watcher = Watcher(ros())
    out = tmp_path / 'run'
    with GraphRun(out, domain_id, TRIALS, bags='mcap') as run:
        if moment == 'during':
            watcher.wait_for_sample(2, KILL_AT_SAMPLE, TRIALS - 1)
        else:
            watcher.harness.spin_until(
                lambda: (out / results.SUMMARY).exists()
                and len(results.load_summary(out)['iterations']) >= 2,
                run_deadline(2), 'two finished trials')
        run.kill(api.MANAGER_NODE)
        assert run.join() != 0
    done = len(results.load_summary(out)['iterations'])
    assert results.load_summary(out)['status'] == 'running'  # killed: no chance to write anything
    # Every completed trial's bag is readable (the open trial's, if any, is removed on
    # resume: a bag is written just before its trial's commit).
    for trial in range(1, done + 1):
        assert bag_info(out / results.BAGS_DIR / results.bag_name(trial))['message_count'] > 0
    assert run_graph(default_scenario_path(), [], TRIALS, out, 'one_process', domain_id=domain_id,
                     bag_storage='mcap', resume=True) == 0
    summary = results.load_summary(out)
    assert summary['status'] == 'complete'
    assert summary['resumed_at'] == [done + 1]
    assert_same_iterations(summary['iterations'], uninterrupted)
    for trial in range(1, TRIALS + 1):
        bag = out / results.BAGS_DIR / results.bag_name(trial)
        assert bag_info(bag)['topics'][api.JOINT_STATES]['count'] == 1500
    assert not list((out / results.BAGS_DIR).glob('*.partial'))


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGHUP])
def test_a_terminated_experiment_leaves_no_process(ros, domain_id, tmp_path, sig):
    """SIGTERM (or SIGHUP) to gantry-experiment mid-trial: it exits, and every node is gone."""
    watcher = Watcher(ros())
    out = tmp_path / 'run'
    command = [str(Path(sys.prefix) / 'bin' / 'gantry-experiment'), '--trials', str(TRIALS),
               '--out', str(out), '--domain-id', str(domain_id), '--bag-storage', 'none']
    experiment = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True, start_new_session=True)
    try:
        watcher.wait_for_sample(1, KILL_AT_SAMPLE, TRIALS - 1)
        assert len(run_processes_of(domain_id)) == 5
        experiment.send_signal(sig)
        # Its stop escalates SIGINT, SIGTERM, SIGKILL, STOP_GRACE apart.
        _, stderr = experiment.communicate(timeout=deadline(3 * STOP_GRACE))
        ended = time.monotonic()
        while run_processes_of(domain_id) and time.monotonic() - ended < deadline(STOP_GRACE):
            time.sleep(0.05)
        assert run_processes_of(domain_id) == []
        assert experiment.returncode == 128 + sig, stderr
        assert f'stopped by {sig.name}' in stderr
    finally:
        if experiment.poll() is None:
            experiment.kill()
            experiment.wait()
        for pid in run_processes_of(domain_id):  # never leave one behind, even on failure
            try:
                os.killpg(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def test_the_console_names_the_reason_of_a_failed_run(domain_id, tmp_path):
    """A manager that fails (a corrupted memory on resume) has its reason on the console."""
    out = tmp_path / 'run'
    assert cli.main(['--backend', 'offline', '--trials', '2', '--out', str(out), '--quiet',
                     '--set', 'samples_per_trial:=50', '--set',
                     'timing.allow_short_trial:=true']) == 0
    summary = results.load_summary(out)
    summary['iterations'].pop()
    summary['status'] = 'running'
    (out / results.SUMMARY).write_text(json.dumps(summary))
    memory = out / results.MEMORY_DIR / memory_file_name(2)
    memory.write_text(memory.read_text().replace('"trial": 2', '"trial": 3'))
    done = subprocess.run(
        [str(Path(sys.prefix) / 'bin' / 'gantry-experiment'), '--trials', '2', '--out',
         str(out), '--resume', '--domain-id', str(domain_id), '--set', 'samples_per_trial:=50',
         '--set', 'timing.allow_short_trial:=true'],
        capture_output=True, text=True, timeout=run_deadline(1) + deadline(3 * STOP_GRACE))
    assert done.returncode != 0
    line = [x for x in done.stderr.splitlines() if 'the graph failed' in x]
    assert line and memory_file_name(2) in line[0], done.stderr
    assert 'no reason given' not in line[0]

