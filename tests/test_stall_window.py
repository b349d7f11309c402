"""
A node stalled past its DDS lease (5 s in the graph's profile) comes back into the run.

When a stopped process continues, the other participants find its writers again, but
without their ROS node information (the node list it announced once is not taken again).
Two things bring it back, and each has a test here:

- the node notices the gap and announces its nodes again (``gantry_common.node_main``):
  a controller process stopped for longer than the lease is a named node again soon after
  it continues;
- the manager's guard knows a writer by its participant
  (:class:`gantry_common.integrity.ParticipantBook`), so it never takes the run's own node
  for a foreign one.

The run-level cell kept in ``make test`` is the one inside the window between the lease and
the reset deadline (``service_timeout``): a controller stopped for 8 s without respawn ends
with the numbers of an uninterrupted run. Every other cell of the stall matrix is in
``tests/test_stall_matrix.py``, which ``bench/fault_loop.py`` runs.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest

from gantry_common import interface as api
from gantry_common.integrity import UNKNOWN_NODE
from gantry_common.node_main import CHECK_PERIOD, STOPPED_GAP
from gantry_experiments.runner.graph import executable_path, graph_environment
from graph_harness import deadline, option
from ilc_core.scenario_file import default_scenario_path
from stall_cells import LEASE, StallCell, run_cell

pytestmark = pytest.mark.graph


def names_on(node, topic: str) -> list[str]:
    """Return the node names introspection gives for the publishers on ``topic``."""
    return [info.node_name for info in node.get_publishers_info_by_topic(topic)]


def test_a_node_stopped_past_its_lease_is_named_again_when_it_continues(ros, domain_id):
    """SIGSTOP past the lease: its writers lose their node; after SIGCONT it is named again."""
    harness = ros()
    from rclpy.node import Node
    observer = harness.add(Node('lease_observer', context=harness.context))
    name = api.controller_node('x2')
    exe = executable_path('gist_controller', 'controller')
    proc = subprocess.Popen(
        [str(exe), '--ros-args', '--params-file', str(default_scenario_path()),
         '-r', f'__node:={name}', '-p', "axis:='x2'"],
        env=graph_environment(domain_id), stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    topic = api.record_topic('x2')
    try:
        harness.spin_until(lambda: names_on(observer, topic) == [name],
                           deadline(option('startup_timeout')), f'{name} on {topic}')
        os.killpg(proc.pid, signal.SIGSTOP)
        try:
            # Forgotten once the lease has run out; then found again, but nameless, as
            # soon as it announces itself (within a second of continuing).
            stopped = time.monotonic()
            harness.spin_until(lambda: not names_on(observer, topic), deadline(2 * LEASE),
                               f'{name} to be forgotten after its lease')
            harness.spin_until(lambda: time.monotonic() - stopped > LEASE + 1.0,
                               2 * LEASE, 'the stall to pass the lease')
        finally:
            os.killpg(proc.pid, signal.SIGCONT)
        harness.spin_until(lambda: names_on(observer, topic) == [name],
                           deadline(LEASE), f'{name} to be named again on {topic}')
        assert UNKNOWN_NODE not in names_on(observer, topic)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=deadline(5.0))


def test_the_stop_check_sees_a_stall_well_inside_the_lease():
    """The gap that triggers the announcement is far above the check and below the lease."""
    assert 20 * CHECK_PERIOD < STOPPED_GAP < LEASE / 2


def test_a_controller_stopped_inside_the_lease_window_without_respawn_recovers(
        ros, domain_id, tmp_path, tmp_path_factory):
    """8 s: past the 5 s lease, short of the 10 s reset deadline; the numbers of offline."""
    assert LEASE < 8.0 < option('service_timeout')
    run_cell(StallCell('controller', 8.0, respawn=False, clock='lockstep'), ros, tmp_path,
             tmp_path_factory, domain_id)
