"""
What a ROS 2 user expects of the graph: use_sim_time and /diagnostics.

With ``use_sim_time:=true`` a node's ROS clock follows /clock, which the plant publishes
with t_k = k Ts and which stands still between trials. The lock-step does not read the
node clock, so the numbers are the offline runner's; the nodes' own timers (signal check,
watchdog, health) run on the steady clock, so every node still stops on the first SIGINT.
Every node reports its health on /diagnostics once a second, stamped with that clock.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.clock import ClockType

from gantry_common import interface as api
from gantry_experiments.cli import experiment as cli
from ilc_core import results
from graph_harness import GraphRun

pytestmark = pytest.mark.graph

SAMPLES = 300
TS_NS = 10**6
"""The packaged sample time, 1 ms."""
SIM_TIME = ['use_sim_time:=true']


def iterations(folder: Path) -> list[dict]:
    """Return the per-iteration entries of a results folder's summary.json."""
    summary = results.load_summary(folder)
    assert summary['status'] == 'complete', summary.get('reason')
    return summary['iterations']


def test_every_node_runs_and_stops_on_the_plants_clock(ros, tmp_path, domain_id):
    """A use_sim_time node reads t_k of /clock; the graph on sim time gives the same numbers."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node

    from gantry_common.qos import diagnostics_qos
    overrides = [f'samples_per_trial:={SAMPLES}', 'timing.allow_short_trial:=true']
    offline = tmp_path / 'offline'
    assert cli.main(['--backend', 'offline', '--trials', '2', '--out', str(offline),
                     '--quiet', '--set', overrides[0], '--set', overrides[1]]) == 0

    harness = ros(SIM_TIME)
    watcher = harness.add(Node('sim_time_watcher', context=harness.context))
    assert watcher.get_parameter('use_sim_time').value is True
    clock = watcher.get_clock()
    readings: list[int] = []
    health: list[DiagnosticArray] = []
    watcher.create_subscription(DiagnosticArray, api.DIAGNOSTICS, health.append,
                                diagnostics_qos())
    stop = threading.Event()

    def spin() -> None:  # the watcher's clock takes /clock while the graph runs
        while not stop.is_set():
            harness.executor.spin_once(timeout_sec=0.01)
            readings.append(clock.now().nanoseconds)

    listener = threading.Thread(target=spin, daemon=True)
    listener.start()
    out = tmp_path / 'graph'
    try:
        with GraphRun(out, domain_id, 2, overrides=[*overrides, *SIM_TIME]) as run:
            assert run.join() == 0, run.report.failure
            procs = dict(run.procs)
    finally:
        stop.set()
        listener.join()
    assert clock.clock_type == ClockType.ROS_TIME and clock.ros_time_is_active
    # Every reading is a sample's time t_k (0 before the first /clock), none a wall time.
    assert {t % TS_NS for t in readings} == {0}
    assert 0 < max(readings) <= (SAMPLES - 1) * TS_NS
    assert len({t for t in readings if t > 0}) > 1, 'the clock never moved'
    # The lock-step never reads the node clock: the offline runner's numbers, bit for bit.
    assert iterations(out) == iterations(offline)
    # Stopped by the supervisor's first signal (SIGINT), not killed: their timers ran
    # although /clock stood still after the last trial.
    assert {name: p.returncode for name, p in procs.items()} == dict.fromkeys(procs, 0)
    check_health(health)


NODE_HEALTH = {
    f'{api.PLANT_NODE}: trial': ('h_gantry', {'samples_per_trial': str(SAMPLES),
                                              'clock': 'lockstep'}),
    **{f'{api.controller_node(a)}: law': (f'h_gantry/{a}', {'axis': a, 'law': 'gist'})
       for a in api.AXES},
    f'{api.MANAGER_NODE}: experiment': ('h_gantry', {'trials': '2', 'failure': ''}),
}
"""Per status name: its hardware id and key values that hold in every report of the run."""


def check_health(messages) -> None:
    """Each of the five nodes reported on /diagnostics, OK, stamped in sim time."""
    reports: dict[str, list] = {}
    for msg in messages:
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert stamp % TS_NS == 0 and stamp <= (SAMPLES - 1) * TS_NS, stamp  # a t_k
        (status,) = msg.status
        reports.setdefault(status.name, []).append(status)
    assert set(reports) == set(NODE_HEALTH)
    for name, statuses in reports.items():
        hardware_id, fixed = NODE_HEALTH[name]
        for status in statuses:
            assert status.hardware_id == hardware_id
            assert status.level == DiagnosticStatus.OK, (name, status.message)
            values = {v.key: v.value for v in status.values}
            assert {k: values[k] for k in fixed} == fixed, name

