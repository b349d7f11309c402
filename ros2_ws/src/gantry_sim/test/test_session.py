"""The plant's trial protocol: the manager's reset wins, a repeated one does not restart."""

from gantry_common import interface as api
from gantry_common.attempt import AttemptId
from ilc_core.scenario_file import load_scenario
from gantry_sim.plant import GantryPlant
from gantry_sim.session import STEPPED, PlantSession


def session() -> PlantSession:
    """Return an idle plant session of a 5-sample scenario."""
    scenario = load_scenario(overrides=['samples_per_trial:=5', 'timing.allow_short_trial:=true'])
    return PlantSession(GantryPlant(scenario.plant, scenario.timing), scenario.timing, 0.5,
                        'abc')


def run_to(s: PlantSession, samples: int) -> None:
    """Step ``samples`` samples with zero commands."""
    for k in range(samples):
        for axis in api.AXES:
            event = s.offer(s.timing.stamp_ns(k), [axis], [0.0], 0.0)
        assert event == STEPPED


def test_answers_name_the_attempt_they_are_for():
    """Every answer begins with its attempt, so a manager can tell a stale one."""
    s = session()
    s.announce(AttemptId(2, 3))
    ok, message = s.reset(AttemptId(2, 3))
    assert ok and message == 'trial 2 attempt 3: reset (plant abc)'
    ok, message = s.start(AttemptId(2, 3), 0.0)
    assert ok and message == 'trial 2 attempt 3: started'
    assert s.status().attempt_id == AttemptId(2, 3)


def test_a_reset_for_another_attempt_stops_the_running_one():
    """The manager gave up on the running attempt: its reset wins, from the zero state."""
    s = session()
    s.announce(AttemptId(1, 1))
    assert s.reset(AttemptId(1, 1))[0] and s.start(AttemptId(1, 1), 0.0)[0]
    run_to(s, 2)
    ok, message = s.reset(AttemptId(1, 1))
    assert not ok and 'repeated reset of the running attempt is refused' in message
    assert s.state == api.STATE_RUNNING and s.sample == 2
    s.announce(AttemptId(1, 2))
    ok, message = s.reset(AttemptId(1, 2))
    assert ok and 'trial 1 attempt 1 (sample 2) was stopped' in message
    assert s.state == api.STATE_READY and s.sample == 0 and not any(s.plant.state)
    assert s.attempt == AttemptId(1, 2)


def test_a_start_asked_again_changes_nothing():
    """A repeated start of the running attempt says so and leaves the trial as it is."""
    s = session()
    s.announce(AttemptId(1, 1))
    assert s.reset(AttemptId(1, 1))[0] and s.start(AttemptId(1, 1), 0.0)[0]
    run_to(s, 1)
    ok, message = s.start(AttemptId(1, 1), 1.0)
    assert ok and message == 'trial 1 attempt 1: already running (sample 1)'
    assert s.sample == 1
    s.announce(AttemptId(1, 2))  # announced, not yet reset: neither attempt starts
    ok, message = s.start(AttemptId(1, 2), 1.0)
    assert not ok and message == ('cannot start trial 1 attempt 2: the plant is reset for '
                                  'trial 1 attempt 1; reset first')
    ok, message = s.start(AttemptId(1, 1), 1.0)
    assert not ok and 'call reset first' in message and s.sample == 1


def test_an_ended_attempt_is_reset_again():
    """After done or aborted, any reset is accepted (the manager's authority)."""
    s = session()
    s.announce(AttemptId(1, 1))
    assert s.reset(AttemptId(1, 1))[0] and s.start(AttemptId(1, 1), 0.0)[0]
    s.abort('test')
    assert s.reset(AttemptId(1, 1))[0] and s.state == api.STATE_READY


def test_a_request_for_an_attempt_not_announced_waits_for_the_announcement():
    """The request names its attempt; the plant resets only for the one announced."""
    s = session()
    ok, message = s.reset(AttemptId(1, 1))
    assert not ok and message == ('trial 1 attempt 1 asked for, but no trial is announced '
                                  'here; retry once the announcement has arrived')
    s.announce(AttemptId(1, 1))
    assert s.reset(AttemptId(1, 1))[0] and s.start(AttemptId(1, 1), 0.0)[0]
    run_to(s, 1)
    ok, message = s.reset(AttemptId(1, 2))  # the manager moved on; its announcement lags
    assert not ok and message.startswith('trial 1 attempt 2 asked for, but trial 1 attempt 1 '
                                         'is announced here')
    assert s.state == api.STATE_RUNNING and s.sample == 1
