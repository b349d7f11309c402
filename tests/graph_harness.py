"""
What the graph and fault tests share: deadlines from the configuration, a graph run that
is always cleaned up, a watcher of the running trial, and a finder of a run's processes.

Deadlines. Every wait is derived from a configured timeout (the manager's options, the
plant's watchdog) or from how long the work takes, times SLOWDOWN: the margin for a
machine three times slower than the one the tests were written on.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

from sensor_msgs.msg import JointState

from gantry_common import interface as api
from gantry_common.messages import status_from_message
from gantry_sim.plant_node import WATCHDOG_TIMEOUT
from gantry_common.qos import latched_qos, monitor_qos
from ilc_core import results
from ilc_core.scenario_file import default_scenario_path
from gantry_experiments.runner.supervisor import (MAX_RESPAWNS, STOP_GRACE, RunReport,
                                                  graph_environment, graph_nodes, run_processes,
                                                  stop_processes)
from ilc_manager.run_options import RunOptions

SLOWDOWN = float(os.environ.get('GANTRY_TEST_SLOWDOWN', '3'))
"""How much slower than the development machine CI may be."""
TRIAL_WALL = 4.0
"""Wall time of one default trial (1.5 s simulated) on the development machine [s]."""
START_WALL = 5.0
"""Start-up of the five processes (imports, rclpy, discovery) on that machine [s]."""


def option(name: str) -> float:
    """Return the default of one of the manager's run options."""
    return float(RunOptions.default(name))


def deadline(seconds: float) -> float:
    """Return the time a step that takes ``seconds`` here may take on a slow machine."""
    return SLOWDOWN * seconds


def recovery_wall() -> float:
    """Return what one recovered fault costs: the abort, a restart, a settle, a rerun [s]."""
    return (WATCHDOG_TIMEOUT + option('plant_timeout') + START_WALL
            + option('discovery_settle') + TRIAL_WALL)


def run_deadline(trials: int, recoveries: int = 1) -> float:
    """Return the deadline of a run of ``trials`` default trials with ``recoveries`` faults."""
    return deadline(START_WALL + trials * TRIAL_WALL + option('foreign_timeout')
                    + recoveries * recovery_wall())


class GraphRun:
    """
    The five-node graph in a background thread, with its processes at hand.

    A context manager: on leaving it (a failed assertion, a time-out) every process
    the run started is stopped and the thread joined.
    """

    def __init__(self, out: Path, domain: int, trials: int, respawn: bool = False,
                 bags: str = 'none', overrides=(), manager_args=(), recoveries: int = 1,
                 max_respawns: int = MAX_RESPAWNS, console_dir: Path | None = None,
                 composed: bool = False) -> None:
        """
        Start the graph for ``trials`` trials into ``out``.

        ``overrides`` go to every node, ``manager_args`` (``-p name:=value`` pairs) to the
        manager; the run's deadline allows ``recoveries`` faults. The console (the manager's
        progress lines) goes to a file in ``console_dir`` (default: beside ``out``). With
        ``composed`` the three controllers are one process (the composed layout).
        """
        args = ['-p', f'trials:={trials}', '-p', f'output_dir:={out}',
                '-p', f'bag_storage:={bags}', '-p', f'respawn:={str(respawn).lower()}',
                *manager_args]
        self.out = out
        self.trials = trials
        self.recoveries = recoveries
        self.nodes = graph_nodes(default_scenario_path(), list(overrides), 'events', args,
                                 composed=composed)
        self.procs = {}
        self.status = None
        self.error = None
        self.report = RunReport()
        self.finished_at = None
        self._stop = threading.Event()
        self.console_path = (out.parent if console_dir is None else console_dir) / \
            f'{out.name}.console.txt'
        self.console = open(self.console_path, 'w')
        env = graph_environment(domain)

        def target() -> None:
            try:
                self.status = run_processes(self.nodes, env, out / 'logs',
                                            run_deadline(trials, recoveries), self.procs,
                                            self.console, respawn, self.report,
                                            self._stop.is_set, max_respawns)
            except Exception as exc:  # reported by join()
                self.error = exc
            self.finished_at = time.monotonic()

        self.thread = threading.Thread(target=target, daemon=True)
        self.thread.start()

    def __enter__(self) -> 'GraphRun':
        """Return the run."""
        return self

    def __exit__(self, *exc) -> None:
        """Stop every process of the run, whatever happened."""
        self._stop.set()
        self.thread.join(deadline(3 * STOP_GRACE))
        stop_processes(self.procs)
        if not self.console.closed:
            self.console.close()

    def kill(self, node: str) -> float:
        """SIGKILL one node's process group; return the time of the kill."""
        os.killpg(self.procs[node].pid, signal.SIGKILL)
        return time.monotonic()

    def join_deadline(self) -> float:
        """Return how long the whole run may take (its trials and allowed faults)."""
        return run_deadline(self.trials, self.recoveries)

    def signal(self, node: str, sig: int) -> None:
        """Send ``sig`` (SIGSTOP, SIGCONT, ...) to one node's process group, if it is there."""
        try:
            os.killpg(self.procs[node].pid, sig)
        except ProcessLookupError:
            pass

    def console_text(self) -> str:
        """Return what the run printed on its console so far."""
        return self.console_path.read_text()

    def join(self, timeout: float | None = None) -> int:
        """Wait for the run to end; return the manager's exit status."""
        self.thread.join(run_deadline(self.trials, self.recoveries) if timeout is None
                         else timeout)
        assert not self.thread.is_alive(), 'the graph did not finish'
        assert all(p.poll() is not None for p in self.procs.values()), 'a process survived'
        if self.error is not None:
            raise self.error
        return self.status

    def summary(self) -> dict:
        """Return the run's summary.json."""
        return results.load_summary(self.out)


class Watcher:
    """
    Follow the trial being run and its last sample from the test's own node.

    A state counts only while the plant reports the announced attempt running: a late
    state of the trial before is never taken for one of the next.
    """

    def __init__(self, harness) -> None:
        """Subscribe to /gantry/trial, /gantry/trial_status and /gantry/joint_states."""
        from gantry_interfaces.msg import TrialAnnouncement, TrialStatus
        from rclpy.node import Node
        self.harness = harness
        self.node = harness.add(Node('fault_watcher', context=harness.context))
        self.trial = 0
        self.attempt = 0
        self.running = False
        self.sample = -1
        self.node.create_subscription(TrialAnnouncement, api.TRIAL, self._on_trial,
                                      latched_qos())
        self.node.create_subscription(TrialStatus, api.TRIAL_STATUS, self._on_status,
                                      latched_qos())
        self.node.create_subscription(JointState, api.JOINT_STATES, self._on_state,
                                      monitor_qos())

    def resume_manager(self) -> None:
        """End the manager's fault-injection pause (its ~/fault_continue service)."""
        from std_srvs.srv import Trigger
        if not hasattr(self, '_continue'):
            self._continue = self.node.create_client(Trigger, api.FAULT_CONTINUE)
        answer = self.harness.call(self._continue, timeout=deadline(option('service_timeout')))
        assert answer.success, answer.message

    def wait_for_console(self, run: 'GraphRun', text: str, timeout: float) -> None:
        """Spin until ``text`` is on the run's console (a pause line, say)."""
        self.harness.spin_until(lambda: text in run.console_text(), timeout,
                                f'{text!r} on the console')

    def _on_trial(self, msg) -> None:
        self.trial, self.attempt = msg.trial, msg.attempt
        self.running = False
        self.sample = -1

    def _on_status(self, msg) -> None:
        status = status_from_message(msg)
        running = (status.state == api.STATE_RUNNING
                   and (status.trial, status.attempt) == (self.trial, self.attempt))
        if running and not self.running:
            self.sample = -1
        self.running = running

    def _on_state(self, msg) -> None:
        if self.running:
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            self.sample = max(self.sample, stamp // 10**6)

    def wait_for_sample(self, trial: int, sample: int, last: int) -> int:
        """
        Return the trial (``trial`` to ``last``) once it runs past ``sample``.

        A later trial is fine: discovery of this watcher may take a while on a loaded
        machine, and the graph does not wait for it.
        """
        self.harness.spin_until(lambda: trial <= self.trial <= last and self.sample >= sample,
                                run_deadline(last), f'a trial from {trial} on to reach '
                                f'sample {sample}')
        return self.trial


def run_processes_of(domain: int) -> list[int]:
    """Return the PIDs of graph node processes started with ROS_DOMAIN_ID ``domain``."""
    executables = {f'lib/{n.package}/{n.executable}' for n in api.expected_graph()}
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / 'cmdline').read_bytes().split(b'\0')
            environ = (entry / 'environ').read_bytes().split(b'\0')
        except OSError:
            continue
        if f'ROS_DOMAIN_ID={domain}'.encode() not in environ:
            continue
        if any(arg.decode(errors='replace').endswith(tuple(executables)) for arg in cmdline):
            found.append(int(entry.name))
    return found


def assert_same_iterations(got: list[dict], expected: list[dict]) -> None:
    """Assert two runs' iterations are equal; on failure name the first differing value."""
    for mine, theirs in zip(got, expected):
        for key in sorted(set(mine) | set(theirs)):
            assert mine.get(key) == theirs.get(key), (
                f'iteration {theirs.get("iteration")}: {key} is {mine.get(key)!r}, '
                f'expected {theirs.get(key)!r}')
    assert len(got) == len(expected), f'{len(got)} iterations, expected {len(expected)}'
