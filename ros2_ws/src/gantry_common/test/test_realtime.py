"""The real-time request of a loop thread: what it sets, read back, and how a refusal reads."""

import errno
import os
import resource
import threading

import pytest

from gantry_common import realtime
from gantry_common.realtime import (RealtimeReport, RealtimeRequest, TIMER_SLACK_NS,
                                    parse_cpus, timer_slack_ns)
from gantry_common.spec import ConfigError
from gantry_common.timing import LOCKSTEP, LOCKSTEP_CLOCK, WALL, ClockOptions

CAP_SYS_NICE = 23
"""Bit of CAP_SYS_NICE in /proc/self/status's CapEff (linux/capability.h)."""


def fifo_allowed(priority: int) -> bool:
    """Return whether Linux lets this process ask for SCHED_FIFO at ``priority``."""
    soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
    if soft == resource.RLIM_INFINITY or soft >= priority:
        return True
    with open('/proc/self/status') as status:
        caps = next(line for line in status if line.startswith('CapEff:'))
    return bool(int(caps.split()[1], 16) >> CAP_SYS_NICE & 1)


def in_new_thread(report: RealtimeReport) -> dict:
    """Apply ``report`` in a thread of its own; return what that thread reads back."""
    seen = {}

    def body() -> None:
        seen['refusals'] = report.apply()
        seen['policy'] = os.sched_getscheduler(0)
        seen['priority'] = os.sched_getparam(0).sched_priority
        seen['cpus'] = os.sched_getaffinity(0)
        seen['slack'] = timer_slack_ns()

    thread = threading.Thread(target=body)
    thread.start()
    thread.join()
    return seen


def test_a_thread_gets_fifo_its_cpu_and_1_us_slack_and_the_caller_keeps_its_own():
    """Read back in the thread that asked; the thread that started it is unchanged."""
    before = (os.sched_getscheduler(0), os.sched_getaffinity(0), timer_slack_ns())
    cpu = min(os.sched_getaffinity(0))
    warnings = []
    seen = in_new_thread(RealtimeReport(RealtimeRequest(50, frozenset({cpu})),
                                        warnings.append))
    assert seen['cpus'] == {cpu}
    assert TIMER_SLACK_NS == 1000
    if fifo_allowed(50):
        assert (seen['policy'], seen['priority']) == (os.SCHED_FIFO, 50)
        assert seen['refusals'] == [] and warnings == []
        # Linux 6.7 and later give a real-time thread no slack at all, and say 0.
        assert seen['slack'] in (0, TIMER_SLACK_NS)
    else:
        assert seen['policy'] == os.SCHED_OTHER and seen['slack'] == TIMER_SLACK_NS
        assert len(warnings) == 1 and 'rtprio limit' in warnings[0]
    assert (os.sched_getscheduler(0), os.sched_getaffinity(0), timer_slack_ns()) == before
    assert before[0] == os.SCHED_OTHER


def test_off_asks_nothing():
    """No request (real time off, or lock-step): the thread keeps the process's settings."""
    seen = in_new_thread(RealtimeReport(None, pytest.fail))
    assert seen['refusals'] == [] and seen['policy'] == os.SCHED_OTHER
    assert seen['cpus'] == os.sched_getaffinity(0) and seen['slack'] == timer_slack_ns()


def refuse(*args) -> None:
    """Stand for os.sched_setscheduler where the rtprio limit forbids SCHED_FIFO."""
    raise PermissionError(errno.EPERM, os.strerror(errno.EPERM))


def test_a_refused_fifo_is_warned_of_once_per_node_naming_the_rtprio_limit(monkeypatch):
    """EPERM: one warning for the node, however many threads ask, and the thread goes on."""
    monkeypatch.setattr(os, 'sched_setscheduler', refuse)
    warnings = []
    report = RealtimeReport(RealtimeRequest(80), warnings.append)
    first, second = in_new_thread(report), in_new_thread(report)
    soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
    limit = 'unlimited' if soft == resource.RLIM_INFINITY else str(soft)
    assert len(warnings) == 1
    text = warnings[0]
    assert text.startswith('timing.realtime asked for more than this system allows; the loop '
                           'runs on without it: SCHED_FIFO')
    assert (f'SCHED_FIFO at priority 80 was refused (Operation not permitted): the rtprio '
            f'limit is {limit} (ulimit -r;') in text
    assert '/etc/security/limits.conf' in text and 'CAP_SYS_NICE' in text
    for seen in (first, second):
        assert seen['policy'] == os.SCHED_OTHER  # nothing changed, and no exception
        assert len(seen['refusals']) == 1
        assert seen['slack'] == TIMER_SLACK_NS  # what was allowed was still set
    assert report.refusals == first['refusals']


def test_a_system_without_sched_fifo_says_so(monkeypatch):
    """No SCHED_FIFO at all: the warning says that, not a limit."""
    monkeypatch.delattr(os, 'SCHED_FIFO')
    warnings = []
    in_new_thread(RealtimeReport(RealtimeRequest(50), warnings.append))
    assert len(warnings) == 1
    assert 'SCHED_FIFO at priority 50 was refused: this system has no SCHED_FIFO' in warnings[0]


def test_cpus_the_process_may_not_use_are_refused_naming_those_it_may():
    """A CPU that does not exist: EINVAL, and the warning lists the CPUs allowed."""
    allowed = ','.join(str(c) for c in sorted(os.sched_getaffinity(0)))
    warnings = []
    seen = in_new_thread(RealtimeReport(RealtimeRequest(50, frozenset({4000})),
                                        warnings.append))
    assert seen['cpus'] == os.sched_getaffinity(0)
    assert 'CPU affinity [4000] was refused' in warnings[0]
    assert f'this thread may run on CPUs {allowed}' in warnings[0]


def test_a_refused_slack_is_reported(monkeypatch):
    """prctl failing (not Linux, say) is a refusal too, with errno's words."""
    class NoPrctl:
        def prctl(self, *args):
            return -1
    monkeypatch.setattr(realtime, '_libc', lambda: NoPrctl())
    warnings = []
    refusals = in_new_thread(RealtimeReport(RealtimeRequest(50), warnings.append))['refusals']
    assert any(r.startswith('1000 ns timer slack was refused') for r in refusals)
    assert len(warnings) == 1


@pytest.mark.parametrize('text, cpus', [('all', None), (' all ', None), ('1', {1}),
                                        ('0,2', {0, 2}), ('0-2,5', {0, 1, 2, 5}),
                                        ('3-3', {3})])
def test_cpu_lists_read_as_linux_writes_them(text, cpus):
    """The cpulist syntax of taskset -c and /sys/devices/system/cpu."""
    assert parse_cpus(text) == (None if cpus is None else frozenset(cpus))


@pytest.mark.parametrize('value, message', [
    ('x', "'x' is not a CPU number or range"), ('3-1', "'3-1' is not a range of CPUs"),
    ('-1', "'-1' is not a CPU number"), ('', "'' is not a CPU number"),
    (1, "write the CPUs as a string")])
def test_a_bad_cpu_list_names_the_parameter(value, message):
    """Each bad list names timing.realtime_cpus and what is wrong with it."""
    with pytest.raises(ConfigError, match='timing.realtime_cpus') as caught:
        parse_cpus(value)
    assert message in str(caught.value)


def clock(**changes) -> ClockOptions:
    """Return the default timing block with ``changes``."""
    import dataclasses
    return dataclasses.replace(LOCKSTEP_CLOCK, **changes)


@pytest.mark.parametrize('priority', [0, 100, -5])
def test_the_priority_is_in_the_sched_fifo_range(priority):
    """1..99, checked with the parameter's name."""
    with pytest.raises(ConfigError, match='timing.realtime_priority'):
        clock(realtime_priority=priority)
    with pytest.raises(ConfigError, match='timing.realtime_priority'):
        RealtimeRequest(priority)


def test_only_the_wall_clock_asks():
    """Lock-step ignores timing.realtime; the wall clock asks with the stated priority."""
    assert LOCKSTEP_CLOCK.realtime is False and LOCKSTEP_CLOCK.realtime_priority == 50
    assert clock(realtime=True, mode=LOCKSTEP).realtime_request is None
    assert clock(realtime=False, mode=WALL).realtime_request is None
    assert clock(realtime=True, mode=WALL, realtime_priority=42,
                 realtime_cpus='1').realtime_request == RealtimeRequest(42, frozenset({1}))
    with pytest.raises(ConfigError, match='timing.realtime_cpus'):
        clock(realtime_cpus='one')
