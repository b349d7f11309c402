"""
The ``ilc_manager`` node: owns the learning memory and runs the trials.

A thin node: it declares the scenario and its run options as parameters, owns the topics,
clients and subscriptions, keeps the whole-trial records the plant and the controllers send
when a trial completes (callbacks only store, never call a service; it takes no per-sample
message) and reports its health on /diagnostics. The methods that the trial's sequence,
:class:`~ilc_manager.graph_backend.GraphBackend`, calls come from its base
:class:`~ilc_manager.graph_calls.GraphCalls` (announce, reset, start, statuses, records,
the spin loop and the requests with their recovery). The experiment loop (attempts, learning,
the per-trial commit) is :func:`~ilc_core.experiment.run_experiment`, the same as offline.
"""

from __future__ import annotations

import time
import traceback
from pathlib import Path
from typing import Callable

import numpy as np
from gantry_interfaces.msg import (ControllerRecord, PlantRecord, TrialAnnouncement,
                                   TrialStatus)
from gantry_interfaces.srv import GetStatus, Reset, StartTrial
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from gantry_common import interface as api
from gantry_common.attempt import AttemptId
from gantry_common.integrity import ParticipantBook
from gantry_common.messages import read_record_message, status_from_message
from gantry_common.records import RecordError, RecordTable
from gantry_common.node_main import declare_node_options, run_node, start_health
from gantry_common.qos import latched_qos, sample_qos
from gantry_common.ros_params import declare_record, read_record
from gantry_common.spec import ConfigError
from gantry_common.timing import ClockOptions, Timing
from gantry_common.wall_figures import WallClockFigures
from gantry_sim.plant import PlantParams
from gantry_sim.reference import ReferenceParams
from gist_controller.law_params import declare_law
from gist_controller.memory import InvalidMemory
from ilc_core.experiment import TrialFailed, run_experiment
from ilc_core.learning import LearningOptions
from ilc_core.results import ResultsError, open_results
from ilc_core.scenario import Scenario
from ilc_manager.graph_backend import GraphBackend
from ilc_manager.graph_calls import GraphCalls
from ilc_manager.run_options import RunOptions

class ManagerNode(GraphCalls, Node):
    """The manager's endpoints and recording; its methods drive the graph (GraphCalls)."""

    def __init__(self, **kwargs) -> None:
        """Declare parameters (the whole scenario and the run options) and open the API."""
        super().__init__(api.MANAGER_NODE, **kwargs)
        declare_node_options(self)
        declare_record(self, RunOptions, '')
        declare_record(self, Timing, '')
        declare_record(self, ClockOptions, 'timing')
        declare_record(self, ReferenceParams, 'reference')
        declare_record(self, PlantParams, 'plant')
        declare_record(self, LearningOptions, 'learning')
        law, gains = declare_law(self)
        self.scenario = Scenario(
            timing=read_record(self, Timing, ''),
            reference=read_record(self, ReferenceParams, 'reference'),
            plant=read_record(self, PlantParams, 'plant'), gain_blocks={law.block: gains},
            learning=read_record(self, LearningOptions, 'learning'), law=law.name,
            clock=read_record(self, ClockOptions, 'timing'))
        self.options = read_record(self, RunOptions, '')

        self._trial_pub = self.create_publisher(TrialAnnouncement, api.TRIAL, latched_qos())
        self._memory_pub = self.create_publisher(String, api.MEMORY, latched_qos())
        self._summary_pub = self.create_publisher(String, api.TRIAL_SUMMARY, latched_qos())
        self._abort_pub = self.create_publisher(String, api.ABORT_REQUEST, sample_qos())
        self._trajectory_pub = self.create_publisher(JointTrajectory,
                                                     api.REFERENCE_TRAJECTORY, latched_qos())
        self._plant_reset = self.create_client(Reset, api.reset_service(api.PLANT_NODE))
        self._plant_start = self.create_client(StartTrial, api.START_TRIAL)
        self._plant_status_client = self.create_client(GetStatus, api.PLANT_STATUS)
        self._controller_resets = [
            self.create_client(Reset, api.reset_service(api.controller_node(a)))
            for a in api.AXES]
        self.create_service(Trigger, '~/fault_continue', self._on_fault_continue)
        start_health(self, self.health)  # /diagnostics, 1 Hz
        self._continue_requested = False
        self.started = time.monotonic()
        self._plant_status: TrialStatus | None = None
        self.failure = ''  # why the experiment failed, once it has
        self.wakeup: Future | None = None
        self.expected: AttemptId | None = None
        self.records: dict[str, RecordTable] = {}
        # The kept plant record's wall-clock figures and held samples of each axis.
        self.plant_timing: tuple[WallClockFigures, dict[str, tuple[int, ...]]] | None = None
        self.skipped: dict[str, tuple[int, ...]] = {}  # each controller's skipped samples
        self.record_problems: list[str] = []
        self.stale: dict[str, int] = {}
        self.instances: dict[str, str] = {}  # node name -> the instance it answered as
        self.participants = ParticipantBook()  # which nodes each DDS participant hosts
        self.create_subscription(TrialStatus, api.TRIAL_STATUS, self._on_status,
                                 latched_qos())
        for name, topic, msgtype in (
                ('plant', api.PLANT_RECORD, PlantRecord),
                *((axis, api.record_topic(axis), ControllerRecord) for axis in api.AXES)):
            self.create_subscription(msgtype, topic, lambda msg, name=name, topic=topic:
                                     self._on_record(name, f'topic {topic}', msg),
                                     latched_qos())

    # Callbacks: they only store, never call a service ---------------------------------

    def begin_attempt(self, attempt: AttemptId) -> None:
        """Expect the status and records of ``attempt``, with none received or ignored."""
        self.expected = attempt
        self.records = {}
        self.plant_timing = None
        self.skipped = {}
        self.record_problems = []
        self.stale = {}

    def count_stale(self, kind: str) -> None:
        """Count a message of an earlier attempt that arrived during this one (ignored)."""
        self.stale[kind] = self.stale.get(kind, 0) + 1

    def _on_record(self, name: str, source: str, msg: PlantRecord | ControllerRecord) -> None:
        if self.expected is None:
            return
        if (msg.trial, msg.attempt) != (self.expected.trial, self.expected.attempt):
            self.count_stale('record')  # another attempt's (a latched one)
            return
        node_name = api.PLANT_NODE if name == 'plant' else api.controller_node(name)
        try:
            table, wall = read_record_message(
                msg, source, self.scenario.timing.sample_time, name,
                self.instances.get(node_name), self.scenario.clock.mode)
        except RecordError as exc:
            self.record_problems.append(str(exc))
        else:
            previous = self.records.setdefault(name, table)
            if previous is not table and not np.array_equal(previous.data, table.data,
                                                            equal_nan=True):
                self.record_problems.append(f'{source}: two different records')
            elif previous is table and name == 'plant':
                self.plant_timing = wall
            elif previous is table:
                self.skipped[name] = wall
        self.wake()

    def _on_status(self, msg: TrialStatus) -> None:
        attempt = status_from_message(msg).attempt_id
        if self.expected is not None and attempt is not None and attempt < self.expected:
            self.count_stale('status')  # a late one of an earlier attempt: not news
            return
        self._plant_status = msg
        self.wake()

    def _on_fault_continue(self, request: Trigger.Request, response: Trigger.Response):
        self._continue_requested = True
        self.wake()
        response.success, response.message = True, 'continuing'
        return response

    def wake(self) -> None:
        """End the driver's current spin slice: something it waits for may have changed."""
        if self.wakeup is not None and not self.wakeup.done():
            self.wakeup.set_result(True)


def run_manager(node: ManagerNode, executor, log: Callable[[str], None] = print,
                stop_requested: Callable[[], bool] = lambda: False) -> int:
    """
    Run the experiment on an executor that holds ``node``; return the exit status.

    A failure is logged and printed as one line, ``ilc_manager failed: <reason>``, on
    stdout, where gantry-experiment relays it to its console; ``node.failure`` keeps it.
    """
    def fail(status: int, reason: str) -> int:
        node.failure = reason
        node.get_logger().error(reason)
        log(f'{api.MANAGER_FAILURE_PREFIX}{reason}')
        return status

    trials = node.options.trials
    try:
        folder, first = open_results(Path(node.options.output_dir), node.scenario, 'graph',
                                     trials, node.options.resume)
        node.attach(executor, stop_requested, say=log)
        run_experiment(node.scenario, GraphBackend(node), folder, first, trials, log)
    except (ResultsError, InvalidMemory, ConfigError) as exc:
        return fail(2, str(exc))
    except TrialFailed as exc:
        return fail(1, str(exc))
    except (KeyboardInterrupt, ExternalShutdownException):
        raise
    except Exception as exc:  # a bug: still say what it was on the console
        node.get_logger().error(traceback.format_exc())
        return fail(1, f'internal error: {type(exc).__name__}: {exc}')
    return 0


def main(args: list[str] | None = None) -> int:
    """Run the manager node: the experiment, then exit 0, or non-zero with a reason."""
    return run_node(ManagerNode, args, lambda node, executor, stop: run_manager(
        node, executor, stop_requested=lambda: stop.requested))


if __name__ == '__main__':
    raise SystemExit(main())
