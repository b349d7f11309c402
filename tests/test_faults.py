"""
Faults injected into the running multi-process graph, and what must follow.

- A controller killed mid-trial: the plant aborts within its watchdog with zero force,
  the trial's memory is not stored, the respawned controller joins, the trial is run
  again, and the final summary equals an uninterrupted run's bit for bit.
- The manager killed during or between trials: a restart on the same folder resumes at
  the next unfinished trial, and the finished summary equals an uninterrupted run's.
- The plant killed mid-trial: the manager notices within 2 s, stores nothing of that
  trial and exits with a clear reason.

Each test watches the graph through its own subscriber (trial and sample numbers) and
waits on those conditions with deadlines; every process is stopped at the end.
"""

import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt32

from gantry_sim import interface as api
from gantry_sim.qos import latched_qos, sample_qos
from ilc_manager import cli
from ilc_manager.bag import bag_info
from ilc_manager.config import default_scenario_path
from ilc_manager.graph import graph_environment, graph_nodes, run_graph, run_processes

pytestmark = pytest.mark.graph

TRIALS = 5
KILL_AT_SAMPLE = 400


class GraphRun:
    """The five-node graph in a background thread, with its processes at hand."""

    def __init__(self, out: Path, domain: int, respawn: bool, bags: str = 'none') -> None:
        """Start the graph for TRIALS trials into ``out``."""
        args = ['-p', f'trials:={TRIALS}', '-p', f'output_dir:={out}',
                '-p', f'bag_storage:={bags}']
        self.nodes = graph_nodes(default_scenario_path(), [], 'events', args)
        self.procs = {}
        self.status = None
        self.error = None
        self.console = open(out.parent / f'{out.name}.console.txt', 'w')
        env = graph_environment(domain)

        def target() -> None:
            try:
                self.status = run_processes(self.nodes, env, out / 'logs', 600.0, self.procs,
                                            self.console, respawn)
            except Exception as exc:  # reported by the test
                self.error = exc

        self.thread = threading.Thread(target=target, daemon=True)
        self.thread.start()

    def kill(self, node: str) -> float:
        """SIGKILL one node's process group; return the time of the kill."""
        proc = self.procs[node]
        os.killpg(proc.pid, signal.SIGKILL)
        return time.monotonic()

    def join(self, timeout: float = 300.0) -> int:
        """Wait for the run to end; return the manager's exit status."""
        self.thread.join(timeout)
        self.console.close()
        assert not self.thread.is_alive(), 'the graph did not finish'
        assert all(p.poll() is not None for p in self.procs.values()), 'a process survived'
        if self.error is not None:
            raise self.error
        return self.status


class Watcher:
    """Follow the trial being run and its last sample from the test's own node."""

    def __init__(self, harness) -> None:
        """Subscribe to /gantry/trial and /gantry/joint_states."""
        from rclpy.node import Node
        self.harness = harness
        self.node = harness.add(Node('fault_watcher', context=harness.context))
        self.trial = 0
        self.sample = -1
        self.node.create_subscription(UInt32, api.TRIAL, self._on_trial, latched_qos())
        self.node.create_subscription(JointState, api.JOINT_STATES, self._on_state,
                                      sample_qos())

    def _on_trial(self, msg) -> None:
        self.trial = msg.data
        self.sample = -1

    def _on_state(self, msg) -> None:
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        self.sample = stamp // 10**6

    def wait_mid_trial(self, first: int, timeout: float = 120.0) -> int:
        """
        Return the trial (``first`` or later) once it runs past KILL_AT_SAMPLE.

        A later trial is fine: discovery of this watcher may take a while on a loaded
        machine, and the graph does not wait for it.
        """
        self.harness.spin_until(lambda: first <= self.trial < TRIALS
                                and self.sample >= KILL_AT_SAMPLE, timeout,
                                f'a trial from {first} on to reach sample {KILL_AT_SAMPLE}')
        return self.trial


@pytest.fixture(scope='module')
def uninterrupted(tmp_path_factory) -> list:
    """The iterations of an uninterrupted run (offline: the same numbers as the graph)."""
    out = tmp_path_factory.mktemp('reference') / 'run'
    assert cli.main(['--backend', 'offline', '--trials', str(TRIALS), '--out', str(out),
                     '--quiet']) == 0
    return json.loads((out / 'summary.json').read_text())['iterations']


def summary_of(out: Path) -> dict:
    """Return the summary.json of a results folder."""
    return json.loads((out / 'summary.json').read_text())


def test_killed_controller_is_respawned_and_the_trial_rerun(ros, domain_id, tmp_path,
                                                            uninterrupted):
    """SIGKILL a controller in trial 2: abort, no memory stored, rerun, same numbers."""
    watcher = Watcher(ros())
    out = tmp_path / 'run'
    run = GraphRun(out, domain_id, respawn=True)
    trial = watcher.wait_mid_trial(2)
    run.kill(api.controller_node('x2'))
    watcher.harness.spin_until(
        lambda: any(a['trial'] == trial for a in summary_of(out)['aborted_attempts']), 10.0,
        'the abort to be recorded')
    # The kill's abort (a spurious, recovered abort elsewhere would not fail the test).
    aborted = [a for a in summary_of(out)['aborted_attempts'] if a['trial'] == trial]
    assert aborted and 'no command from x2' in aborted[0]['reason']
    assert 'zero force' in aborted[0]['reason']
    assert len(summary_of(out)['iterations']) == trial - 1  # the trial is not stored...
    assert not (out / 'memory' / f'memory_for_trial_{trial + 1:04d}.json').exists()  # nor m
    assert run.join() == 0
    summary = summary_of(out)
    assert summary['status'] == 'complete'
    assert summary['iterations'] == uninterrupted


@pytest.mark.parametrize('moment', ['during', 'between'])
def test_killed_manager_resumes_on_the_same_folder(ros, domain_id, tmp_path, uninterrupted,
                                                   moment):
    """SIGKILL the manager; a restart with resume completes the run with the same numbers."""
    watcher = Watcher(ros())
    out = tmp_path / 'run'
    run = GraphRun(out, domain_id, respawn=False, bags='mcap')
    if moment == 'during':
        watcher.wait_mid_trial(2)
    else:
        watcher.harness.spin_until(
            lambda: (out / 'summary.json').exists() and len(summary_of(out)['iterations']) >= 2,
            120.0, 'two finished trials')
    run.kill(api.MANAGER_NODE)
    assert run.join() != 0
    done = len(summary_of(out)['iterations'])
    assert summary_of(out)['status'] == 'running'  # killed: no chance to write anything
    # Every completed trial's bag is readable (the open trial's, if any, is removed on
    # resume: a bag is written just before its trial's commit).
    for trial in range(1, done + 1):
        assert bag_info(out / 'bags' / f'trial_{trial:04d}')['message_count'] > 0
    assert run_graph(default_scenario_path(), [], TRIALS, out, 'one_process', domain_id=domain_id,
                     bag_storage='mcap', resume=True) == 0
    summary = summary_of(out)
    assert summary['status'] == 'complete'
    assert summary['resumed_at'] == [done + 1]
    assert summary['iterations'] == uninterrupted
    for trial in range(1, TRIALS + 1):
        assert bag_info(out / 'bags' / f'trial_{trial:04d}')['topics'][api.JOINT_STATES][
            'count'] == 1500
    assert not list((out / 'bags').glob('*.partial'))


def test_killed_plant_is_detected_within_two_seconds(ros, domain_id, tmp_path):
    """SIGKILL the plant mid-trial: the manager exits non-zero within 2 s, storing nothing."""
    watcher = Watcher(ros())
    out = tmp_path / 'run'
    run = GraphRun(out, domain_id, respawn=True)  # respawn: so the manager must notice
    trial = watcher.wait_mid_trial(2)
    killed_at = run.kill(api.PLANT_NODE)
    manager = run.procs[api.MANAGER_NODE]
    watcher.harness.spin_until(lambda: manager.poll() is not None, 10.0, 'the manager to exit')
    detected_after = time.monotonic() - killed_at
    assert run.join() == 1
    assert detected_after < 2.0, detected_after
    summary = summary_of(out)
    assert summary['status'] == 'failed'
    assert 'plant gantry_sim stopped' in summary['reason']
    assert len(summary['iterations']) == trial - 1
    assert not (out / 'series' / f'trial_{trial:04d}.csv').exists()
    assert not (out / 'memory' / f'memory_for_trial_{trial + 1:04d}.json').exists()
