"""
The real-time option of the wall clock: what a loop thread asks of Linux, and how a refusal reads.

With ``timing.realtime`` on the wall clock, each thread of the loop (the plant's pacer, the
thread on which a controller computes and publishes its command) asks, from inside itself,
for what ros2_control's controller manager asks for its update thread:

- SCHED_FIFO at ``timing.realtime_priority`` (``os.sched_setscheduler``), so that no thread
  of normal priority (the manager, the bag writers, anything else on the machine) delays it;
- the CPUs of ``timing.realtime_cpus`` (``os.sched_setaffinity``), ``all`` leaving them as
  they are;
- 1 us timer slack (``prctl(PR_SET_TIMERSLACK)``), so that a sleep to the next sample ends
  within a microsecond of its time instead of the default 50 us.

Each call acts on the calling thread only (Linux schedules threads: pid 0 is the caller).
What the system refuses is collected and said once per node by :class:`RealtimeReport`,
naming what the refusal would need (the rtprio limit, CAP_SYS_NICE); the run goes on.
"""

from __future__ import annotations

import ctypes
import functools
import os
import resource
import threading
from dataclasses import dataclass
from typing import Callable

from gantry_common.spec import ConfigError

PRIORITY_RANGE = (1, 99)
"""SCHED_FIFO priorities on Linux (sched_get_priority_min/max)."""
ALL_CPUS = 'all'
"""``timing.realtime_cpus`` that leaves the affinity as the process has it."""
TIMER_SLACK_NS = 1000
"""The timer slack a loop thread asks for: 1 us, as ros2_control's realtime_tools does [ns]."""
PR_SET_TIMERSLACK = 29
"""prctl option: set the calling thread's timer slack (linux/prctl.h)."""
PR_GET_TIMERSLACK = 30
"""prctl option: return the calling thread's timer slack (linux/prctl.h)."""


def parse_cpus(text: str, name: str = 'timing.realtime_cpus') -> frozenset[int] | None:
    """
    Return the CPUs of a Linux CPU list (``all``, ``1``, ``0,2``, ``0-3,6``); None for all.

    Raises :class:`ConfigError` naming ``name`` for anything else.
    """
    if not isinstance(text, str):
        raise ConfigError(f'{name} = {text!r}: write the CPUs as a string, {ALL_CPUS!r} or a '
                          "list such as '1' or '0-1,3' (quoted: --set \"" + name + ":='1'\")")
    if text.strip() == ALL_CPUS:
        return None
    cpus: set[int] = set()
    for part in text.split(','):
        low, dash, high = part.strip().partition('-')
        try:
            first, last = int(low), int(high if dash else low)
        except ValueError:
            raise ConfigError(f'{name} = {text!r}: {part.strip()!r} is not a CPU number or '
                              f'range (expected {ALL_CPUS!r} or a list such as 0-1,3)') from None
        if first < 0 or last < first:
            raise ConfigError(f'{name} = {text!r}: {part.strip()!r} is not a range of CPUs '
                              '(numbers from 0, low-high)')
        cpus.update(range(first, last + 1))
    return frozenset(cpus)


@dataclass(frozen=True)
class RealtimeRequest:
    """What a loop thread asks for: SCHED_FIFO at ``priority``, ``cpus`` (None: all)."""

    priority: int
    cpus: frozenset[int] | None = None

    def __post_init__(self) -> None:
        """Check the priority against Linux's SCHED_FIFO range."""
        low, high = PRIORITY_RANGE
        if isinstance(self.priority, bool) or not low <= self.priority <= high:
            raise ConfigError(f'timing.realtime_priority = {self.priority!r}: must be in '
                              f'{low}..{high} (SCHED_FIFO)')


def rtprio_limit() -> str:
    """Return the soft RLIMIT_RTPRIO as ``ulimit -r`` says it (``unlimited`` or a number)."""
    soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
    return 'unlimited' if soft == resource.RLIM_INFINITY else str(soft)


@functools.cache
def _libc() -> ctypes.CDLL:
    # The process's own symbols hold libc's prctl; no library search (a subprocess) needed.
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl.argtypes = [ctypes.c_int] + [ctypes.c_ulong] * 4
    libc.prctl.restype = ctypes.c_int
    return libc


def timer_slack_ns() -> int:
    """Return the calling thread's timer slack [ns] (prctl PR_GET_TIMERSLACK)."""
    return int(_libc().prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0))


def fifo_refusal(priority: int, exc: OSError | None) -> str:
    """Return the sentence that says SCHED_FIFO was refused, and what it would need."""
    if exc is None:
        return f'SCHED_FIFO at priority {priority} was refused: this system has no SCHED_FIFO'
    return (f'SCHED_FIFO at priority {priority} was refused ({exc.strerror or exc}): the '
            f'rtprio limit is {rtprio_limit()} (ulimit -r; raise it to {priority} or more in '
            '/etc/security/limits.conf, or run with CAP_SYS_NICE)')


def _ask_fifo(priority: int) -> str | None:
    if not hasattr(os, 'SCHED_FIFO') or not hasattr(os, 'sched_setscheduler'):
        return fifo_refusal(priority, None)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:  # EPERM: no rtprio allowance; EINVAL: no such policy here
        return fifo_refusal(priority, exc)
    return None


def _ask_cpus(cpus: frozenset[int] | None) -> str | None:
    if cpus is None:
        return None
    try:
        os.sched_setaffinity(0, cpus)
    except OSError as exc:
        allowed = ','.join(str(c) for c in sorted(os.sched_getaffinity(0)))
        return (f'CPU affinity {sorted(cpus)} was refused ({exc.strerror or exc}): this '
                f'thread may run on CPUs {allowed} (timing.realtime_cpus must be among them)')
    return None


def _ask_slack() -> str | None:
    if _libc().prctl(PR_SET_TIMERSLACK, TIMER_SLACK_NS, 0, 0, 0) != 0:
        return (f'{TIMER_SLACK_NS} ns timer slack was refused '
                f'({os.strerror(ctypes.get_errno())}): it needs Linux prctl PR_SET_TIMERSLACK')
    return None


def apply_to_this_thread(request: RealtimeRequest) -> list[str]:
    """Ask for ``request`` for the calling thread; return what was refused, one sentence each."""
    asked = (_ask_fifo(request.priority), _ask_cpus(request.cpus), _ask_slack())
    return [refusal for refusal in asked if refusal is not None]


class RealtimeReport:
    """
    Apply a request in each loop thread of one node, and warn once, for the node, of refusals.

    ``warn`` takes the warning (a node passes its logger's ``warning``); it is called at most
    once in the node's life, however many threads (one pacer per trial) ask.
    """

    def __init__(self, request: RealtimeRequest | None, warn: Callable[[str], None]) -> None:
        """Apply ``request`` (None: real time off, nothing is asked); warn with ``warn``."""
        self.request = request
        self._warn = warn
        self._warned = False
        self._asked = False
        self._lock = threading.Lock()
        self.refusals: list[str] = []

    @classmethod
    def of(cls, node, request: RealtimeRequest | None, allowed: bool = True) -> 'RealtimeReport':
        """Return the report of a ROS node (its logger names it); ``allowed`` False asks none."""
        return cls(request if allowed else None, node.get_logger().warning)

    def once(self) -> None:
        """Apply on the first call only: for a callback that runs on the one loop thread."""
        if not self._asked:
            self._asked = True
            self.apply()

    def apply(self) -> list[str]:
        """Ask for the request in the calling thread; warn on the node's first refusal."""
        if self.request is None:
            return []
        refusals = apply_to_this_thread(self.request)
        with self._lock:
            if refusals and not self._warned:
                self._warned = True
                self.refusals = refusals
                self._warn(warning_text(refusals))
        return refusals


def warning_text(refusals: list[str]) -> str:
    """Return a node's one warning of its refusals (the run goes on)."""
    return ('timing.realtime asked for more than this system allows; the loop runs on without '
            'it: ' + '; '.join(refusals))
