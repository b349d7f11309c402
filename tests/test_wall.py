"""
The wall-clock mode on the node graph: accounting and bounds, never bits.

The trials here run at Ts = 20 ms (50 Hz, 75 samples in 1.5 s), so that a command has 20 ms
to arrive: on the development machine a sample costs the one-process graph about 0.8 ms of
CPU on the wall clock, a margin of 25x, which a machine 3x slower leaves at 8x. What misses a
deadline there without an injected delay is a scheduler stall of a loaded machine. Measured
at Ts = 10 ms: beside the fault loop (load average 5 to 7 on 2 cores) 0 to 3 per axis and
trial; beside the fault loop and a whole test run (load average about 10) one attempt of the
one-process layout missed 16 of its first 25 samples, and composed learning ended 2.3x
lock-step's best. At 20 ms the same stall costs half the samples; MISS_TOLERANCE (20 % of
the samples, 300 ms of stalls in a trial) allows for it.
"""

import json
import resource
from pathlib import Path

import numpy as np
import pytest

from gantry_common import interface as api
from gantry_experiments.bags.read import read_topic
from gantry_experiments.cli import experiment as cli
from gantry_experiments.runner.supervisor import run_graph
from ilc_core import results
from ilc_core.scenario_file import default_scenario_path

pytestmark = pytest.mark.graph

TS = 0.02
N = 75
WALL = [f'sample_time:={TS}', f'samples_per_trial:={N}', 'timing.mode:=wall']
"""A wall-clock scenario of 1.5 s trials at 50 Hz."""
MISS_TOLERANCE = 15
"""Deadlines an axis may miss in a trial (20 % of N) from load alone (module docstring)."""
NO_LIMIT = 'timing.max_overrun_fraction:=1.0'
LOOSE_LIMIT = 'timing.max_overrun_fraction:=0.2'
"""The limit of the trials without a fault: MISS_TOLERANCE of the samples."""


def delayed(axis: str, delay: float, every: int) -> list[str]:
    """Return the overrides that delay one controller's commands (its fault injection)."""
    node = api.controller_node(axis)
    return [f'{node}:fault.compute_delay:={delay}', f'{node}:fault.compute_every:={every}']


def check_accounting(entry: dict) -> None:
    """Check one wall-clock trial's figures against each other and the clock."""
    for axis in api.AXES:
        overruns = entry[f'wall_overruns_{axis}']
        assert 0 <= overruns <= N
        assert entry[f'wall_miss_rate_{axis}'] == overruns / N
        assert 0 <= entry[f'wall_skipped_{axis}'] <= overruns  # a skipped sample is held
    missed = sum(entry[f'wall_overruns_{a}'] for a in api.AXES)
    assert entry['wall_longest_miss_run'] <= missed
    assert (entry['wall_longest_miss_run'] == 0) == (missed == 0)
    # The pacer sleeps to t0 + k Ts, never less: the mean period is Ts or longer.
    assert entry['wall_period_mean'] >= TS * (1 - 1e-9)
    assert entry['wall_period_worst'] >= entry['wall_period_mean']
    assert 0.0 < entry['wall_latency_p50'] <= entry['wall_latency_p99'] <= \
        entry['wall_latency_max']
    # Every command that came while the trial ran is in the histogram, one bin each; only
    # one that missed its deadline can have come after the end.
    received = sum(entry['wall_latency_histogram'])
    assert len(api.AXES) * N - missed <= received <= len(api.AXES) * N
    width = entry['wall_latency_bin_width']
    assert width > 0 and len(entry['wall_latency_histogram']) * width >= 1e-3


def fifo_allowed(priority: int) -> bool:
    """Return whether Linux lets this process ask for SCHED_FIFO at ``priority``."""
    soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
    if soft == resource.RLIM_INFINITY or soft >= priority:
        return True
    caps = next(line for line in Path('/proc/self/status').read_text().splitlines()
                if line.startswith('CapEff:'))
    return bool(int(caps.split()[1], 16) >> 23 & 1)  # CAP_SYS_NICE


REFUSED = 'timing.realtime asked for more than this system allows'
"""How a node's one real-time warning begins (gantry_common.realtime.warning_text)."""


@pytest.mark.parametrize('layout, bags, realtime', [('one_process', 'none', False),
                                                    ('composed', 'mcap', True)])
def test_wall_clock_trials_complete_learn_and_count_their_deadlines(tmp_path, domain_id,
                                                                    layout, bags, realtime):
    """4 trials: every figure consistent, few misses, learning converges; the bag agrees."""
    out = tmp_path / 'wall'
    options = ['timing.realtime:=true'] if realtime else []
    assert run_graph(default_scenario_path(), WALL + [LOOSE_LIMIT, *options], 4, out, layout,
                     domain_id=domain_id, bag_storage=bags) == 0
    result = results.load_summary(out)
    assert result['status'] == 'complete', result.get('reason')
    assert result['config']['timing']['mode'] == 'wall'
    assert result['config']['timing']['realtime'] is realtime
    # Real time: granted here, or refused with one warning per node naming the rtprio limit.
    logs = {p.stem: p.read_text() for p in (out / 'logs').glob('*.log')}
    warned = {name for name, text in logs.items() if REFUSED in text}
    if realtime and not fifo_allowed(50):
        assert warned == {name for name in logs if name != api.MANAGER_NODE}, warned
        assert all('rtprio limit' in logs[name] for name in warned)
    else:
        assert warned == set(), warned
    entries = result['iterations']
    for entry in entries:
        check_accounting(entry)
        for axis in api.AXES:
            assert entry[f'wall_overruns_{axis}'] <= MISS_TOLERANCE, (entry['iteration'], axis)
    if bags != 'none':  # the plant's last status, in the bag, holds the same figures
        for entry in entries:
            bag = out / results.BAGS_DIR / results.bag_name(entry["iteration"])
            ((_, status),) = read_topic(bag, api.TRIAL_STATUS)
            assert status.wall.mode == 'wall'
            assert list(status.wall.overruns) == [entry[f'wall_overruns_{a}'] for a in api.AXES]
            assert status.wall.latency_p99 == entry['wall_latency_p99']
            assert list(status.wall.latency_histogram) == entry['wall_latency_histogram']
    metrics = (out / results.METRICS).read_text().splitlines()
    assert 'wall_overruns_x1' in metrics[0].split(',') and len(metrics) == 5
    # Learning on the wall clock: the error falls as in lock-step, to a best within 2x of
    # lock-step's best. (Trial by trial it is not bounded so: at 50 Hz lock-step's own error
    # grows again after trial 3, and a held command can make it grow faster.)
    lockstep = tmp_path / 'lockstep'
    assert cli.main(['--backend', 'offline', '--trials', '4', '--out', str(lockstep), '--quiet',
                     *(x for o in WALL[:2] for x in ('--set', o))]) == 0
    reference = [e['maxae'] for e in results.load_summary(lockstep)['iterations']]
    maxae = [e['maxae'] for e in entries]
    assert min(maxae[1:]) < 0.5 * maxae[0], maxae
    assert min(maxae) <= 2.0 * min(reference), (maxae, reference)


def delayed_trial(out: Path, domain_id: int, delay: float, every: int, layout: str,
                  bags: str) -> dict:
    """Run one trial with x1 delayed on every ``every``-th sample; return its checked entry."""
    overrides = WALL + [NO_LIMIT, *delayed('x1', delay, every)]
    assert run_graph(default_scenario_path(), overrides, 1, out, layout,
                     domain_id=domain_id, bag_storage=bags) == 0
    (entry,) = results.load_summary(out)['iterations']
    check_accounting(entry)
    return entry


def test_a_compute_delay_gives_the_overruns_it_implies(tmp_path, domain_id):
    """x1 late by 1.5 Ts on every 10th sample: exactly those overruns, the others none."""
    every = 10
    late = len(range(0, N, every))
    entry = delayed_trial(tmp_path / 'delay', domain_id, 1.5 * TS, every, 'processes', 'none')
    # A delayed command comes 1.5 Ts after its state: past its deadline, always. The next
    # sample's state waits 0.5 Ts behind it and still has 0.5 Ts (10 ms) left.
    assert late <= entry['wall_overruns_x1'] <= late + MISS_TOLERANCE
    assert entry['wall_overruns_x2'] <= MISS_TOLERANCE
    assert entry['wall_overruns_y'] <= MISS_TOLERANCE
    assert entry['wall_latency_max'] >= 1.5 * TS


def test_a_controller_late_by_more_than_a_period_skips_the_states_overtaken(tmp_path,
                                                                           domain_id):
    """x1 late by 2.5 Ts on every 30th sample: it acts on the newest state, skipping one."""
    every = 30
    late = len(range(0, N, every))
    out = tmp_path / 'skip'
    entry = delayed_trial(out, domain_id, 2.5 * TS, every, 'composed', 'mcap')
    # While x1 sleeps past sample k's deadline, the states of k + 1 and k + 2 come (at 1 and
    # 2 Ts); it wakes at 2.5 Ts and takes k + 2 only, skipping k + 1: one per delay when the
    # machine keeps 0.5 Ts (10 ms) of margin. A loaded one may keep less, or skip more.
    skipped = entry['wall_skipped_x1']
    assert 1 <= skipped <= late + MISS_TOLERANCE, entry
    assert entry['wall_overruns_x1'] >= late + skipped  # the late ones, and every skipped one
    for axis in ('x2', 'y'):
        assert entry[f'wall_skipped_{axis}'] <= MISS_TOLERANCE
    # The trial was kept with its skipped rows filled; its bag has no x1 command there.
    bag = out / results.BAGS_DIR / results.bag_name(1)
    commands = [tuple(msg.name) for _, msg in read_topic(bag, api.COMMAND)]
    assert commands.count(('x1',)) == N - skipped
    assert commands.count(('y',)) == N - entry['wall_skipped_y']


def test_too_many_overruns_abort_every_attempt_and_store_nothing(tmp_path, domain_id):
    """x1 late every other sample passes the 2 % limit: each attempt aborted, none kept."""
    out = tmp_path / 'over'
    overrides = WALL + delayed('x1', 1.5 * TS, 2)
    assert run_graph(default_scenario_path(), overrides, 1, out, 'one_process',
                     domain_id=domain_id, bag_storage='none') != 0
    result = results.load_summary(out)
    assert result['status'] == 'failed' and result['iterations'] == []
    reasons = [a['reason'] for a in result['aborted_attempts']]
    assert len(reasons) == 3  # max_attempts
    limit = int(0.02 * N)
    for reason in reasons:
        assert 'missed' in reason and f'more than 0.02 of the {N} samples' in reason, reason
        missed = int(reason.split(' missed ')[1].split()[0])
        assert missed == limit + 1, reason
    assert not list((out / results.MEMORY_DIR).glob('memory_for_trial_0002*'))
    series = out / results.SERIES_DIR
    assert not series.exists() or not list(series.iterdir())


def test_the_watchdog_aborts_on_a_controller_that_stops_answering(tmp_path, domain_id):
    """A controller silent for 1 s: zero force and the abort after watchdog_timeout's samples."""
    out = tmp_path / 'stall'
    overrides = WALL + [NO_LIMIT, f'{api.PLANT_NODE}:watchdog_timeout:=0.1',
                        *delayed('y', 1.0, 100)]
    assert run_graph(default_scenario_path(), overrides, 1, out, 'processes',
                     domain_id=domain_id, bag_storage='none') != 0
    reasons = [a['reason'] for a in results.load_summary(out)['aborted_attempts']]
    assert reasons, results.load_summary(out)
    samples = int(np.ceil(0.1 / TS))
    for reason in reasons:
        assert f'no command from y for {samples} consecutive samples' in reason, reason
        assert 'zero force applied' in reason


def test_the_offline_backend_refuses_the_wall_clock(tmp_path, capsys):
    """Only the graph runs on the wall clock; the refusal says what to use instead."""
    assert cli.main(['--backend', 'offline', '--trials', '1', '--out', str(tmp_path / 'o'),
                     '--clock', 'wall', '--quiet']) == 2
    err = capsys.readouterr().err
    assert "timing.mode = 'wall'" in err and '--backend graph' in err


def trial_holding(sample: tuple[int, bytes], series: dict[int, dict]) -> int:
    """Return the trial whose series holds this state (its stamp is found in every trial)."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    stamp, payload = sample
    k = round(stamp * 1e-9 / TS)
    position = deserialize_message(payload, JointState).position[0]
    (trial,) = [n for n, rows in series.items() if rows['pos_x1'][k] == position]
    return trial


def test_the_live_view_serves_a_wall_clock_run_which_resumes_on_the_wall_clock(tmp_path,
                                                                             domain_id):
    """--live serves the states the plant published; --resume adds a trial, on the wall clock."""
    from gantry_experiments.runner.supervisor import LiveOptions
    from ilc_core.results import read_series
    from test_live import Viewer, check_states, free_port, split_trials
    out = tmp_path / 'wall'
    port = free_port()
    viewer = Viewer(port, {api.JOINT_STATES}, [api.JOINT_STATES])
    try:
        assert run_graph(default_scenario_path(), WALL + [LOOSE_LIMIT], 2, out, 'one_process',
                         domain_id=domain_id, bag_storage='none',
                         live=LiveOptions(port=port)) == 0
        assert viewer.error is None, repr(viewer.error)
    finally:
        viewer.close()
    first = results.load_summary(out)['iterations']
    received = split_trials(viewer.messages[api.JOINT_STATES])
    assert received, 'no state received'
    series = {n: read_series(out / results.SERIES_DIR / results.series_file_name(n))
              for n in (1, 2)}
    for samples in received:
        check_states(samples, series[trial_holding(samples[-1], series)])
    assert run_graph(default_scenario_path(), WALL + [LOOSE_LIMIT], 3, out, 'one_process',
                     domain_id=domain_id, bag_storage='none', resume=True) == 0
    resumed = results.load_summary(out)
    assert resumed['status'] == 'complete', resumed.get('reason')
    assert resumed['config']['timing']['mode'] == 'wall'
    assert [e['iteration'] for e in resumed['iterations']] == [1, 2, 3]
    assert resumed['iterations'][:2] == first  # what ran before is kept as it was
    check_accounting(resumed['iterations'][2])
