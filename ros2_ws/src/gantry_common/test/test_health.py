"""The health each node reports on /diagnostics: levels, names, values; /diagnostics unguarded."""

from gantry_common import interface as api
from gantry_common.health import (ERROR, HARDWARE_ID, HEALTH_PERIOD, OK, WARN,
                                  controller_health, manager_health, plant_health)
from gantry_common.integrity import foreign_publishers
from gantry_common.status import TrialStatus


def test_the_plant_warns_on_an_aborted_attempt_and_on_refused_commands():
    """OK while running clean; WARN with the reason once aborted, or once it refused one."""
    running = TrialStatus(state=api.STATE_RUNNING, trial=3, attempt=1, samples_done=120,
                          instance='abc')
    health = plant_health(running, 1500, 'lockstep', None)
    assert (health.level, health.name, health.hardware_id) == (OK, 'gantry_sim: trial',
                                                               HARDWARE_ID)
    values = dict(health.values)
    assert values['trial'] == '3' and values['samples_done'] == '120'
    assert [values[f'overruns_{a}'] for a in api.AXES] == ['0', '0', '0']
    aborted = TrialStatus(state=api.STATE_ABORTED, trial=3, attempt=1, reason='watchdog')
    health = plant_health(aborted, 1500, 'wall', (4, 0, 7))
    assert (health.level, health.message) == (WARN, 'aborted: watchdog')
    assert dict(health.values)['overruns_y'] == '7' and dict(health.values)['clock'] == 'wall'
    refused = TrialStatus(state=api.STATE_RUNNING, trial=1, attempt=1, rejected={'nan': 1})
    assert plant_health(refused, 1500, 'lockstep', None).level == WARN


def test_a_controller_reports_errors_above_refusals():
    """A fault (abort asked) is ERROR, a refused memory WARN, an idle controller OK."""
    def health(fault=None, refused=None, trial=None):
        return controller_health('x2', 'gist', trial is not None, trial, trial and 1, 5, 0,
                                 0, fault, refused, 'id')
    idle = health()
    assert (idle.level, idle.message, idle.hardware_id) == (OK, 'idle', f'{HARDWARE_ID}/x2')
    assert idle.name == 'gist_controller_x2: law'
    assert dict(idle.values)['trial'] == ''  # none yet
    assert health(trial=2).message == 'running, trial 2 attempt 1'
    assert health(refused='memory refused').level == WARN
    assert health(fault='conflict', refused='memory refused').level == ERROR
    assert health(fault='conflict').message == 'conflict'


def test_the_manager_reports_its_failure():
    """ERROR with the failure; WARN with the first refused record; else its attempt."""
    assert manager_health(None, None, 8, 0, 0, [], '').message == 'starting'
    running = manager_health(2, 1, 8, 3, 1, [], '')
    assert (running.level, running.message) == (OK, 'trial 2 attempt 1 of 8 trials')
    assert dict(running.values)['records_received'] == '3'
    assert manager_health(2, 1, 8, 3, 0, ['bad record'], '').level == WARN
    failed = manager_health(2, 3, 8, 0, 0, ['bad record'], 'plant gone')
    assert (failed.level, failed.message) == (ERROR, 'plant gone')


def test_diagnostics_is_not_a_guarded_topic():
    """Any node may publish on /diagnostics: the foreign-publisher guard never looks there."""
    assert api.DIAGNOSTICS not in api.expected_publishers()
    observed = {api.DIAGNOSTICS: [('some_monitor', '/'), ('gantry_sim', '/elsewhere')]}
    assert foreign_publishers(observed) == []


def test_health_goes_out_once_a_second_as_diagnostic_updater_sends_it():
    """1 Hz, reliable, volatile, depth 10 (what graph.md states)."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from gantry_common.qos import diagnostics_qos
    assert HEALTH_PERIOD == 1.0
    qos = diagnostics_qos()
    assert (qos.depth, qos.reliability, qos.durability) == (
        10, ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)
