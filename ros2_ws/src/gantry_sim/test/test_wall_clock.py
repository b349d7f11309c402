"""Wall-clock accounting against hand-made timelines and independent computations."""

import numpy as np
import pytest

from gantry_common.timing import Timing
from gantry_sim.wall_clock import (Pacer, WallClockAccount, WallGate, command_deadline,
                                   longest_run, step_time)

AXES = ('x1', 'x2', 'y')
TS = 1_000_000  # 1 ms in ns
T0 = 5_000_000_000


def run_timeline(samples: int, late: dict[str, set[int]], jitter_ns=None,
                 latency_ns: int = 200_000) -> WallClockAccount:
    """Step every sample on time (plus jitter); each axis answers after ``latency_ns``
    unless its sample is in ``late``, when it answers 1.5 periods after the deadline."""
    account = WallClockAccount(AXES, samples)
    jitter = np.zeros(samples, dtype=np.int64) if jitter_ns is None else jitter_ns
    for k in range(samples):
        now = step_time(T0, TS, k) + int(jitter[k])
        account.stepped(k, now)
        for axis in AXES:
            if k in late.get(axis, set()):
                account.held(axis, k)
                account.arrived(axis, k, command_deadline(T0, TS, k) + TS // 2)
            else:
                account.arrived(axis, k, now + latency_ns)
    return account


def test_the_deadline_of_a_command_is_the_next_step():
    assert step_time(T0, TS, 0) == T0
    assert step_time(T0, TS, 7) == T0 + 7 * TS
    assert command_deadline(T0, TS, 7) == step_time(T0, TS, 8)


def test_no_miss_gives_no_overrun_and_the_latency_exactly():
    figures = run_timeline(100, {}).figures()
    assert figures.overruns == (0, 0, 0)
    assert figures.longest_miss_run == 0
    assert figures.latency_p50 == figures.latency_p99 == figures.latency_max == pytest.approx(
        200e-6, abs=1e-15)
    assert figures.period_mean == pytest.approx(1e-3, abs=1e-15)
    assert figures.period_std == 0.0
    assert figures.period_worst == pytest.approx(1e-3, abs=1e-15)
    assert figures.samples == 100


def test_overruns_and_the_longest_run_count_what_was_missed():
    late = {'x1': {3, 4, 5, 40}, 'x2': {5, 6}, 'y': set()}
    account = run_timeline(60, late)
    figures = account.figures()
    assert figures.overruns == (4, 2, 0)
    # Samples with at least one miss: 3, 4, 5, 6 (x1 then x2), 40.
    assert figures.longest_miss_run == 4
    assert figures.total_overruns == 6
    assert figures.miss_rate() == (4 / 60, 2 / 60, 0.0)
    late_latency = TS + TS // 2  # from the step to half a period after the deadline
    assert figures.latency_max == pytest.approx(late_latency * 1e-9, abs=1e-15)
    assert [account.held_samples(a) for a in AXES] == [(3, 4, 5, 40), (5, 6), ()]
    assert figures.mode == 'wall'
    # The figures carry the default histogram, every received command in one bin or another.
    counts, edges = account.histogram()
    assert figures.latency_histogram == tuple(counts.tolist())
    assert figures.latency_bin_width == edges[1] - edges[0]
    assert sum(figures.latency_histogram) == account.latencies_ns().size


def test_the_watchdog_sees_consecutive_misses_and_a_good_command_ends_the_run():
    account = WallClockAccount(AXES, 10)
    for k in range(4):
        account.stepped(k, step_time(T0, TS, k))
        account.held('x2', k)
        assert account.consecutive_misses('x2') == k + 1
        assert account.consecutive_misses('x1') == 0
    account.stepped(4, step_time(T0, TS, 4))
    account.arrived('x2', 4, step_time(T0, TS, 4) + 10)
    assert account.consecutive_misses('x2') == 0
    assert account.overruns() == (0, 4, 0)


def test_a_late_command_stays_a_miss_and_a_redelivery_is_not_counted_twice():
    account = WallClockAccount(AXES, 3)
    account.stepped(0, T0)
    account.held('y', 0)
    account.held('y', 0)
    account.arrived('y', 0, T0 + 3 * TS)
    account.arrived('y', 0, T0 + 4 * TS)
    assert account.overruns() == (0, 0, 1)
    assert account.consecutive_misses('y') == 1
    np.testing.assert_array_equal(account.latencies_ns(), [3 * TS])


def test_figures_equal_numpy_on_a_random_timeline():
    rng = np.random.default_rng(7)
    samples = 500
    jitter = rng.integers(0, 300_000, samples)
    account = WallClockAccount(AXES, samples)
    latencies, steps = [], []
    for k in range(samples):
        now = step_time(T0, TS, k) + int(jitter[k])
        steps.append(now)
        account.stepped(k, now)
        for axis in AXES:
            delay = int(rng.integers(50_000, 900_000))
            latencies.append(delay)
            account.arrived(axis, k, now + delay)
    figures = account.figures()
    lat = np.array(latencies) * 1e-9
    per = np.diff(steps) * 1e-9
    assert figures.latency_p50 == pytest.approx(np.median(lat), rel=1e-12)
    assert figures.latency_p99 == pytest.approx(np.quantile(lat, 0.99), rel=1e-12)
    assert figures.latency_max == pytest.approx(lat.max(), rel=1e-12)
    assert figures.period_mean == pytest.approx(per.mean(), rel=1e-12)
    assert figures.period_std == pytest.approx(per.std(), rel=1e-9)
    assert figures.period_worst == pytest.approx(per.max(), rel=1e-12)
    counts, edges = account.histogram(bin_width=100e-6, bins=10)
    assert counts.sum() == 3 * samples
    assert counts[0] == np.count_nonzero(lat < 100e-6)
    assert edges[-1] == pytest.approx(1e-3)


def test_the_histogram_keeps_latencies_beyond_its_last_bin():
    account = WallClockAccount(AXES, 1)
    account.stepped(0, T0)
    for axis, delay in zip(AXES, (10_000, 20_000, 9 * TS)):
        account.arrived(axis, 0, T0 + delay)
    counts, _ = account.histogram(bin_width=50e-6, bins=4)
    assert counts.tolist() == [2, 0, 0, 1]


def test_bad_input_names_what_was_wrong():
    account = WallClockAccount(AXES, 5)
    with pytest.raises(ValueError, match="axis 'z' is not one of x1, x2, y"):
        account.held('z', 0)
    with pytest.raises(ValueError, match='sample 5 is outside 0..4'):
        account.stepped(5, T0)
    with pytest.raises(ValueError, match='before its state was sent'):
        account.arrived('x1', 1, T0)
    with pytest.raises(ValueError, match='at least one sample'):
        WallClockAccount(AXES, 0)


def test_longest_run():
    assert longest_run(np.array([], dtype=bool)) == 0
    assert longest_run(np.array([1, 1, 0, 1, 1, 1, 0])) == 3
    assert longest_run(np.ones(5)) == 5


TIMING = Timing(sample_time=1e-3, samples_per_trial=6)


def command(k: int, axis: str, value: float, gate: WallGate, now: int) -> str | None:
    return gate.offer(TIMING.stamp_ns(k), [axis], [value], now)


def test_the_wall_gate_applies_what_came_and_holds_what_did_not():
    gate = WallGate(TIMING)
    gate.open(0, T0)
    assert command(0, 'x1', 1.0, gate, T0 + 100) is None
    assert command(0, 'y', 3.0, gate, T0 + 200) is None
    assert gate.close() == (1.0, 0.0, 3.0)  # x2 never commanded: zero held
    gate.open(1, T0 + TS)
    assert command(0, 'x2', 2.0, gate, T0 + TS + 50) is None  # late: dropped, not refused
    assert command(1, 'x2', 5.0, gate, T0 + TS + 60) is None
    assert gate.close() == (1.0, 5.0, 3.0)  # x1 and y hold their last currents
    assert gate.account.overruns() == (1, 1, 1)
    assert gate.late == 1
    assert not gate.gate.rejected
    np.testing.assert_array_equal(np.sort(gate.account.latencies_ns()),
                                  [60, 100, 200, TS + 50])


def test_the_wall_gate_keeps_the_lockstep_rules():
    gate = WallGate(TIMING)
    gate.open(0, T0)
    assert 'future command' in command(2, 'x1', 1.0, gate, T0)
    assert 'non-finite' in command(0, 'x1', float('nan'), gate, T0)
    assert command(0, 'x1', 1.0, gate, T0 + 10) is None
    assert command(0, 'x1', 1.0, gate, T0 + 20) is None  # redelivery: latency kept once
    assert 'conflicting' in command(0, 'x1', 2.0, gate, T0 + 30)
    assert gate.gate.redeliveries == 1
    np.testing.assert_array_equal(gate.account.latencies_ns(), [10])
    with pytest.raises(RuntimeError, match='sample 0 is still open'):
        gate.open(1, T0 + TS)
    gate.close()
    with pytest.raises(RuntimeError, match='no sample is open'):
        gate.close()


class FakeClock:
    """A monotonic clock that moves only when slept on or pushed."""

    def __init__(self, now: int, oversleep: int = 0) -> None:
        self.now = now
        self.oversleep = oversleep
        self.sleeps: list[float] = []

    def __call__(self) -> int:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += round(seconds * 1e9) + self.oversleep


def test_the_pacer_sleeps_to_each_steps_time_and_does_not_drift():
    clock = FakeClock(T0, oversleep=30_000)  # every sleep ends 30 us late
    pacer = Pacer(TS, clock, clock.sleep)
    assert pacer.start() == T0
    times = []
    for k in range(5):
        times.append(pacer.wait(k))
        clock.now += 400_000  # the step's own work
    # Each wait ends 30 us after its due time: the lateness does not accumulate.
    assert times == [T0] + [T0 + k * TS + 30_000 for k in range(1, 5)]
    assert clock.sleeps[1] == pytest.approx((TS - 430_000) * 1e-9)
    assert pacer.late_steps == 0


def test_a_step_reached_over_a_period_late_is_taken_at_once_and_counted():
    clock = FakeClock(T0)
    pacer = Pacer(TS, clock, clock.sleep)
    pacer.start()
    pacer.wait(0)
    clock.now += 3 * TS  # a stall of three periods
    assert pacer.wait(1) == T0 + 3 * TS
    assert pacer.wait(2) == T0 + 3 * TS  # behind: no sleep, within a period of its time
    assert pacer.late_steps == 1
    assert clock.sleeps == []
    with pytest.raises(ValueError, match='at least 1 ns'):
        Pacer(0)
    with pytest.raises(RuntimeError, match='not started'):
        Pacer(TS).wait(0)
