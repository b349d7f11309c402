"""The plant on the wall clock: what came in time is applied, what did not is held."""

import numpy as np
import pytest

from gantry_common import interface as api
from gantry_common.attempt import AttemptId
from gantry_sim.plant import GantryPlant
from gantry_sim.session import ENDED, STEPPED, PlantSession
from gantry_sim.wall_session import WallPlantSession
from ilc_core.scenario_file import load_scenario

TS = 1e-3
T0 = 100.0


def started(session):
    session.announce(AttemptId(1, 1))
    assert session.reset(AttemptId(1, 1))[0]
    assert session.start(AttemptId(1, 1), T0)[0]
    return session


def scenario(samples: int, overrides=()):
    return load_scenario(overrides=[f'samples_per_trial:={samples}',
                                    'timing.allow_short_trial:=true', *overrides])


def wall_session(samples: int, watchdog: float = 0.5, fraction: float = 1.0, overrides=()):
    sc = scenario(samples, overrides)
    return started(WallPlantSession(GantryPlant(sc.plant, sc.timing), sc.timing, watchdog,
                                    'w', fraction))


def lockstep_session(samples: int, overrides=()):
    sc = scenario(samples, overrides)
    return started(PlantSession(GantryPlant(sc.plant, sc.timing), sc.timing, 0.5, 'l'))


def command(k: int) -> tuple[float, float, float]:
    """A command that changes every sample, so that a held one shows."""
    return (0.3 * np.sin(k / 3), -0.2 * np.cos(k / 5), 0.1 * k / 10)


def run_wall(session, samples: int, missing: set[tuple[str, int]]):
    """Send every command in time but those in ``missing``; return the events of the ticks."""
    events = []
    for k in range(samples):
        now = T0 + k * TS
        for axis, u in zip(api.AXES, command(k)):
            if (axis, k) not in missing:
                assert session.offer(session.timing.stamp_ns(k), [axis], [u],
                                     now + 2e-4) is None
        events.append(session.tick(now + TS))
        if events[-1] == ENDED:
            break
    return events


def run_lockstep(session, commands):
    for k, currents in enumerate(commands):
        for axis, u in zip(api.AXES, currents):
            event = session.offer(session.timing.stamp_ns(k), [axis], [u], 0.0)
        assert event in (STEPPED, ENDED)


def test_in_time_the_wall_clock_plant_is_the_lockstep_plant_bit_for_bit():
    samples = 30
    wall = wall_session(samples)
    assert run_wall(wall, samples, set()) == [STEPPED] * (samples - 1) + [ENDED]
    lock = lockstep_session(samples)
    run_lockstep(lock, [command(k) for k in range(samples)])
    assert wall.state == lock.state == api.STATE_DONE
    assert np.array(wall.plant.state).tobytes() == np.array(lock.plant.state).tobytes()
    assert wall.record().data.tobytes() == lock.record().data.tobytes()
    figures = wall.figures()
    assert figures.overruns == (0, 0, 0) and figures.samples == samples


def applied_commands(samples: int, missing: set[tuple[str, int]]) -> list[list[float]]:
    """Return the currents the plant applies: command(k), or the axis's last one if missing."""
    applied = [list(command(k)) for k in range(samples)]
    for axis, k in sorted(missing, key=lambda m: m[1]):
        j = api.AXES.index(axis)
        applied[k][j] = applied[k - 1][j]
    return applied


def test_a_missed_command_is_held_and_counted():
    samples = 12
    missing = {('x2', 4), ('x2', 5), ('y', 9)}
    wall = wall_session(samples)
    run_wall(wall, samples, missing)
    applied = applied_commands(samples, missing)
    lock = lockstep_session(samples)
    run_lockstep(lock, applied)
    assert wall.state == api.STATE_DONE
    assert np.array(wall.plant.state).tobytes() == np.array(lock.plant.state).tobytes()
    figures = wall.figures()
    assert figures.overruns == (0, 2, 1)
    assert figures.longest_miss_run == 2
    assert wall.held() == {'x1': (), 'x2': (4, 5), 'y': (9,)}


def test_a_command_delay_acts_on_the_currents_the_wall_clock_applied():
    """Delay d on the wall clock: the undelayed plant fed the applied (held) u(k - d)."""
    samples, delay = 12, 2
    missing = {('x1', 3), ('y', 7), ('y', 8)}
    wall = wall_session(samples, overrides=[f'plant.command_delay:={delay}'])
    run_wall(wall, samples, missing)
    applied = applied_commands(samples, missing)
    lock = lockstep_session(samples)
    run_lockstep(lock, [[0.0] * 3] * delay + applied[:-delay])
    assert wall.state == api.STATE_DONE
    assert np.array(wall.plant.state).tobytes() == np.array(lock.plant.state).tobytes()
    measured = wall.record().block('pos_x1', 9)  # positions, velocities, forces
    assert measured.tobytes() == lock.record().block('pos_x1', 9).tobytes()
    assert wall.record().block('u_x1', 3).tolist() == applied  # as taken, before the delay


def test_the_watchdog_aborts_after_its_timeout_in_consecutive_misses():
    wall = wall_session(50, watchdog=0.003)
    assert wall.watchdog_samples == 3
    events = run_wall(wall, 50, {('x1', k) for k in range(10, 50)})
    assert events[-1] == ENDED and len(events) == 13  # the third miss, at sample 12
    assert wall.state == api.STATE_ABORTED
    assert 'no command from x1 for 3 consecutive samples (to sample 12' in wall.reason
    assert wall.reason.endswith('zero force applied')
    assert wall.plant.applied_force == (0.0, 0.0, 0.0)


def test_overruns_past_the_limit_abort_the_attempt():
    wall = wall_session(20, fraction=0.1)  # at most 2 of 20 samples
    events = run_wall(wall, 20, {('y', 3), ('y', 8), ('y', 15)})
    assert events[-1] == ENDED and len(events) == 16
    assert 'y missed 3 deadlines by sample 15, more than 0.1 of the 20 samples' in wall.reason


def test_a_late_command_is_no_refusal_and_a_bad_one_still_aborts():
    wall = wall_session(5)
    stamp = wall.timing.stamp_ns
    for axis in api.AXES:
        wall.offer(stamp(0), [axis], [0.0], T0)
    assert wall.tick(T0 + TS) == STEPPED
    assert wall.offer(stamp(0), ['x1'], [0.5], T0 + 1.5 * TS) is None  # late for sample 0
    assert wall.state == api.STATE_RUNNING and not any(wall.status().rejected.values())
    assert wall.offer(stamp(1), ['x1'], [float('inf')], T0 + 1.6 * TS) == ENDED
    assert 'non-finite' in wall.reason
    assert wall.tick(T0 + 2 * TS) is None


def test_the_limits_are_checked():
    sc = scenario(5)
    with pytest.raises(ValueError, match='max_overrun_fraction = 1.5: must be in 0..1'):
        WallPlantSession(GantryPlant(sc.plant, sc.timing), sc.timing, 0.5, 'w', 1.5)


def test_no_collection_runs_inside_a_trial_and_one_forced_is_counted():
    """From start to end the collector is off; the trial's figures count a forced one."""
    import gc
    session = wall_session(5)
    assert not gc.isenabled()
    gc.collect()  # a collection all the same (a library's, say)
    assert session.figures().collections == 1
    assert run_wall(session, 5, set())[-1] == ENDED
    assert gc.isenabled()
    assert session.figures().collections == 1  # the ended trial keeps its count
    aborted = wall_session(5)
    aborted.request_abort('test')
    assert gc.isenabled() and aborted.figures().collections == 0


def test_the_health_counts_the_overruns_on_the_wall_clock_only():
    """/diagnostics: the wall session's overruns per axis, lock-step's zeros."""
    session = wall_session(20)
    run_wall(session, 20, {('x2', 5), ('x2', 6), ('y', 9)})
    values = dict(session.health().values)
    assert (values['clock'], values['overruns_x1'], values['overruns_x2'],
            values['overruns_y']) == ('wall', '0', '2', '1')
    assert values['overruns_x2'] == str(session.figures().overruns[1])
    plain = dict(lockstep_session(20).health().values)
    assert (plain['clock'], plain['overruns_x2'], plain['state']) == ('lockstep', '0', 'running')
