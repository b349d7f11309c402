"""
Bad input at every boundary: random messages at every subscription callback, random
service calls in any order, out-of-range parameters at run time, the safety envelope,
and the security and permission guarantees.

Property-based (hypothesis): whatever arrives, no callback raises, and the node's
state stays consistent.
"""

import contextlib
import os
import stat
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.parameter import Parameter
from gantry_interfaces.msg import ControllerRecord, PlantAxisSeries, PlantRecord
from gantry_interfaces.msg import TrialAnnouncement
from gantry_interfaces.srv import Reset, StartTrial
from std_msgs.msg import String

from gantry_common import interface as api
from gantry_common.attempt import AttemptId
from gantry_common.cdr import encode_joint_state
from gantry_common.messages import (CONTROLLER_SERIES, announcement_message,
                                    controller_record_from_message, plant_record_from_message)
from gantry_common.records import RecordError
from gantry_sim.plant_node import PlantNode
from gist_controller.controller_node import ControllerNode
from gist_controller.memory import LearningMemory, encode_memory
from gantry_experiments.cli import experiment as cli
from ilc_core import results
from ilc_core.scenario_file import load_scenario
from ilc_manager.manager_node import ManagerNode

pytestmark = pytest.mark.graph

SHORT = ['samples_per_trial:=5', 'timing.allow_short_trial:=true']
# The plant here starts without the three controllers a trial needs matched.
NO_MATCH = ['expected_controllers:=0']
FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
names = st.lists(st.sampled_from(['x1', 'x2', 'y', 'z', '', 'x1 ', 's', 'u']), max_size=4)
stamps = st.integers(min_value=0, max_value=2**31 * 10**9 - 1)
joint_states = st.builds(
    lambda stamp, n, p, v, e: encode_joint_state(stamp, n, p, v, e),
    stamps, names, st.lists(floats, max_size=8), st.lists(floats, max_size=8),
    st.lists(floats, max_size=8))
buffers = st.one_of(joint_states, st.binary(max_size=200),
                    joint_states.flatmap(lambda b: st.integers(0, len(b)).map(lambda n: b[:n])))


@pytest.fixture
def nodes(ros):
    """Plant, one controller and the manager on one harness (not stepped together)."""
    harness = ros(SHORT + NO_MATCH + ['output_dir:=/nonexistent/unused'])
    plant = harness.add(PlantNode(context=harness.context))
    controller = harness.add(ControllerNode(api.controller_node('x1'),
                                            context=harness.context))
    manager = harness.add(ManagerNode(context=harness.context))
    return harness, plant, controller, manager


@FUZZ
@given(data=st.lists(buffers, max_size=6))
def test_random_bytes_at_every_sample_callback(nodes, data):
    """Random or truncated CDR at every raw subscription: nothing raises, nothing steps."""
    harness, plant, controller, manager = nodes
    before = (plant.plant.state, plant.plant.sample, controller.runtime.next_sample)
    for buffer in data:
        plant._on_command(buffer)
        controller._on_state(buffer)
    # Idle nodes: no trial runs, so nothing may have moved.
    assert (plant.plant.state, plant.plant.sample, controller.runtime.next_sample) == before


uint32 = st.integers(min_value=0, max_value=2**32 - 1)
series = st.lists(floats, max_size=6)
axis_names = st.sampled_from(['x1', 'x2', 'y', 'z', ''])
plant_records = st.builds(
    lambda trial, attempt, instance, ts, axes: PlantRecord(
        trial=trial, attempt=attempt, instance=instance, sample_time=ts, axes=axes),
    st.sampled_from([0, 1, 2]), st.sampled_from([0, 1, 2]), st.sampled_from(['', 'p1', 'p2']),
    st.sampled_from([0.001, 0.002, float('nan')]),
    st.lists(st.builds(lambda axis, p, v, f, c: PlantAxisSeries(
        axis=axis, position=p, velocity=v, force=f, command=c),
        axis_names, series, series, series, series), max_size=4))
controller_records = st.builds(
    lambda trial, attempt, axis, ts, columns: ControllerRecord(
        trial=trial, attempt=attempt, axis=axis, instance='c1', law='gist', sample_time=ts,
        **dict(zip(CONTROLLER_SERIES, columns))),
    st.sampled_from([0, 1, 2]), st.sampled_from([0, 1, 2]), axis_names,
    st.sampled_from([0.001, 0.002]),
    st.lists(series, min_size=len(CONTROLLER_SERIES), max_size=len(CONTROLLER_SERIES)))


@FUZZ
@given(records=st.lists(st.one_of(plant_records, controller_records), max_size=4))
def test_random_trial_records_are_refused_or_kept_never_raise(nodes, records):
    """A record of any shape: refused with a reason, or kept only if it fits this attempt."""
    harness, plant, controller, manager = nodes
    manager.begin_attempt(AttemptId(1, 1))
    manager.instances.clear()
    manager.remember_instance(api.PLANT_NODE, 'p1')
    ts = manager.scenario.timing.sample_time
    for msg in records:
        if isinstance(msg, PlantRecord):
            manager._on_record('plant', 'plant record', msg)
        else:
            manager._on_record('x1', 'x1 record', msg)
    for name, kind, read in (('plant', PlantRecord, plant_record_from_message),
                             ('x1', ControllerRecord, controller_record_from_message)):
        readable = []
        for msg in records:
            if isinstance(msg, kind) and fits_record(msg, ts):
                with contextlib.suppress(RecordError):
                    readable.append(read(msg, 'check'))
        kept = manager.records.get(name)
        if readable:  # the first record that fits is kept, as it came
            assert kept is not None
            assert np.array_equal(kept.data, readable[0].data, equal_nan=True), name
        else:
            assert kept is None, name
    assert manager.stale.get('record', 0) == sum((m.trial, m.attempt) != (1, 1)
                                                 for m in records)
    assert all(manager.record_problems)


def fits_record(msg, sample_time: float) -> bool:
    """Return True if a fuzzed record is of attempt 1.1, Ts, plant p1 or axis x1."""
    return ((msg.trial, msg.attempt) == (1, 1) and msg.sample_time == sample_time
            and (msg.instance == 'p1' if isinstance(msg, PlantRecord) else msg.axis == 'x1'))


@FUZZ
@given(text=st.one_of(st.text(max_size=300), st.just('{}'), st.just('[]'), st.just('null')),
       trial=uint32, attempt=uint32)
def test_random_memory_and_trial_messages(nodes, text, trial, attempt):
    """Garbage memory documents are refused with a reason; reset then refuses too."""
    harness, plant, controller, manager = nodes
    before = controller.runtime.announced
    controller._on_trial(TrialAnnouncement(trial=trial, attempt=attempt))
    if trial == 0 or attempt == 0:  # names no attempt: logged and ignored
        assert controller.runtime.announced == before
    else:
        assert controller.runtime.announced == AttemptId(trial, attempt)
    controller._on_memory(String(data=text))
    assert controller.runtime.offered is None
    assert controller.runtime.offer_error
    ok, message = controller.runtime.reset(controller.runtime.announced or AttemptId(1, 1))
    assert not ok and message


OPS = st.lists(st.sampled_from(['plant_reset', 'plant_start', 'controller_reset',
                                'plant_reset_other', 'plant_start_other',
                                'controller_reset_other',
                                'announce_1_1', 'announce_1_2', 'announce_2_1', 'memory_1',
                                'memory_bad', 'reference', 'reference_bad']),
               max_size=12)


OTHER = AttemptId(7, 3)
"""An attempt no op announces: a request for it is always refused."""


def request(service, attempt: AttemptId):
    """Return a Reset or StartTrial request for ``attempt``."""
    return service.Request(trial=attempt.trial, attempt=attempt.attempt)


@FUZZ
@given(ops=OPS)
def test_random_service_calls_follow_the_state_machine(nodes, ops):
    """Any order of calls: each answer agrees with the state, nothing raises."""
    harness, plant, controller, manager = nodes
    fingerprint = load_scenario(overrides=SHORT).learning_fingerprint()
    good = encode_memory(LearningMemory(1, np.zeros((5, 3)), fingerprint))
    for op in ops:
        if op.startswith('announce_'):
            trial, attempt = (int(x) for x in op.split('_')[1:])
            plant._on_trial(announcement_message(AttemptId(trial, attempt)))
            controller._on_trial(announcement_message(AttemptId(trial, attempt)))
        elif op == 'memory_1':
            controller._on_memory(String(data=good))
        elif op == 'memory_bad':
            controller._on_memory(String(data=good.replace('0.0', '1.0', 1)))
        elif op.startswith('reference'):
            stamps = [k * 10**6 for k in range(5 if op == 'reference' else 4)]
            controller.runtime.offer_reference(stamps, [0.0] * len(stamps),
                                               [0.0] * len(stamps), 'test')
        elif op.startswith('plant_reset'):
            session = plant.session
            asked = OTHER if op.endswith('_other') else session.announced or AttemptId(1, 1)
            # The manager's reset wins, but over a repeat of the running attempt's own.
            repeat = session.state == api.STATE_RUNNING and session.announced == session.attempt
            expected = session.announced == asked and not repeat
            answer = plant._on_reset(request(Reset, asked), Reset.Response())
            assert answer.success == expected, answer.message
            assert answer.message
            if expected:
                assert session.state == api.STATE_READY and session.attempt == session.announced
        elif op.startswith('plant_start'):
            session = plant.session
            asked = OTHER if op.endswith('_other') else session.attempt or AttemptId(1, 1)
            was, same = session.state, session.announced == session.attempt == asked
            answer = plant._on_start(request(StartTrial, asked), StartTrial.Response())
            assert answer.success == (was in (api.STATE_READY, api.STATE_RUNNING) and same), \
                answer.message
            if answer.success and was == api.STATE_READY:
                assert session.state == api.STATE_RUNNING and plant.plant.sample == 0
        else:
            runtime = controller.runtime
            asked = OTHER if op.endswith('_other') else runtime.announced or AttemptId(1, 1)
            # A reset again of the running attempt is refused only after its sample 0.
            repeat = runtime.running and runtime.announced == runtime.attempt \
                and runtime.next_sample > 0
            expected = (controller.connected() is None
                        and not repeat and runtime.announced == asked
                        and runtime.offered is not None
                        and runtime.reference is not None
                        and runtime.offered.trial == runtime.announced.trial)
            answer = controller._on_reset(request(Reset, asked), Reset.Response())
            assert answer.success == expected, answer.message
            if answer.success:
                assert (answer.trial, answer.attempt) == (asked.trial, asked.attempt)


def test_out_of_range_parameters_at_run_time(nodes):
    """Structural values are read-only; gains out of range are refused with a reason."""
    harness, plant, controller, manager = nodes
    for node, name, value in [(plant, 'sample_time', 0.002), (plant, 'plant.m_e', 1.0),
                              (controller, 'samples_per_trial', 10),
                              (plant, 'watchdog_timeout', 1.0)]:
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and 'read-only' in result.reason.lower(), name
    for name, value in [('controller.k1', -0.1), ('controller.u_max', 0.0),
                        ('controller.epsilon', float('nan'))]:
        result = controller.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful, name
        assert result.reason
    assert controller.runtime.pending_gains is None


def test_safety_envelope_trips_to_zero_force(tmp_path):
    """A carriage beyond the travel limit stops the trial with the reason."""
    out = tmp_path / 'trip'
    code = cli.main(['--backend', 'offline', '--trials', '1', '--out', str(out), '--quiet',
                     '--set', 'plant.travel_limit:=0.05'])
    assert code == 2
    summary = results.load_summary(out)
    assert summary['status'] == 'failed'
    assert 'travel limit' in summary['reason'] and 'beyond +-0.05 m' in summary['reason']


def test_plant_node_trips_on_a_huge_command(nodes):
    """A finite command beyond the current limit aborts the trial with zero force."""
    harness, plant, controller, manager = nodes
    plant._on_trial(announcement_message(AttemptId(1, 1)))
    assert plant._on_reset(request(Reset, AttemptId(1, 1)), Reset.Response()).success
    assert plant._on_start(request(StartTrial, AttemptId(1, 1)),
                           StartTrial.Response()).success
    for axis, u in (('x1', 0.0), ('x2', 1e6), ('y', 0.0)):
        plant._on_command(encode_joint_state(0, [axis], effort=[u]))
    assert plant.session.state == api.STATE_ABORTED
    assert 'current limit: x2' in plant.session.reason and 'zero force' in plant.session.reason
    assert plant.plant.applied_force == (0.0, 0.0, 0.0) and plant.plant.sample == 0


def test_security_enabled_fails_fast_with_the_reason(tmp_path):
    """ROS_SECURITY_ENABLE=true: every node stops at once and explains why."""
    env = dict(os.environ, ROS_SECURITY_ENABLE='true')
    code = ('import sys; from gantry_sim.plant_node import main; sys.exit(main())')
    done = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2
    assert 'DDS-Security' in done.stderr and 'Docker' in done.stderr


def test_output_folders_are_not_world_writable(tmp_path):
    """The results folders get the user's permissions, never world-writable."""
    out = tmp_path / 'perm'
    old = os.umask(0)  # even with a permissive umask
    try:
        assert cli.main(['--backend', 'offline', '--trials', '1', '--out', str(out),
                         '--quiet', '--set', 'samples_per_trial:=50', '--set',
                         'timing.allow_short_trial:=true']) == 0
    finally:
        os.umask(old)
    for folder in (out, out / results.SERIES_DIR, out / results.MEMORY_DIR):
        mode = stat.S_IMODE(folder.stat().st_mode)
        assert not mode & stat.S_IWOTH, oct(mode)
