"""
Recovery of the multi-process graph: stalled nodes, nodes killed at every phase of a trial,
and a full disk. Each case ends with the same numbers as an uninterrupted run, or with the
true reason.

- A plant or a controller stopped (SIGSTOP) past the command timeout and continued
  (SIGCONT) before the reset deadline: the attempt is aborted and run again, and the
  stale node catches up instead of refusing the manager's reset.
- A node stopped past the reset deadline: with respawn it is killed and replaced; without,
  the run fails with a reason that names it.
- A plant or a controller killed (SIGKILL) under respawn between trials, during the reset,
  at the start, mid-trial and while the records are collected; the manager's fault
  injection (``fault_pause_at``) holds it at each phase, so each kill lands where it says.
- A results folder on a full disk (a small tmpfs as root, an injected ENOSPC otherwise):
  the run stops with the OS error and the path, nothing stored is damaged, and a resume
  after the space is freed finishes with the same numbers.

Every wait is on an event (a console line, a sample, a summary entry) with a deadline from
the configured timeouts times the slow-machine margin; every process is stopped on every
way out.
"""

import errno
import json
import os
import re
import shutil
import signal
import subprocess
from pathlib import Path

import pytest

from gantry_common import interface as api
from graph_harness import GraphRun, Watcher, assert_same_iterations
from gantry_experiments.cli import experiment as cli
from gantry_experiments.bags.read import bag_info
from ilc_core import results
from ilc_core.memory import memory_file_name
from ilc_core.scenario_file import default_scenario_path
from gantry_experiments.runner.graph import COMPOSED_NODE
from gantry_experiments.runner.supervisor import RunReport, run_graph

pytestmark = pytest.mark.graph

TRIALS = 3
SHORT = ['samples_per_trial:=300', 'timing.allow_short_trial:=true']
"""0.3 s trials: the faults, not the trials, take the time."""
STALL_AT = (2, 100)
"""The trial and sample at which a node is stopped: early in a default (1500-sample)
trial, so that the stall lands in it even when the test's view lags the graph."""
KILL_AT = 150
"""The sample at which a node is killed mid-trial (where in the trial does not matter)."""
QUICK_STALL = ['-p', f'{api.MANAGER_NODE}:service_timeout:=4.0']
"""The manager's reset deadline for the long-stall cases (a live node answers in ms); named
for the manager, since the scenario file's block for it outranks a plain ``-p``."""


def offline_iterations(tmp_path_factory, trials: int, overrides=SHORT) -> list:
    """Return the iterations of an uninterrupted run (offline: the graph's numbers)."""
    out = tmp_path_factory.mktemp('reference') / 'run'
    overrides = [item for o in overrides for item in ('--set', o)]
    assert cli.main(['--backend', 'offline', '--trials', str(trials), '--out', str(out),
                     '--quiet', *overrides]) == 0
    return results.load_summary(out)['iterations']


@pytest.fixture(scope='module')
def uninterrupted(tmp_path_factory) -> list:
    """The iterations of an uninterrupted run of TRIALS short trials."""
    return offline_iterations(tmp_path_factory, TRIALS)


@pytest.fixture(scope='module')
def uninterrupted_default(tmp_path_factory) -> list:
    """The iterations of an uninterrupted run of TRIALS default trials."""
    return offline_iterations(tmp_path_factory, TRIALS, overrides=())


@pytest.fixture(scope='module')
def uninterrupted_six(tmp_path_factory) -> list:
    """The iterations of an uninterrupted run of six default trials."""
    return offline_iterations(tmp_path_factory, 6, overrides=())


def aborts_of(out: Path, trial: int) -> list[dict]:
    """Return the aborted attempts of one trial listed in summary.json."""
    if not (out / results.SUMMARY).exists():
        return []
    return [a for a in results.load_summary(out)['aborted_attempts'] if a['trial'] == trial]


NODES = {'plant': api.PLANT_NODE, 'controller': api.controller_node('x2')}
ABORT_OF_A_STALL = {'plant': f'the plant {api.PLANT_NODE} left \\d+ status requests '
                             'unanswered',
                    'controller': r'no command from (\w+, )*x2\b'}
"""The abort a stall causes (under load the other controllers may be late for it too)."""


@pytest.mark.parametrize('which', sorted(NODES))
def test_a_stall_shorter_than_the_reset_deadline_is_recovered(ros, domain_id, tmp_path,
                                                              uninterrupted_default, which):
    """SIGSTOP past the command timeout, SIGCONT before the reset deadline: same numbers."""
    watcher = Watcher(ros())
    out = tmp_path / 'run'
    with GraphRun(out, domain_id, TRIALS) as run:
        trial = watcher.wait_for_sample(*STALL_AT, TRIALS - 1)
        run.signal(NODES[which], signal.SIGSTOP)
        try:
            watcher.harness.spin_until(lambda: aborts_of(out, trial) or run.finished_at,
                                       run.join_deadline(), 'the stall to abort the attempt')
        finally:
            run.signal(NODES[which], signal.SIGCONT)
        assert run.join() == 0, run.report.failure
    summary = results.load_summary(out)
    assert summary['status'] == 'complete'
    assert re.search(ABORT_OF_A_STALL[which], aborts_of(out, trial)[0]['reason'])
    assert_same_iterations(summary['iterations'], uninterrupted_default)
    assert not run.report.restarted  # nothing was killed: the stale node caught up


@pytest.mark.parametrize('which', [*sorted(NODES), 'composed'])
def test_a_stall_past_the_reset_deadline_with_respawn_replaces_the_node(
        ros, domain_id, tmp_path, uninterrupted_default, which):
    """A node stopped for good: reported stalled, killed, restarted; same numbers.

    ``composed``: the process of the three controllers (``--layout composed``) is stopped; the
    manager names one of its nodes, and the supervisor restarts the process.
    """
    watcher = Watcher(ros())
    out = tmp_path / 'run'
    process = COMPOSED_NODE if which == 'composed' else NODES[which]
    with GraphRun(out, domain_id, TRIALS, respawn=True, manager_args=QUICK_STALL,
                  recoveries=2, composed=which == 'composed') as run:
        watcher.wait_for_sample(*STALL_AT, TRIALS - 1)
        run.signal(process, signal.SIGSTOP)  # never continued: the supervisor kills it
        assert run.join() == 0, run.report.failure
    summary = results.load_summary(out)
    assert summary['status'] == 'complete', summary.get('reason')
    assert_same_iterations(summary['iterations'], uninterrupted_default)
    assert run.report.restarted[0] == f'{process}: stalled', run.report.restarted
    named = [api.controller_node(axis) for axis in api.AXES] if which == 'composed' \
        else [NODES[which]]
    assert any(f'{api.MANAGER_STALL_PREFIX}{node} ' in run.console_text() for node in named)


def test_a_stall_past_the_reset_deadline_without_respawn_names_the_node(ros, domain_id,
                                                                        tmp_path):
    """Without respawn the run fails, and the reason names the stalled node and the time."""
    watcher = Watcher(ros())
    out = tmp_path / 'run'
    with GraphRun(out, domain_id, TRIALS, overrides=SHORT, manager_args=QUICK_STALL) as run:
        watcher.wait_for_sample(2, KILL_AT, TRIALS - 1)
        run.signal(NODES['controller'], signal.SIGSTOP)
        try:
            assert run.join() == 1
        finally:
            run.signal(NODES['controller'], signal.SIGCONT)
    reason = run.report.failure
    # The reset of the attempt after the abort (or, had the stall come after the trial's
    # last command, of the next trial).
    assert re.fullmatch(r'controller x2 did not answer the reset of trial [23] attempt [12] '
                        r'for 4\.\d s \(stalled or overloaded(; its reset service is not '
                        r'available)?\)', reason), reason
    summary = results.load_summary(out)
    assert summary['status'] == 'failed' and summary['reason'] == reason


PHASES = (('announce', 2), ('reset', 3), ('start', 4), ('records', 5))
"""The held phases and their trials; mid-trial is trial 6, at sample 150 of 1500 (a default
trial: the test's view of the graph may lag it by a second on a loaded machine, and the kill
must still land inside the trial)."""


@pytest.mark.parametrize('which', sorted(NODES))
def test_a_node_killed_at_every_phase_is_replaced_and_the_numbers_hold(
        ros, domain_id, tmp_path, uninterrupted_six, which):
    """SIGKILL at each phase of a trial under respawn: the run ends as an uninterrupted one."""
    watcher = Watcher(ros())
    out = tmp_path / 'run'
    pauses = ','.join(f'{phase}:{trial}' for phase, trial in PHASES)
    with GraphRun(out, domain_id, 6, respawn=True,
                  manager_args=['-p', f'fault_pause_at:={pauses}'], recoveries=len(PHASES) + 1,
                  max_respawns=len(PHASES) + 1) as run:
        for phase, trial in PHASES:
            kill_at_pause(watcher, run, NODES[which], phase, trial)
        watcher.wait_for_sample(6, KILL_AT, 6)
        run.kill(NODES[which])
        assert run.join() == 0, run.report.failure
    summary = results.load_summary(out)
    assert summary['status'] == 'complete', summary.get('reason')
    assert_same_iterations(summary['iterations'], uninterrupted_six)
    assert len(run.report.restarted) == len(PHASES) + 1, run.report.restarted
    assert all(r.startswith(f'{NODES[which]}: exited') for r in run.report.restarted)


def kill_at_pause(watcher: Watcher, run: GraphRun, node: str, phase: str, trial: int) -> None:
    """Wait for the manager to hold at ``phase`` of ``trial``, kill ``node``, let it go on."""
    watcher.wait_for_console(run, f'{api.MANAGER_PAUSE_PREFIX}{phase} {trial}\n',
                             run.join_deadline())
    run.kill(node)
    watcher.resume_manager()


@pytest.fixture
def small_disk(tmp_path):
    """A 16 MiB tmpfs (as root), unmounted after the test; None where it cannot be had."""
    mount = tmp_path / 'disk'
    mount.mkdir()
    if os.geteuid() != 0 or shutil.which('mount') is None:
        yield None
        return
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=16m,mode=0700', 'tmpfs',
                           str(mount)], capture_output=True, text=True)
    if done.returncode != 0:
        yield None
        return
    try:
        yield mount
    finally:
        subprocess.run(['umount', '-l', str(mount)], capture_output=True)


def fill(folder: Path, leave: int) -> Path:
    """Fill the file system of ``folder`` with one file until ``leave`` bytes stay free."""
    filler = folder / 'filler'
    free = os.statvfs(folder).f_bavail * os.statvfs(folder).f_frsize
    with open(filler, 'wb') as handle:
        handle.write(b'\0' * max(free - leave, 0))
    return filler


def snapshot(root: Path) -> dict[str, bytes]:
    """Return every file under ``root`` (bar logs) by relative path, with its bytes."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob('*'))
            if p.is_file() and 'logs' not in p.relative_to(root).parts}


@pytest.mark.parametrize('bags', ['none', 'mcap'])
def test_a_full_disk_stops_the_run_with_the_reason_and_a_resume_finishes_it(
        ros, domain_id, tmp_path, uninterrupted, small_disk, monkeypatch, bags):
    """
    The disk fills after trial 1: the run stops naming the OS error and the path, trial 1
    and its memory stay as they were, and once space is freed a resume finishes the run
    with the same numbers. A failed bag stays in its .partial folder.
    """
    if small_disk is None:  # not root: the one-process layout with an injected ENOSPC
        out = tmp_path / 'run'
        failing = inject_enospc(monkeypatch, out, bags)
        report = RunReport()
        assert run_graph(default_scenario_path(), SHORT, TRIALS, out, 'one_process',
                         domain_id=domain_id, bag_storage=bags, report=report) == 1
        assert report.failure.startswith(f'No space left on device: {failing}')
        stored = snapshot(out)
    else:
        watcher = Watcher(ros())
        out = small_disk / 'run'
        with GraphRun(out, domain_id, TRIALS, bags=bags, overrides=SHORT,
                      manager_args=['-p', 'fault_pause_at:=announce:2'],
                      console_dir=tmp_path) as run:
            watcher.wait_for_console(run, f'{api.MANAGER_PAUSE_PREFIX}announce 2\n',
                                     run.join_deadline())
            stored = snapshot(out)
            filler = fill(small_disk, leave=64 * 1024)
            watcher.resume_manager()
            assert run.join() == 1
        failing = (out / results.BAGS_DIR / f'{results.bag_name(2)}.partial' if bags == 'mcap'
                   else out / results.SERIES_DIR / results.series_file_name(2))
        reason = run.report.failure
        assert reason.startswith(f'No space left on device: {failing}'), reason
        if bags == 'mcap':  # the unfinished bag took the last bytes
            assert 'summary.json still says running: No space left on device' in reason
        filler.unlink()
    summary = results.load_summary(out)
    if bags == 'none' or small_disk is None:
        assert summary['status'] == 'failed'
        assert summary['reason'].startswith(f'No space left on device: {failing}')
    assert [e['iteration'] for e in summary['iterations']] == [1]
    after = snapshot(out)
    assert {f'{results.SERIES_DIR}/{results.series_file_name(1)}',
            f'{results.MEMORY_DIR}/{memory_file_name(2)}'} <= set(stored)
    for name in set(stored) - {results.SUMMARY}:  # trial 1, its memory, its bag: untouched
        assert after[name] == stored[name], name
    if bags == 'mcap':
        assert bag_info(out / results.BAGS_DIR / results.bag_name(1))['message_count'] > 0
        assert (out / results.BAGS_DIR / f'{results.bag_name(2)}.partial').is_dir()
    monkeypatch.undo()
    assert run_graph(default_scenario_path(), SHORT, TRIALS, out, 'one_process',
                     domain_id=domain_id, bag_storage=bags, resume=True) == 0
    summary = results.load_summary(out)
    assert summary['status'] == 'complete' and summary['resumed_at'] == [2]
    assert_same_iterations(summary['iterations'], uninterrupted)
    if bags == 'mcap':
        assert not list((out / results.BAGS_DIR).glob('*.partial'))
        for trial in range(1, TRIALS + 1):
            assert bag_info(out / results.BAGS_DIR / results.bag_name(trial))['topics'][
                api.JOINT_STATES]['count'] == 300


def inject_enospc(monkeypatch, out: Path, bags: str) -> Path:
    """Make the first write of trial 2 (its bag, or its series) fail as a full disk does."""
    from ilc_manager import bag_writer

    if bags == 'mcap':
        failing = out / results.BAGS_DIR / f'{results.bag_name(2)}.partial'
        real_open = bag_writer.TrialBagWriter.open

        def open_bag(self):
            real_open(self)
            if self.path.name == results.bag_name(2):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        monkeypatch.setattr(bag_writer.TrialBagWriter, 'open', open_bag)
        return failing
    real_series = results.write_series

    def write_series(record, path):
        if record.trial == 2:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        real_series(record, path)
    monkeypatch.setattr(results, 'write_series', write_series)
    return out / results.SERIES_DIR / results.series_file_name(2)
