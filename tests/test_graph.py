"""
The node graph end to end: three layouts, bit for bit, and the rosbag of each trial.

The acceptance test of the graph: for the default scenario, summary.json of the
multi-process graph (started from the colcon install, like ``ros2 run``), of the
one-process layout and of the offline runner agree in every metric of every iteration,
with no missed or duplicated sample.
"""

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gantry_common import interface as api
from graph_harness import deadline, option
from gantry_experiments.cli import experiment as cli
from gantry_experiments.bags.read import bag_info, read_topic
from ilc_core import results
from ilc_core.scenario_file import default_scenario_path
from gantry_experiments.runner.graph import COMPOSED_NODE
from gantry_experiments.runner.supervisor import (GraphError, graph_environment, graph_nodes,
                                                  run_graph, run_processes)
from ilc_core.memory import memory_file_name
from ilc_core.metrics import METRIC_KEYS
from ilc_core.results import read_series

pytestmark = pytest.mark.graph

TRIALS = 4
"""Enough to pass from learning (iterations 1-3) into the converged regime (4)."""


def iterations(folder: Path) -> list[dict]:
    """Return the per-iteration entries of a results folder's summary.json."""
    summary = results.load_summary(folder)
    assert summary['status'] == 'complete', summary.get('reason')
    return summary['iterations']


def experiment_command() -> list[str]:
    """Return the installed gantry-experiment of this venv."""
    return [str(Path(sys.prefix) / 'bin' / 'gantry-experiment')]


@pytest.fixture(scope='module')
def offline_run(tmp_path_factory) -> Path:
    """Run the offline backend once for the module."""
    out = tmp_path_factory.mktemp('offline') / 'run'
    assert cli.main(['--backend', 'offline', '--trials', str(TRIALS), '--out', str(out),
                     '--quiet']) == 0
    return out


def test_the_layouts_agree_bit_for_bit(offline_run, tmp_path, domain_id):
    """Multi-process, composed, one-process and offline give identical summaries."""
    multi = tmp_path / 'processes'
    done = subprocess.run(experiment_command() + [
        '--trials', str(TRIALS), '--out', str(multi), '--domain-id', str(domain_id)],
        capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr + done.stdout
    assert done.stdout.count('trial ') >= TRIALS  # a progress line per trial
    single = tmp_path / 'one_process'
    assert run_graph(default_scenario_path(), [], TRIALS, single, 'one_process',
                     domain_id=domain_id) == 0
    composed = tmp_path / 'composed'  # real time on: lock-step ignores it, the same bits
    assert run_graph(default_scenario_path(), ['timing.realtime:=true'], TRIALS, composed,
                     'composed', domain_id=domain_id, bag_storage='none') == 0
    # One process for the three controllers: its log, none of a controller's own.
    logs = {p.stem for p in (composed / 'logs').glob('*.log')}
    assert logs == {api.PLANT_NODE, COMPOSED_NODE, api.MANAGER_NODE}, logs
    reference = iterations(offline_run)
    assert len(reference) == TRIALS
    config = results.load_summary(composed)['config']['timing']
    assert config['realtime'] is True and config['mode'] == 'lockstep'
    for folder in (multi, single, composed):
        entries = iterations(folder)
        assert entries == reference  # floats compared exactly
        for entry in entries:
            assert entry['missed_samples'] == 0 and entry['duplicated_samples'] == 0
            assert entry['rejected_commands'] == 0
    # The learned memories are the same files, byte for byte.
    for trial in range(2, TRIALS + 2):
        name = f'{results.MEMORY_DIR}/{memory_file_name(trial)}'
        for folder in (multi, composed):
            assert (folder / name).read_bytes() == (offline_run / name).read_bytes()


def test_every_trial_has_a_bag_that_round_trips(offline_run, tmp_path, domain_id):
    """Each trial's bag holds every sample, equal to the trial's series, in sim time."""
    out = tmp_path / 'bags'
    assert run_graph(default_scenario_path(), [], 2, out, 'one_process',
                     domain_id=domain_id, bag_storage='sqlite3') == 0
    for trial in (1, 2):
        bag = out / results.BAGS_DIR / results.bag_name(trial)
        info = bag_info(bag)
        assert info['storage_id'] == 'sqlite3'
        series = read_series(out / results.SERIES_DIR / results.series_file_name(trial))
        n = len(series['t'])
        counts = {topic: v['count'] for topic, v in info['topics'].items()}
        assert counts[api.JOINT_STATES] == n and counts[api.REFERENCE] == n
        assert counts[api.COMMAND] == 3 * n
        assert all(counts[api.diagnostics_topic(a)] == n for a in api.AXES)
        assert counts[api.TRIAL_SUMMARY] == 1
        states = read_topic(bag, api.JOINT_STATES)
        stamps = np.array([t for t, _ in states])
        assert np.array_equal(stamps, np.round(series['t'] * 1e9).astype(int))
        for j, axis in enumerate(api.AXES):
            assert np.array_equal([m.position[j] for _, m in states], series[f'pos_{axis}'])
            assert np.array_equal([m.velocity[j] for _, m in states], series[f'vel_{axis}'])
        u = {m.name[0]: [] for _, m in read_topic(bag, api.COMMAND)}
        for _, m in read_topic(bag, api.COMMAND):
            u[m.name[0]].append(m.effort[0])
        for axis in api.AXES:
            assert np.array_equal(u[axis], series[f'{axis}_u'])
            diagnostics = read_topic(bag, api.diagnostics_topic(axis))
            assert {m.axis for _, m in diagnostics} == {axis}
            for name in api.DIAGNOSTIC_FIELDS:
                assert np.array_equal([getattr(m, name) for _, m in diagnostics],
                                      series[f'{axis}_{name}']), (axis, name)
        ((_, status),) = read_topic(bag, api.TRIAL_STATUS)  # the plant's last, typed
        assert (status.state, status.trial, status.attempt) == (status.DONE, trial, 1)
        assert status.samples_done == n and status.wall.mode == status.wall.MODE_LOCKSTEP
        summary = json.loads(read_topic(bag, api.TRIAL_SUMMARY)[0][1].data)
        expected = iterations(out)[trial - 1]
        assert {k: summary[k] for k in METRIC_KEYS} == {k: expected[k] for k in METRIC_KEYS}


def test_single_threaded_executor_gives_the_same_numbers(tmp_path, domain_id):
    """The executor is a parameter; the results do not depend on it."""
    overrides = ['samples_per_trial:=300', 'timing.allow_short_trial:=true']
    offline = tmp_path / 'offline'
    assert cli.main(['--backend', 'offline', '--trials', '2', '--out', str(offline),
                     '--quiet', '--set', overrides[0], '--set', overrides[1]]) == 0
    graph = tmp_path / 'graph'
    assert run_graph(default_scenario_path(), overrides, 2, graph, 'one_process',
                     executor='single_threaded', domain_id=domain_id,
                     bag_storage='none') == 0
    assert iterations(graph) == iterations(offline)


def test_a_failing_node_stops_the_whole_graph(tmp_path, domain_id):
    """A node that exits early is named, and every process of the graph is stopped."""
    nodes = graph_nodes(default_scenario_path(), [], 'events',
                        ['-p', 'trials:=1', '-p', f'output_dir:={tmp_path / "out"}'])
    nodes[0].ros_args += ['-p', 'executor:=bogus']  # the plant refuses to start
    procs = {}
    with pytest.raises(GraphError, match='gantry_sim exited'):
        run_processes(nodes, graph_environment(domain_id), tmp_path / 'logs', 60.0, procs)
    assert len(procs) == 5
    assert all(p.poll() is not None for p in procs.values())
    assert 'executor' in (tmp_path / 'logs' / 'gantry_sim.log').read_text()


def test_cli_refuses_a_used_output_folder(tmp_path):
    """Nothing is overwritten: a folder holding a run is refused before any node starts."""
    out = tmp_path / 'used'
    out.mkdir()
    (out / results.SUMMARY).write_text('{}')
    assert cli.main(['--trials', '1', '--out', str(out)]) == 2


def test_learning_options_act_the_same_on_the_graph(tmp_path, domain_id):
    """With memory shaping on, the manager node and the offline runner agree bit for bit."""
    overrides = ['samples_per_trial:=300', 'timing.allow_short_trial:=true',
                 'learning.memory_filter_cutoff:=10.0',
                 'learning.gain_decay:=0.7', 'learning.start_trial:=2']
    offline = tmp_path / 'offline'
    args = ['--backend', 'offline', '--trials', '4', '--out', str(offline), '--quiet']
    assert cli.main(args + [x for o in overrides for x in ('--set', o)]) == 0
    paper = tmp_path / 'paper'
    assert cli.main(['--backend', 'offline', '--trials', '4', '--out', str(paper), '--quiet',
                     '--set', overrides[0], '--set', overrides[1]]) == 0
    assert iterations(offline)[3] != iterations(paper)[3]  # the options do change trial 4
    graph = tmp_path / 'graph'
    assert run_graph(default_scenario_path(), overrides, 4, graph, 'one_process',
                     domain_id=domain_id, bag_storage='none') == 0
    assert iterations(graph) == iterations(offline)
    summary = results.load_summary(graph)
    assert summary['config']['learning']['gain_decay'] == 0.7


def test_live_diagnostics_publish_every_sample_and_change_nothing(ros, tmp_path, domain_id):
    """With live_diagnostics each controller publishes N diagnostics; the numbers agree."""
    from gantry_interfaces.msg import AxisDiagnostics
    from rclpy.node import Node

    from gantry_common.qos import sample_qos
    harness = ros()
    watcher = harness.add(Node('diagnostics_watcher', context=harness.context))
    seen = {axis: [] for axis in api.AXES}
    for axis in api.AXES:
        watcher.create_subscription(AxisDiagnostics, api.diagnostics_topic(axis),
                                    seen[axis].append, sample_qos())
    overrides = ['samples_per_trial:=300', 'timing.allow_short_trial:=true']
    offline = tmp_path / 'offline'
    assert cli.main(['--backend', 'offline', '--trials', '1', '--out', str(offline), '--quiet',
                     '--set', overrides[0], '--set', overrides[1]]) == 0
    import threading
    live = tmp_path / 'live'
    stop = threading.Event()

    def spin() -> None:  # the watcher listens while the graph runs in this thread
        while not stop.is_set():
            harness.executor.spin_once(timeout_sec=0.01)

    listener = threading.Thread(target=spin, daemon=True)
    listener.start()
    try:
        assert run_graph(default_scenario_path(), overrides, 1, live, 'one_process',
                         domain_id=domain_id, bag_storage='none', live_diagnostics=True) == 0
        # Reliable messages still in flight when the run ends: as long as an exchange may take.
        until = time.monotonic() + deadline(option('service_timeout'))
        while not all(len(v) == 300 for v in seen.values()) and time.monotonic() < until:
            time.sleep(0.01)
    finally:
        stop.set()
        listener.join()
    assert all(len(v) == 300 for v in seen.values()), {a: len(v) for a, v in seen.items()}
    series = read_series(live / results.SERIES_DIR / results.series_file_name(1))
    for axis in api.AXES:
        assert {m.axis for m in seen[axis]} == {axis}
        assert [m.u for m in seen[axis]] == series[f'{axis}_u'].tolist()
        assert [m.s for m in seen[axis]] == series[f'{axis}_s'].tolist()
    assert iterations(live) == iterations(offline)
