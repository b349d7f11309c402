"""
Deadline accounting of a trial on the wall clock, counted as ros2_control counts overruns.

In wall-clock mode the plant steps sample ``k`` at ``t0 + k * Ts`` on the monotonic clock,
late commands or not. It publishes the state of sample ``k`` then; the command of sample
``k`` is due before the plant's next step, at ``t0 + (k + 1) * Ts`` (:func:`command_deadline`).
A command that is not there by then is an *overrun*: the plant applies the axis's last
command again (it *holds* it) and counts the miss, as the controller manager of ros2_control
counts missed cycles. :class:`WallClockAccount` keeps those counts, the state-to-command
latencies and the plant's step times of one trial, and gives the figures of
``gantry_interfaces/WallClockStats`` (:class:`~gantry_common.wall_figures.WallClockFigures`,
with the latency histogram).

:class:`WallGate` is the plant's command gate in that mode: the lock-step
:class:`~gantry_sim.lockstep.CommandGate` rules for each command, plus the deadline: at each
step it gives the currents to apply (a missing axis holds its last one) and notes every miss.

:class:`Pacer` waits for each step's time on the monotonic clock.

The accounting reads no clock: the plant passes the times in, so it is checked against
hand-made timelines; the pacer takes its clock and its sleep as arguments for the same reason.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Callable, Sequence

import numpy as np

from gantry_common.interface import AXES
from gantry_common.timing import WALL, Timing
from gantry_common.wall_figures import WallClockFigures
from gantry_sim.lockstep import CommandGate

NS = 1e-9
"""Seconds per nanosecond."""
SWITCH_INTERVAL = 1e-4
"""The interpreter's thread switch interval while a pacer runs [s]: a thread running Python
(another node of the process, say) yields to the pacer within this, not within the default
5 ms, which is five periods at 1 kHz."""
LATENCY_BIN_WIDTH = 50e-6
"""Width of a bin of the latency histogram [s]."""
LATENCY_BINS = 40
"""Bins of the latency histogram: 0 to 2 ms, the last also counting every longer latency."""


def step_time(t0_ns: int, period_ns: int, k: int) -> int:
    """Return the monotonic time (ns) at which the plant steps sample ``k``."""
    return t0_ns + k * period_ns


def command_deadline(t0_ns: int, period_ns: int, k: int) -> int:
    """Return the time (ns) by which the command of sample ``k`` must have arrived."""
    return step_time(t0_ns, period_ns, k + 1)


class Pacer:
    """
    Wait until ``t0 + k * Ts`` for each step ``k``: sleep to a time, not for a span.

    A step that the plant reaches more than one period after its time is *late*: it is
    still taken at once (a simulated sample is never skipped, unlike a missed cycle of
    ros2_control's controller manager), and counted in :attr:`late_steps`.
    """

    def __init__(self, period_ns: int, clock: Callable[[], int] = time.monotonic_ns,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        """Pace steps ``period_ns`` apart on ``clock`` (ns), waiting with ``sleep`` (s)."""
        if period_ns < 1:
            raise ValueError(f'period {period_ns} ns: must be at least 1 ns')
        self.period_ns = period_ns
        self.clock = clock
        self.sleep = sleep
        self.t0_ns: int | None = None
        self.late_steps = 0

    def start(self, t0_ns: int | None = None) -> int:
        """Take ``t0_ns`` (default: now) as the time of step 0 and return it."""
        self.t0_ns = self.clock() if t0_ns is None else t0_ns
        self.late_steps = 0
        return self.t0_ns

    def wait(self, k: int) -> int:
        """Return once step ``k``'s time has come; return the clock's time then."""
        if self.t0_ns is None:
            raise RuntimeError('the pacer was not started')
        due = step_time(self.t0_ns, self.period_ns, k)
        now = self.clock()
        while now < due:
            self.sleep((due - now) * NS)
            now = self.clock()
        if now - due > self.period_ns:
            self.late_steps += 1
        return now


class PacerThread:
    """
    A thread that calls ``tick(now_ns)`` at each step time k = 1, 2, ... (step 0 is at t0).

    Each call holds ``lock`` (shared with whatever else touches the plant); the thread ends
    when ``tick`` returns False or :meth:`stop` is called, and ``stop`` waits for it.
    """

    def __init__(self, period_ns: int, t0_ns: int, lock: threading.Lock,
                 tick: Callable[[int], bool],
                 prepare: Callable[[], object] | None = None) -> None:
        """
        Start pacing at once (and let the interpreter switch threads quickly enough).

        ``prepare``, if given, runs first in the new thread: the real-time request
        (:class:`gantry_common.realtime.RealtimeReport`), which acts on the calling thread.
        """
        if sys.getswitchinterval() > SWITCH_INTERVAL:
            sys.setswitchinterval(SWITCH_INTERVAL)
        self._pacer = Pacer(period_ns)
        self._pacer.start(t0_ns)
        self._lock = lock
        self._tick = tick
        self._prepare = prepare
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._run, name='gantry_sim pacer',
                                        daemon=True)
        self._thread.start()

    def _run(self) -> None:
        if self._prepare is not None:
            self._prepare()
        k = 1
        while not self._stopping.is_set():
            now_ns = self._pacer.wait(k)
            with self._lock:
                if self._stopping.is_set() or not self._tick(now_ns):
                    return
            k += 1

    @property
    def late_steps(self) -> int:
        """Return the steps taken more than one period after their time."""
        return self._pacer.late_steps

    def stop(self) -> None:
        """End the thread (after its current step) and wait for it; call without the lock."""
        self._stopping.set()
        if self._thread is not threading.current_thread():
            self._thread.join()


class WallClockAccount:
    """
    Overruns, miss runs, latencies and step periods of one trial of ``samples`` samples.

    The plant calls :meth:`stepped` when it steps a sample, :meth:`arrived` for each command
    it receives (on time or late) and :meth:`held` for each axis whose command of a sample
    was missing at the deadline. :meth:`consecutive_misses` is what a watchdog reads.
    """

    def __init__(self, axes: Sequence[str], samples: int) -> None:
        """Start an empty account for ``axes`` over samples 0..samples-1."""
        if samples < 1:
            raise ValueError(f'samples = {samples}: a trial has at least one sample')
        self.axes = tuple(axes)
        self.samples = samples
        self._step_ns = np.full(samples, -1, dtype=np.int64)
        self._latency_ns = np.full((len(self.axes), samples), -1, dtype=np.int64)
        self._missed = np.zeros((len(self.axes), samples), dtype=bool)
        self._run = np.zeros(len(self.axes), dtype=np.int64)

    def _axis(self, axis: str) -> int:
        try:
            return self.axes.index(axis)
        except ValueError:
            raise ValueError(f'axis {axis!r} is not one of {", ".join(self.axes)}') from None

    def _sample(self, k: int) -> int:
        if not 0 <= k < self.samples:
            raise ValueError(f'sample {k} is outside 0..{self.samples - 1}')
        return k

    def stepped(self, k: int, now_ns: int) -> None:
        """Note that the plant stepped (published the state of) sample ``k`` at ``now_ns``."""
        self._step_ns[self._sample(k)] = now_ns

    def arrived(self, axis: str, k: int, now_ns: int) -> None:
        """Note the command of ``axis`` for sample ``k`` arriving at ``now_ns``."""
        row, k = self._axis(axis), self._sample(k)
        if self._step_ns[k] < 0:
            raise ValueError(f'command of {axis} for sample {k} before its state was sent')
        if self._latency_ns[row, k] < 0:  # a redelivery keeps the first arrival
            self._latency_ns[row, k] = now_ns - self._step_ns[k]
            if not self._missed[row, k]:
                self._run[row] = 0

    def held(self, axis: str, k: int) -> None:
        """Note that ``axis`` had no command of sample ``k`` at its deadline (held)."""
        row, k = self._axis(axis), self._sample(k)
        if not self._missed[row, k]:
            self._missed[row, k] = True
            self._run[row] += 1

    def consecutive_misses(self, axis: str) -> int:
        """Return how many samples in a row ``axis`` has missed, up to now."""
        return int(self._run[self._axis(axis)])

    def overruns(self) -> tuple[int, ...]:
        """Return the overruns of each axis so far."""
        return tuple(int(n) for n in self._missed.sum(axis=1))

    def latencies_ns(self) -> np.ndarray:
        """Return every received command's state-to-command latency (ns), axis by axis."""
        return self._latency_ns[self._latency_ns >= 0]

    def periods_ns(self) -> np.ndarray:
        """Return the plant's step periods (ns) between consecutive stepped samples."""
        return np.diff(self._step_ns[self._step_ns >= 0])

    def held_samples(self, axis: str) -> tuple[int, ...]:
        """Return the samples at which ``axis``'s command was missing and its last one held."""
        return tuple(int(k) for k in np.flatnonzero(self._missed[self._axis(axis)]))

    def figures(self, bin_width: float = LATENCY_BIN_WIDTH,
                bins: int = LATENCY_BINS) -> WallClockFigures:
        """Return the trial's figures (zeros where nothing was measured)."""
        any_missed = self._missed.any(axis=0)
        # Statistics of the integer nanoseconds, scaled last: equal periods give std 0.
        latency = self.latencies_ns().astype(np.float64)
        period = self.periods_ns().astype(np.float64)
        counts, _ = self.histogram(bin_width, bins)
        return WallClockFigures(
            mode=WALL,
            overruns=self.overruns(),
            longest_miss_run=longest_run(any_missed),
            latency_p50=_percentile(latency, 50.0) * NS,
            latency_p99=_percentile(latency, 99.0) * NS,
            latency_max=(float(latency.max()) if latency.size else 0.0) * NS,
            period_mean=(float(period.mean()) if period.size else 0.0) * NS,
            period_std=(float(period.std()) if period.size else 0.0) * NS,
            period_worst=(float(period.max()) if period.size else 0.0) * NS,
            samples=int((self._step_ns >= 0).sum()),
            latency_bin_width=bin_width,
            latency_histogram=tuple(int(n) for n in counts))

    def histogram(self, bin_width: float = LATENCY_BIN_WIDTH,
                  bins: int = LATENCY_BINS) -> tuple[np.ndarray, np.ndarray]:
        """
        Return ``(counts, edges)`` of the latencies in ``bins`` bins of ``bin_width`` s.

        The last bin also counts every latency beyond it, so that no command is left out.
        """
        edges = np.arange(bins + 1) * bin_width
        latency = np.minimum(self.latencies_ns() * NS, edges[-1])
        counts, _ = np.histogram(latency, edges)
        return counts, edges


def longest_run(flags: np.ndarray) -> int:
    """Return the length of the longest run of True in ``flags``."""
    longest = current = 0
    for flag in np.asarray(flags, dtype=bool):
        current = current + 1 if flag else 0
        longest = max(longest, current)
    return longest


def _percentile(values: np.ndarray, q: float) -> float:
    """Return the q-th percentile (linear interpolation, numpy's default), 0 if empty."""
    return float(np.percentile(values, q)) if values.size else 0.0


class WallGate:
    """
    The commands of a wall-clock trial: accepted as in lock-step, applied at the deadline.

    At each tick the plant closes sample ``k - 1`` (:meth:`close`: an axis without its
    command holds its last current, and the miss is counted), integrates with those currents
    and opens sample ``k`` (:meth:`open`) as it publishes its state. A command that comes after its
    sample was closed is late: it is dropped, its latency noted, and it is no refusal. The
    currents held before any command are zero.
    """

    def __init__(self, timing: Timing, axes: Sequence[str] = AXES) -> None:
        """Prepare for one trial of ``timing`` with commands of ``axes``."""
        self.timing = timing
        self.axes = tuple(axes)
        self.gate = CommandGate(timing, self.axes)
        self.account = WallClockAccount(self.axes, timing.samples_per_trial)
        self.late = 0
        self._applied = [0.0] * len(self.axes)
        self._open = -1

    def open(self, k: int, now_ns: int) -> None:
        """Open sample ``k``, whose state the plant sends at ``now_ns``."""
        if self._open >= 0:
            raise RuntimeError(f'sample {self._open} is still open')
        self.gate.begin(k)
        self.account.stepped(k, now_ns)
        self._open = k

    def offer(self, stamp_ns: int, names: Sequence[str], efforts: Sequence[float],
              now_ns: int) -> str | None:
        """Offer one command at ``now_ns``; return None if accepted or late, else why not."""
        k = self.timing.sample_of(stamp_ns)
        if (k is not None and 0 <= k < self._open and len(names) == 1
                and names[0] in self.axes):
            self.account.arrived(names[0], k, now_ns)
            self.late += 1
            return None
        before = self.gate.redeliveries
        reason = self.gate.offer(stamp_ns, names, efforts)
        if reason is None and self.gate.redeliveries == before:
            self.account.arrived(names[0], self._open, now_ns)
        return reason

    def close(self) -> tuple[float, ...]:
        """
        Close the open sample: return the currents to apply, holding each missing one.

        Call it when the sample's deadline has come (the plant's next step does).
        """
        if self._open < 0:
            raise RuntimeError('no sample is open')
        for axis in self.gate.missing():
            self.account.held(axis, self._open)
        self._applied = [held if current is None else current
                         for held, current in zip(self._applied, self.gate.accepted())]
        self._open = -1
        return tuple(self._applied)
