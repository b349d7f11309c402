"""
Foreign nodes on the run's domain: nothing they send reaches a stored trial.

- At start: a node that publishes states and commands keeps every trial from starting
  (or, if discovery is slow to reveal it, gets the attempt it touched aborted); the run
  ends with an error naming it, and nothing is stored.
- Mid-trial: a node that sends conflicting states gets the attempt aborted; once it is
  gone the trial is run again, and the final summary equals the offline runner's.
"""

import math
from pathlib import Path

import pytest
from rclpy.node import Node
from sensor_msgs.msg import JointState

from gantry_common import interface as api
from gantry_common.cdr import encode_joint_state
from gantry_common.qos import sample_qos
from graph_harness import GraphRun, Watcher, deadline, option, run_deadline
from gantry_experiments.cli import experiment as cli
from ilc_core import results

pytestmark = pytest.mark.graph

TRIALS = 3


class Intruder(Node):
    """A node outside the expected graph that publishes nonsense every 2 ms."""

    def __init__(self, context, stamp_ns: int = 0) -> None:
        """Publish foreign states and NaN commands, stamped ``stamp_ns``."""
        super().__init__('intruder', context=context)
        self.states = self.create_publisher(JointState, api.JOINT_STATES, sample_qos())
        self.commands = self.create_publisher(JointState, api.COMMAND, sample_qos())
        self.sent = 0
        state = bytes(encode_joint_state(stamp_ns, api.AXES, (1e9, math.inf, -1.0),
                                         (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
        command = bytes(encode_joint_state(stamp_ns, ('x1',), effort=(math.nan,)))

        def send() -> None:
            self.states.publish(state)
            self.commands.publish(command)
            self.sent += 1

        self.create_timer(0.002, send)


@pytest.fixture(scope='module')
def offline(tmp_path_factory) -> list:
    """The iterations of the offline runner for TRIALS trials."""
    out = tmp_path_factory.mktemp('offline') / 'run'
    assert cli.main(['--backend', 'offline', '--trials', str(TRIALS), '--out', str(out),
                     '--quiet']) == 0
    return results.load_summary(out)['iterations']


def stored_files(out: Path) -> list[str]:
    """Return every series and memory file of a results folder."""
    return sorted(p.name for folder in (results.SERIES_DIR, results.MEMORY_DIR)
                  for p in (out / folder).glob('*'))


def test_a_foreign_node_at_start_ends_the_run_and_nothing_is_stored(ros, domain_id,
                                                                    tmp_path):
    """Foreign states and commands before the first trial: an error naming the node."""
    harness = ros()
    intruder = harness.add(Intruder(harness.context))
    out = tmp_path / 'run'
    with GraphRun(out, domain_id, TRIALS) as run:
        harness.spin_until(lambda: run.finished_at is not None, run_deadline(1),
                           'the run to end')
        assert intruder.sent > 0
        assert run.join() == 1
    summary = run.summary()
    assert summary['status'] == 'failed'
    for text in (summary['reason'], run.report.failure):
        assert 'foreign publisher /intruder' in text
        assert api.JOINT_STATES in text and api.COMMAND in text
    # Discovery of a participant that was there first can outlast the settle time: then
    # an attempt runs, meets the foreign samples and is aborted, never stored.
    assert summary['iterations'] == []
    for attempt in summary['aborted_attempts']:
        assert 'conflicting' in attempt['reason'] or 'rejected' in attempt['reason'], attempt
    assert stored_files(out) == []
    assert not (out / results.BAGS_DIR).exists() or list((out / results.BAGS_DIR).iterdir()) == []


def test_a_foreign_node_mid_trial_aborts_the_attempt_and_the_rerun_is_exact(
        ros, domain_id, tmp_path, offline):
    """Conflicting states in trial 2: that attempt is aborted; the rerun equals offline."""
    harness = ros()
    watcher = Watcher(harness)
    out = tmp_path / 'run'
    with GraphRun(out, domain_id, TRIALS) as run:
        trial = watcher.wait_for_sample(2, 400, 2)
        intruder = harness.add(Intruder(harness.context))

        def aborted() -> list:
            return [a for a in run.summary()['aborted_attempts'] if a['trial'] == trial]

        harness.spin_until(aborted, deadline(option('plant_timeout') + 1.0),
                           'the contaminated attempt to be aborted')
        harness.nodes.remove(intruder)
        harness.executor.remove_node(intruder)
        intruder.destroy_node()
        assert run.join() == 0
    summary = run.summary()
    assert summary['status'] == 'complete', summary.get('reason')
    reasons = [a['reason'] for a in summary['aborted_attempts']]
    assert any('conflicting' in r or 'command rejected' in r for r in reasons), reasons
    assert summary['iterations'] == offline
    assert not (out / results.SERIES_DIR / results.series_file_name(4)).exists()
