"""
Unit tests of one axis controller's trial protocol, gist_controller.runtime.AxisRuntime.

The expected outputs come from a separate GIST axis controller stepped by the test with the
same samples and the memory column of the axis, so the pairing, ordering, memory and gain
bookkeeping of the runtime is checked against an independent computation.
"""

import dataclasses
import json
import math

import numpy as np
import pytest

from gantry_common.interface import AXES
from gist_controller.laws import AxisOutput
from gist_controller.laws import BUILT_IN_LAWS
from gist_controller.memory import encode_memory, LearningMemory
from gantry_common.attempt import AttemptId
from gist_controller.runtime import AxisRuntime
from ilc_core.scenario_file import load_scenario

SCENARIO = load_scenario()
TIMING = SCENARIO.timing
GAINS = SCENARIO.law_gains
GIST = BUILT_IN_LAWS['gist']
N = TIMING.samples_per_trial
TS_NS = TIMING.sample_time_ns
OTHER_GAINS = dataclasses.replace(GAINS, lam=12.0, k1=0.4, k2=0.3, q=0.7, u_max=3.0)


def stamp(k):
    """
    Return the stamp of sample k in nanoseconds, k * Ts.
    """
    return k * TS_NS


REF_R = np.linspace(0.0, 0.1, N)
REF_R_DOT = np.random.default_rng(999).normal(0.0, 0.05, N)
"""The trial's reference trajectory, offered before every reset (distinct per sample)."""


def signals(seed, samples=N):
    """
    Return per-sample (y, y_dot, r, r_dot) of shape (samples, 4) for one axis.

    r and r_dot are the trajectory's; the errors are small enough that |s| falls both
    inside and outside the hold band.
    """
    rng = np.random.default_rng(seed)
    r = REF_R[:samples]
    r_dot = REF_R_DOT[:samples]
    y = r + rng.normal(0.0, 2e-4, samples)
    y_dot = r_dot + rng.normal(0.0, 1e-3, samples)
    return np.column_stack([y, y_dot, r, r_dot]).tolist()


def profile(seed, samples=N):
    """
    Return a memory profile (samples, 3) with distinct columns, some beyond u_max.
    """
    return np.random.default_rng(seed).normal(0.0, 4.0, (samples, len(AXES)))


def document(trial, prof):
    """
    Return the JSON memory document of a profile for a trial.
    """
    return encode_memory(LearningMemory(trial, prof, 'test-fingerprint'))


def expected_outputs(axis, gains, prof, samples):
    """
    Return the outputs of a fresh GIST axis controller fed these samples and the axis column.
    """
    law = GIST.axis_controller(gains, 0, TIMING.sample_time)
    law.reset()
    column = prof[:, AXES.index(axis)]
    return [law.step(y, y_dot, r, r_dot, float(column[k]))
            for k, (y, y_dot, r, r_dot) in enumerate(samples)]


def ready(axis='x1', trial=1, prof=None, gains=GAINS, newest_only=False):
    """
    Return a runtime reset for a trial with a memory, and that memory profile.
    """
    prof = profile(trial) if prof is None else prof
    rt = AxisRuntime(axis, GIST, gains, TIMING, newest_only=newest_only)
    offer_reference(rt)
    rt.announce(AttemptId(trial))
    rt.offer_memory(document(trial, prof), 'test')
    ok, message = rt.reset(rt.announced)
    assert ok, message
    return rt, prof


def offer_reference(rt, r=REF_R, r_dot=REF_R_DOT):
    """
    Offer the trial's reference trajectory, stamped k Ts.
    """
    rt.offer_reference([stamp(k) for k in range(len(r))], r, r_dot, 'test')


def run(rt, samples, start=0):
    """
    Feed the states from k = start; return the outputs, asserting one per sample.
    """
    outputs = []
    for k, (y, y_dot, _, _) in enumerate(samples[start:], start):
        out = rt.on_state(stamp(k), y, y_dot)
        assert isinstance(out, AxisOutput), rt.fault
        outputs.append(out)
    return outputs


# Reset refusals -----------------------------------------------------------------------

def test_unknown_axis_is_refused():
    """
    Only the gantry's axes have a controller.
    """
    with pytest.raises(ValueError, match='z'):
        AxisRuntime('z', GIST, GAINS, TIMING)


def test_new_runtime_is_idle():
    """
    A new runtime runs nothing and ignores samples until a reset.
    """
    rt = AxisRuntime('x2', GIST, GAINS, TIMING)
    assert not rt.running
    assert rt.on_state(stamp(0), 0.0, 0.0) is None
    assert rt.on_state(stamp(1), 0.0, 0.0) is None
    assert rt.ignored == 2 and rt.record() is None


def test_reset_refused_without_an_announced_trial():
    """
    Reset needs an announced trial, even with a valid memory at hand.
    """
    rt = AxisRuntime('x1', GIST, GAINS, TIMING)
    rt.offer_memory(document(1, profile(1)), 'test')
    ok, message = rt.reset(AttemptId(1))
    assert not ok
    assert 'but no trial is announced here' in message
    assert not rt.running


def test_reset_refused_without_a_memory():
    """
    Reset needs a memory document for the announced trial.
    """
    rt = AxisRuntime('x1', GIST, GAINS, TIMING)
    offer_reference(rt)
    rt.announce(AttemptId(1))
    ok, message = rt.reset(rt.announced)
    assert not ok
    assert 'trial 1' in message and 'no memory received' in message
    assert not rt.running


def tampered(text):
    """
    Return a memory document with one value changed but its checksum kept.
    """
    doc = json.loads(text)
    doc['axes']['y'][3] = doc['axes']['y'][3] + 1.0
    return json.dumps(doc)


@pytest.mark.parametrize('bad, words', [
    (lambda text: tampered(text), ['checksum']),
    (lambda text: 'not json {', ['not a JSON']),
    (lambda text: json.dumps({**json.loads(text), 'format': 'other/1'}), ['not a']),
])
def test_reset_refused_with_an_invalid_document(bad, words):
    """
    An invalid document is refused at reset, and the message carries the decoder's reason.
    """
    rt = AxisRuntime('y', GIST, GAINS, TIMING)
    offer_reference(rt)
    rt.announce(AttemptId(1))
    rt.offer_memory(bad(document(1, profile(1))), 'memory topic')
    ok, message = rt.reset(rt.announced)
    assert not ok
    assert 'trial 1' in message and 'memory topic' in message
    for word in words:
        assert word in message
    assert not rt.running


def test_invalid_document_replaces_a_valid_one():
    """
    The last offered document counts: a valid one followed by a tampered one is refused.
    """
    rt = AxisRuntime('x1', GIST, GAINS, TIMING)
    offer_reference(rt)
    rt.announce(AttemptId(1))
    text = document(1, profile(1))
    rt.offer_memory(text, 'test')
    rt.offer_memory(tampered(text), 'test')
    ok, message = rt.reset(rt.announced)
    assert not ok and 'checksum' in message
    rt.offer_memory(text, 'test')
    assert rt.reset(rt.announced)[0]


def test_reset_refused_with_the_memory_of_another_trial():
    """
    A memory learned for trial 1 does not start trial 2 (nor the reverse).
    """
    rt = AxisRuntime('x1', GIST, GAINS, TIMING)
    offer_reference(rt)
    rt.announce(AttemptId(2))
    rt.offer_memory(document(1, profile(1)), 'test')
    ok, message = rt.reset(rt.announced)
    assert not ok
    assert 'trial 1' in message and 'not 2' in message
    assert not rt.running
    rt.offer_memory(document(3, profile(3)), 'test')
    assert not rt.reset(rt.announced)[0]
    rt.announce(AttemptId(3))
    assert rt.reset(rt.announced)[0]


def test_reset_refused_with_a_memory_of_another_length():
    """
    A memory with another N (here from a scenario with N = 10) is refused, both ways.
    """
    short = load_scenario(overrides=['samples_per_trial:=10',
                                     'timing.allow_short_trial:=true']).timing
    assert short.samples_per_trial == 10 != N
    rt = AxisRuntime('x2', GIST, GAINS, TIMING)
    offer_reference(rt)
    rt.announce(AttemptId(1))
    rt.offer_memory(document(1, profile(1, 10)), 'test')
    ok, message = rt.reset(rt.announced)
    assert not ok
    assert '10 samples' in message and f'expected {N}' in message
    rt = AxisRuntime('x2', GIST, GAINS, short)
    offer_reference(rt, REF_R[:10], REF_R_DOT[:10])
    rt.announce(AttemptId(1))
    rt.offer_memory(document(1, profile(1)), 'test')
    ok, message = rt.reset(rt.announced)
    assert not ok
    assert f'{N} samples' in message and 'expected 10' in message


def test_reset_accepted_with_announced_trial_and_matching_memory():
    """
    With the trial announced and its memory offered, reset succeeds and the trial runs.
    """
    rt = AxisRuntime('y', GIST, GAINS, TIMING)
    offer_reference(rt)
    rt.announce(AttemptId(4))
    rt.offer_memory(document(4, profile(4)), 'test')
    ok, message = rt.reset(rt.announced)
    assert ok
    assert 'y' in message and '4' in message
    assert rt.running
    assert rt.trial == 4
    assert rt.next_sample == 0


def test_a_repeated_reset_mid_trial_is_refused_and_the_trial_goes_on():
    """
    A late repeat of the running attempt's reset is refused and does not disturb the trial.
    """
    samples = signals(11)
    rt, prof = ready('x1', 1)
    expected = expected_outputs('x1', GAINS, prof, samples)
    got = run(rt, samples[:100])
    ok, message = rt.reset(rt.announced)
    assert not ok
    assert message.startswith('trial 1 attempt 1: running (sample 100)')
    assert rt.running and rt.attempt == AttemptId(1, 1)
    got += run(rt, samples, start=100)
    assert got == expected
    assert not rt.running


@pytest.mark.parametrize('next_attempt', [AttemptId(1, 2), AttemptId(2, 1)])
def test_a_reset_for_another_attempt_wins_over_the_running_trial(next_attempt):
    """
    A controller that missed an abort catches up: the manager's reset for another attempt
    stops the stale trial and starts the new one from k = 0, as a fresh controller would.
    """
    samples = signals(17)
    rt, _ = ready('x2', 1)
    run(rt, samples[:700])
    prof = profile(55)
    rt.announce(next_attempt)
    rt.offer_memory(document(next_attempt.trial, prof), 'test')
    ok, message = rt.reset(rt.announced)
    assert ok, message
    assert message.startswith(f'{next_attempt}: x2 ready')
    assert 'trial 1 attempt 1 (sample 700) was stopped' in message
    assert rt.attempt == next_attempt and rt.next_sample == 0
    assert run(rt, samples) == expected_outputs('x2', GAINS, prof, samples)
    assert rt.record().attempt_id == next_attempt


# Samples ------------------------------------------------------------------------------

@pytest.mark.parametrize('axis', AXES)
def test_one_output_per_sample_equal_to_the_law(axis):
    """
    Each state gives exactly one output, the law's step with r(k) and m_i(k) of this axis.
    """
    samples = signals(AXES.index(axis))
    rt, prof = ready(axis, 2)
    got = run(rt, samples)
    assert len(got) == N
    assert got == expected_outputs(axis, GAINS, prof, samples)
    assert rt.ignored == 0
    assert not rt.running


def test_the_record_holds_every_sample_once_the_trial_is_complete():
    """
    The record: what was measured, the reference used and the law's outputs, row k.
    """
    samples = signals(3)
    rt, prof = ready('x2', 1)
    got = run(rt, samples[:N - 1])
    assert rt.record() is None  # not complete yet
    got += run(rt, samples, start=N - 1)
    table = rt.record()
    assert table.fields[:7] == ('trial', 'attempt', 'k', 'position', 'velocity', 'r', 'r_dot')
    assert table.data.tolist() == [[1.0, 1.0, float(k), *samples[k], *got[k]]
                                   for k in range(N)]


def test_reset_refused_without_a_fit_reference():
    """
    No trajectory, one of another length, off the sample grid or non-finite: no reset.
    """
    rt = AxisRuntime('x1', GIST, GAINS, TIMING)
    rt.announce(AttemptId(1))
    rt.offer_memory(document(1, profile(1)), 'test')
    ok, message = rt.reset(rt.announced)
    assert not ok and 'no reference trajectory received' in message
    for stamps, r, words in (([stamp(k) for k in range(N - 1)], REF_R[:-1], f'expected {N}'),
                             ([stamp(k) + 1 for k in range(N)], REF_R, 'k Ts'),
                             ([stamp(k) for k in range(N)], np.full(N, np.nan), 'non-finite')):
        rt.offer_reference(stamps, r, np.zeros(len(r)), 'topic t')
        ok, message = rt.reset(rt.announced)
        assert not ok and words in message and 'topic t' in message
    offer_reference(rt)
    assert rt.reset(rt.announced)[0]


def test_outputs_use_this_axis_memory_column():
    """
    The memory of the other axes would give other outputs (the check can tell columns apart).
    """
    samples = signals(5)
    rt, prof = ready('x2', 1)
    got = run(rt, samples)
    assert got == expected_outputs('x2', GAINS, prof, samples)
    assert got != expected_outputs('x1', GAINS, prof, samples)
    assert got != expected_outputs('y', GAINS, prof, samples)


def test_first_sample_by_the_formulas():
    """
    Sample 0 written out from the law (v = 0): the runtime passes y, r and m_0 correctly.
    """
    g = GAINS
    for y, y_dot, memory in ((0.002, 0.01, 1.5), (-0.001, 0.0, 12.0), (0.0, 1e-4, -0.25)):
        prof = np.zeros((N, 3))
        prof[0, AXES.index('x1')] = memory
        rt, _ = ready('x1', 1, prof)
        r, r_dot = 0.0005, 0.002
        offer_reference(rt, np.r_[r, REF_R[1:]], np.r_[r_dot, REF_R_DOT[1:]])
        out = rt.on_state(stamp(0), y, y_dot)
        s = g.lam * (y - r) + (y_dot - r_dot)
        sign = math.copysign(1.0, s)
        phi = sign * math.sqrt(abs(s)) + g.kc * s
        rho = 0.5 * sign + 1.5 * g.kc * math.sqrt(abs(s)) * sign + g.kc ** 2 * s
        u_ilc = memory - 2 * g.q * g.beta * rho if abs(s) > g.epsilon else memory
        u = max(-g.u_max, min(g.u_max, -g.k1 * phi + u_ilc))
        assert out.s == pytest.approx(s, rel=1e-15, abs=1e-18)
        assert out.v == 0.0
        assert out.u_ilc == pytest.approx(u_ilc, rel=1e-14)
        assert out.u == pytest.approx(u, rel=1e-14)


def test_messages_outside_the_trial_are_ignored_and_counted():
    """
    Messages off the sample grid or beyond the trial are ignored and counted.
    """
    samples = signals(7)
    rt, prof = ready('x1', 1)
    expected = expected_outputs('x1', GAINS, prof, samples)
    got = run(rt, samples[:5])
    assert rt.on_state(stamp(5) + 1, 1.0, 1.0) is None        # between samples
    assert rt.on_state(stamp(N + 3), 1.0, 1.0) is None        # beyond the trial
    assert rt.ignored == 2 and rt.fault is None
    got += run(rt, samples, start=5)
    assert got == expected


def test_identical_repeats_are_dropped_and_the_outputs_unchanged():
    """
    A sample seen again with the same content, current or past, is a redelivery.
    """
    samples = signals(7)
    rt, prof = ready('x1', 1)
    expected = expected_outputs('x1', GAINS, prof, samples)
    got = run(rt, samples[:5])
    y4, y4_dot, _, _ = samples[4]
    y3, y3_dot, _, _ = samples[3]
    assert rt.on_state(stamp(4), y4, y4_dot) is None           # a late repeat of 4
    assert rt.on_state(stamp(3), y3, y3_dot) is None           # and of 3
    got += run(rt, samples[:6], start=5)
    assert rt.on_state(stamp(5), *samples[5][:2]) is None      # the same again
    assert rt.redeliveries == 3 and rt.fault is None and rt.running
    got += run(rt, samples, start=6)
    assert got == expected


@pytest.mark.parametrize('message, words', [
    (lambda rt, s: rt.on_state(stamp(4), 1.0, 1.0), ['conflicting', 'joint_states', '4']),
    (lambda rt, s: rt.on_state(stamp(0), s[0][0], 1.0), ['conflicting', 'joint_states', '0']),
    (lambda rt, s: rt.on_state(stamp(6), 1.0, 1.0), ['sample 6', 'at sample 5']),
    (lambda rt, s: rt.on_state(stamp(9), 1.0, 1.0), ['sample 9', 'at sample 5']),
    (lambda rt, s: rt.on_state(stamp(5), math.nan, 0.0), ['non-finite', 'sample 5']),
    (lambda rt, s: rt.on_state(stamp(5), 0.0, math.inf), ['non-finite', 'sample 5']),
])
def test_conflicting_unexpected_or_non_finite_samples_stop_the_trial(message, words):
    """
    Other content for a sample seen, a sample not yet due, or a non-finite value: a fault.
    """
    samples = signals(7)
    rt, _ = ready('x1', 1)
    run(rt, samples[:5])
    assert message(rt, samples) is None
    assert not rt.running
    assert rt.fault is not None and 'x1 controller stopped trial 1' in rt.fault
    for word in words:
        assert word in rt.fault
    # Nothing more is computed; the next reset clears the fault.
    y, y_dot, _, _ = samples[5]
    assert rt.on_state(stamp(5), y, y_dot) is None and rt.record() is None
    rt.announce(AttemptId(1))
    assert rt.reset(rt.announced)[0] and rt.fault is None


def test_a_restarted_plant_stops_the_running_trial():
    """
    A status from another plant instance ends the trial; the first one only registers.
    """
    rt, _ = ready('y', 1)
    assert rt.on_plant_status('running', 'a', AttemptId(1)) is None
    assert rt.on_plant_status('running', 'a', AttemptId(1)) is None and rt.running
    # A restarted plant reset for this very attempt: the trial goes on.
    assert rt.on_plant_status('ready', 'b', AttemptId(1)) is None and rt.running
    why = rt.on_plant_status('idle', 'c', None)
    assert why is not None and 'b -> c' in why and not rt.running
    rt2, _ = ready('y', 1)
    assert 'aborted' in rt2.on_plant_status('aborted', 'a', AttemptId(1)) and not rt2.running


def test_a_status_of_an_earlier_attempt_is_stale_and_a_later_one_stops_the_trial():
    """
    A late status of an earlier attempt is ignored and counted; one of a later attempt means
    this controller missed a reset: its trial stops.
    """
    rt, _ = ready('x1', 2)
    rt.announce(AttemptId(2, 3))
    rt.offer_memory(document(2, profile(2)), 'test')
    assert rt.reset(rt.announced)[0]
    for stale in (AttemptId(1, 1), AttemptId(2, 2), None):
        assert rt.on_plant_status('aborted', 'a', stale) is None
    assert rt.running and rt.stale == 3
    why = rt.on_plant_status('ready', 'a', AttemptId(3, 1))
    assert why == 'the plant runs trial 3 attempt 1' and not rt.running


def test_trial_ends_after_n_samples():
    """
    After N samples the trial is over: running is False and more messages are ignored.
    """
    samples = signals(8)
    rt, _ = ready('x2', 1)
    run(rt, samples[:N - 1])
    assert rt.running
    assert rt.next_sample == N - 1
    run(rt, samples, start=N - 1)
    assert not rt.running
    assert rt.next_sample == N
    assert rt.on_state(stamp(N), 0.0, 0.0) is None
    assert rt.on_state(stamp(N - 1), 0.0, 0.0) is None
    assert rt.on_state(stamp(0), 0.0, 0.0) is None
    assert rt.ignored == 3 and rt.fault is None


def test_next_trial_after_a_finished_one():
    """
    After a finished trial the next announced trial resets and starts from v = 0, k = 0.
    """
    samples = signals(9)
    rt, _ = ready('y', 1)
    run(rt, samples)
    prof2 = profile(22)
    rt.announce(AttemptId(2))
    rt.offer_memory(document(2, prof2), 'test')
    ok, message = rt.reset(rt.announced)
    assert ok, message
    assert rt.trial == 2
    assert run(rt, samples) == expected_outputs('y', GAINS, prof2, samples)


# Gains --------------------------------------------------------------------------------

def test_gains_take_effect_only_at_the_next_reset():
    """
    Gains set mid-trial leave the current trial's outputs unchanged; the next trial uses them.
    """
    samples = signals(10)
    rt, prof = ready('x1', 1)
    got = run(rt, samples[:300])
    rt.set_gains(OTHER_GAINS)
    got += run(rt, samples, start=300)
    assert got == expected_outputs('x1', GAINS, prof, samples)
    prof2 = profile(33)
    rt.announce(AttemptId(2))
    rt.offer_memory(document(2, prof2), 'test')
    assert rt.reset(rt.announced)[0]
    got2 = run(rt, samples)
    assert got2 == expected_outputs('x1', OTHER_GAINS, prof2, samples)
    assert got2 != expected_outputs('x1', GAINS, prof2, samples)


def test_gains_set_before_a_refused_reset_wait_for_an_accepted_one():
    """
    Pending gains survive a refused reset (running or invalid) and apply at the accepted one.
    """
    samples = signals(12)
    rt, prof = ready('x2', 1)
    rt.set_gains(OTHER_GAINS)
    got = run(rt, samples[:10])
    assert not rt.reset(rt.announced)[0]                                  # refused: running
    got += run(rt, samples, start=10)
    assert got == expected_outputs('x2', GAINS, prof, samples)
    rt.announce(AttemptId(2))
    rt.offer_memory(document(1, prof), 'test')                # refused: other trial
    assert not rt.reset(rt.announced)[0]
    prof2 = profile(44)
    rt.offer_memory(document(2, prof2), 'test')
    assert rt.reset(rt.announced)[0]
    assert run(rt, samples) == expected_outputs('x2', OTHER_GAINS, prof2, samples)


def test_gains_before_the_first_reset_apply_to_the_first_trial():
    """
    Gains set on an idle runtime are used from the first trial on.
    """
    samples = signals(13)
    prof = profile(1)
    rt = AxisRuntime('y', GIST, GAINS, TIMING)
    offer_reference(rt)
    rt.set_gains(OTHER_GAINS)
    rt.announce(AttemptId(1))
    rt.offer_memory(document(1, prof), 'test')
    assert rt.reset(rt.announced)[0]
    assert run(rt, samples) == expected_outputs('y', OTHER_GAINS, prof, samples)


# stop() -------------------------------------------------------------------------------

def test_stop_ends_the_trial_and_a_reset_restarts_it():
    """
    stop() ends a trial early; messages are then ignored and a reset starts over from k = 0.
    """
    samples = signals(14)
    rt, prof = ready('x1', 1)
    run(rt, samples[:50])
    rt.stop()
    assert not rt.running
    y, y_dot, _, _ = samples[50]
    assert rt.on_state(stamp(50), y, y_dot) is None
    assert rt.ignored == 1 and rt.record() is None
    ok, message = rt.reset(rt.announced)
    assert ok, message
    assert rt.next_sample == 0
    # The law starts again from v = 0: the same outputs as a fresh controller.
    assert run(rt, samples) == expected_outputs('x1', GAINS, prof, samples)


def test_stop_when_idle_is_harmless():
    """
    stop() without a running trial changes nothing.
    """
    rt = AxisRuntime('y', GIST, GAINS, TIMING)
    rt.stop()
    assert not rt.running
    offer_reference(rt)
    rt.announce(AttemptId(1))
    rt.offer_memory(document(1, profile(1)), 'test')
    assert rt.reset(rt.announced)[0]


def test_a_repeated_reset_before_the_first_sample_is_accepted():
    """
    A lost answer makes the manager ask again: before sample 0 that is a fresh reset.
    """
    samples = signals(16)
    rt, prof = ready('x1', 1)
    ok, message = rt.reset(rt.announced)
    assert ok, message
    run(rt, samples[:1])
    ok, message = rt.reset(rt.announced)
    assert not ok and 'running (sample 1)' in message


# The wall clock: the newest state only --------------------------------------------------


def test_in_lockstep_a_state_ahead_of_the_one_due_stops_the_trial():
    samples = signals(21)
    rt, _ = ready()
    run(rt, samples[:3])
    assert rt.on_state(stamp(5), *samples[5][:2]) is None
    assert 'for sample 5 arrived at sample 3' in rt.fault and rt.skipped == ()


def test_on_the_wall_clock_a_newer_state_skips_the_samples_before_it():
    """The law steps once per state taken; the skipped rows stay empty (NaN) and are named."""
    samples = signals(22)
    rt, prof = ready(newest_only=True)
    taken = [k for k in range(N) if k not in (3, 4, 10)]
    outputs = {k: rt.on_state(stamp(k), *samples[k][:2]) for k in taken}
    assert rt.fault is None and rt.skipped == (3, 4, 10)
    law = GIST.axis_controller(GAINS, 0, TIMING.sample_time)
    law.reset()
    for k in taken:  # the same law, fed only the states taken, with their memory
        y, y_dot, r, r_dot = samples[k]
        assert outputs[k] == law.step(y, y_dot, r, r_dot, float(prof[k, 0])), k
    table = rt.record()
    assert table is not None
    first = table.fields.index('position')
    assert np.isnan(table.data[[3, 4, 10], first:]).all()
    assert np.isfinite(np.delete(table.data, [3, 4, 10], axis=0)).all()
    # A state behind the one due is still no state of the plant's.
    rt, _ = ready(newest_only=True)
    run(rt, samples[:4])
    rt.on_state(stamp(6), *samples[6][:2])
    assert rt.on_state(stamp(5), *samples[5][:2]) is None and 'for sample 5' in rt.fault
    # A reset forgets the skipped samples of the attempt before.
    rt.announce(AttemptId(1, 2))
    rt.offer_memory(document(1, prof), 'test')
    assert rt.reset(rt.announced)[0] and rt.skipped == ()


def test_the_collector_is_off_from_the_reset_to_the_last_command():
    """A reset holds the collector off; asking for the record after the last sample ends it."""
    import gc
    rt, prof = ready()
    assert not gc.isenabled()
    run(rt, signals(1))
    assert rt.record() is not None and gc.isenabled()
    stopped, _ = ready(trial=2)
    assert not gc.isenabled()
    stopped.stop()
    assert gc.isenabled()
