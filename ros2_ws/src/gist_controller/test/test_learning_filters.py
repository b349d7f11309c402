"""PD-ILC's inverse learning filter and GIST's learning lead, against independent computations."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.linalg import toeplitz
from test_noilc import closed_loop_state_space

from gantry_common.spec import ConfigError
from gist_controller.laws import BUILT_IN_LAWS, TrialSignals, pid_ilc
from ilc_core.offline import TrialAborted, run_offline
from ilc_core.scenario_file import load_scenario

SCENARIO = load_scenario()
TS = SCENARIO.timing.sample_time
N = 1500
REALISTIC_PID = dict(bandwidth=7.803908712686429, derivative_filter=2.015447081488057)
"""The PID of config/tuned/pid.yaml (tuned on realistic plants)."""


def inverse_design(**change) -> pid_ilc.PdIlcDesign:
    """Return the pid_ilc block on the realistic PID, inverse filter (b: 1e-3), ``change``."""
    return dataclasses.replace(SCENARIO.gain_blocks['pid_ilc'], **{
        **REALISTIC_PID, 'learning_filter': 'inverse', 'inverse_regularization': 1e-3,
        **change})


def process_sensitivity(block, axis: int, delay: int, bandwidth: float,
                        frequencies: np.ndarray) -> np.ndarray:
    """Return PS(e^{jw}) = C (zI - A)^-1 B of the hand-built loop (test_noilc), m/A."""
    a, b = closed_loop_state_space(block, axis, delay, bandwidth)
    eye = np.eye(a.shape[0])
    return np.array([np.linalg.solve(np.exp(2j * np.pi * f * TS) * eye - a, b)[0]
                     for f in frequencies])


BAND = (1.0, 20.0)
"""Hz: the band the tests ask the inverse to invert (below a 40 Hz Q's cutoff)."""


def designed_product(block, axis: int, delay: int, bandwidth: float) -> tuple[np.ndarray, ...]:
    """Return (f, L PS) on the design grid: L designed, PS of the hand-built loop ``delay``."""
    markov = pid_ilc.design_markov(block, axis, N, TS)
    inverse = pid_ilc.inverse_response(markov, block.inverse_regularization)
    frequencies = np.fft.rfftfreq(markov.shape[0], TS)
    return frequencies, inverse * process_sensitivity(block, axis, delay, bandwidth,
                                                      frequencies)


@pytest.mark.parametrize('delay, bandwidth', [(0, 0.0), (1, 1000.0), (2, 1000.0)])
def test_the_inverse_times_the_loop_is_one_in_the_band(delay, bandwidth):
    """L PS ~ 1 from 1 to 20 Hz, |1 - L PS| < 1 up to Nyquist, PS of the hand-built loop."""
    block = inverse_design(model_delay=delay, model_amplifier_bandwidth=bandwidth)
    for axis in range(3):
        frequencies, product = designed_product(block, axis, delay, bandwidth)
        band = (frequencies >= BAND[0]) & (frequencies <= BAND[1])
        assert np.count_nonzero(band) > 200
        assert np.max(np.abs(product[band] - 1.0)) < 0.01
        assert np.max(np.abs(1.0 - product[1:])) < 1.0  # converges on the model at every f


def test_an_inverse_without_the_delay_does_not_invert_a_loop_with_it():
    """The model's delay matters: designed for 0 samples, L PS of a 2-sample loop is not 1."""
    block = inverse_design(model_delay=0, model_amplifier_bandwidth=0.0)
    frequencies, product = designed_product(block, 0, 2, 1000.0)
    band = (frequencies >= BAND[0]) & (frequencies <= BAND[1])
    assert np.max(np.abs(product[band] - 1.0)) > 0.1


def test_the_inverse_update_is_the_lifted_convolution():
    """f_{i+1} = f_i - g T e with T[k, j] = l(k - j), the Toeplitz of the taps."""
    block = inverse_design(model_delay=1, model_amplifier_bandwidth=1000.0, q_cutoff=0.0,
                           learning_gain=0.7, inverse_tail=0)
    rng = np.random.default_rng(4)
    error = rng.normal(0.0, 1e-6, (N, 3))
    memory = rng.normal(0.0, 0.1, (N, 3))
    got = BUILT_IN_LAWS['pid_ilc'].next_profile(
        block, TrialSignals(1, error, np.zeros_like(error), memory, memory, TS))
    taps = pid_ilc.inverse_filters(block, N, TS)
    for axis in range(3):
        lifted = toeplitz(taps[axis][N - 1:], taps[axis][N - 1::-1])  # T[k, j] = l(k - j)
        expected = memory[:, axis] - 0.7 * lifted @ error[:, axis]
        scale = np.max(np.abs(expected))
        assert np.allclose(got[:, axis], expected, rtol=0.0, atol=1e-10 * scale)


def test_the_tail_holds_the_last_learned_sample():
    """With inverse_tail T (no Q) the last T samples equal the one before them, the rest not."""
    block = inverse_design(model_delay=1, q_cutoff=0.0, inverse_tail=30)
    rng = np.random.default_rng(5)
    error, memory = rng.normal(0.0, 1e-6, (N, 3)), rng.normal(0.0, 0.1, (N, 3))
    got = pid_ilc.update(block, TrialSignals(1, error, error, memory, memory, TS))
    untailed = pid_ilc.update(dataclasses.replace(block, inverse_tail=0),
                              TrialSignals(1, error, error, memory, memory, TS))
    assert np.array_equal(got[:N - 30], untailed[:N - 30])
    assert np.array_equal(got[N - 30:], np.repeat(untailed[N - 31:N - 30], 30, axis=0))


def test_the_inverse_learns_the_design_loop_in_a_few_trials():
    """On the design loop itself e_{i+1} = e_i + PS df, a missing smooth current is learned."""
    block = inverse_design(model_delay=2, model_amplifier_bandwidth=1000.0, q_cutoff=40.0,
                           learning_gain=1.0, inverse_tail=0)
    t = np.arange(N) * TS
    window = np.sin(np.pi * t / t[-1]) ** 2  # smooth, zero at both ends
    missing = np.column_stack([0.3 * np.sin(2 * np.pi * f * t) * window
                               for f in (1.0, 1.5, 2.0)])
    markov = [pid_ilc.impulse_response(block, a, TS, N, 2, 1000.0) for a in range(3)]
    models = [toeplitz(h, np.zeros(N)) for h in markov]
    memory = np.zeros((N, 3))
    norms = []
    for trial in range(1, 9):
        error = np.column_stack([models[a] @ (memory[:, a] - missing[:, a]) for a in range(3)])
        norms.append(np.linalg.norm(error))
        memory = BUILT_IN_LAWS['pid_ilc'].next_profile(
            block, TrialSignals(trial, error, np.zeros_like(error), memory, memory, TS))
    assert norms[1] < 0.02 * norms[0] and max(norms[1:]) < 0.02 * norms[0]  # measured 7e-3


def test_the_pd_filter_is_the_default_and_unchanged():
    """The packaged block runs the PD filter; the inverse's fields do not touch it."""
    block = SCENARIO.gain_blocks['pid_ilc']
    assert block.learning_filter == 'pd'
    rng = np.random.default_rng(2)
    error, memory = rng.normal(0, 1e-6, (200, 3)), rng.normal(0, 0.1, (200, 3))
    signals = TrialSignals(1, error, error, memory, memory, TS)
    other = dataclasses.replace(block, model_delay=3, model_amplifier_bandwidth=900.0,
                                inverse_regularization=0.5)
    assert np.array_equal(pid_ilc.update(block, signals), pid_ilc.update(other, signals))


@pytest.mark.parametrize('name, value', [('learning_filter', 'zpetc'), ('model_delay', -1),
                                         ('model_amplifier_bandwidth', -5.0),
                                         ('inverse_regularization', 0.0),
                                         ('inverse_regularization', 2.0),
                                         ('inverse_tail', -1)])
def test_bad_inverse_fields_are_refused_by_name(name, value):
    """Each new field is checked, and the error names it."""
    with pytest.raises(ConfigError, match=rf'pid_ilc\.{name}'):
        inverse_design(**{name: value})


def test_an_unstable_design_loop_is_refused():
    """The 30 Hz PID with three samples of delay is unstable: no inverse, an error naming it."""
    block = dataclasses.replace(SCENARIO.gain_blocks['pid_ilc'], learning_filter='inverse',
                                model_delay=3)
    with pytest.raises(ConfigError, match=r'pid_ilc\.model_delay = 3'):
        pid_ilc.inverse_filters(block, 200, TS)


def gist_signals(n: int = 40) -> TrialSignals:
    """Return a trial's signals with a random memory and u_ilc, (n, 3)."""
    rng = np.random.default_rng(7)
    memory = rng.normal(0.0, 0.1, (n, 3))
    u_ilc = memory + rng.normal(0.0, 0.01, (n, 3))
    return TrialSignals(1, np.zeros((n, 3)), np.zeros((n, 3)), u_ilc, memory, TS)


def test_gist_without_a_lead_is_the_papers_update_bit_for_bit():
    """learning_lead 0 (the default) stores the u_ilc applied, the same floats."""
    gains = SCENARIO.gain_blocks['controller']
    assert gains.learning_lead == 0
    signals = gist_signals()
    out = BUILT_IN_LAWS['gist'].next_profile(gains, signals)
    assert out.tobytes() == signals.u_ilc.tobytes()


@pytest.mark.parametrize('lead', [1, 3])
def test_gist_with_a_lead_takes_the_increment_ahead(lead):
    """m_{i+1}(k) = m_i(k) + (u_ilc - m_i)(k + lead), the last increment held."""
    gains = dataclasses.replace(SCENARIO.gain_blocks['controller'], learning_lead=lead)
    signals = gist_signals()
    out = BUILT_IN_LAWS['gist'].next_profile(gains, signals)
    increment = signals.u_ilc - signals.memory
    n = increment.shape[0]
    for k in range(n):
        ahead = increment[min(k + lead, n - 1)]
        assert np.allclose(out[k], signals.memory[k] + ahead, rtol=0.0, atol=1e-15)


def trials_run(scenario, trials: int) -> tuple[int, str]:
    """Return how many trials completed offline, and why it stopped ('' if all did)."""
    done = []
    try:
        run_offline(scenario, trials, on_trial=lambda record, memory: done.append(record))
    except TrialAborted as exc:
        return len(done), str(exc)
    return len(done), ''


def test_without_the_tail_the_inverse_trips_the_stage_and_with_it_holds():
    """A 1 kHz current loop, the realistic PID, q_cutoff 8 Hz: the tail is what keeps it."""
    block = inverse_design(model_delay=0, model_amplifier_bandwidth=1000.0,
                           learning_gain=0.5, q_cutoff=8.0)
    plant = dataclasses.replace(SCENARIO.plant, amplifier_bandwidth=1000.0)
    scenario = dataclasses.replace(SCENARIO.with_law('pid_ilc', block), plant=plant)
    untailed = scenario.with_law('pid_ilc', dataclasses.replace(block, inverse_tail=0))
    done, reason = trials_run(untailed, 12)
    assert done < 12 and 'travel limit' in reason  # measured: trial 8 trips
    done, reason = trials_run(scenario, 12)
    assert done == 12 and not reason
