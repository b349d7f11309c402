"""NO-ILC on a design model with friction: linearised along the reference, and its Q-filter."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import test_noilc
from test_noilc import DESIGN, SHORT, TS, closed_loop_state_space, design, random_trial

from gantry_common.filters import zero_phase_lowpass
from gantry_common.spec import ConfigError
from gist_controller.laws import TrialSignals, noilc
from gist_controller.laws.loop_model import (friction_damping, impulse_response,
                                             linearised_responses)
from gist_controller.laws.pid import design_pid_gains

FRICTION = (5.0, 6.0, 4.0)
"""The nominal plant's Coulomb friction (N)."""
VS = 1e-3
"""The nominal plant's friction velocity scale (m/s)."""


def move_and_dwell(n_samples: int) -> np.ndarray:
    """Return a reference rate (m/s): at rest, a smooth move up to 0.1 m/s, at rest again."""
    rate = np.zeros(n_samples)
    move = np.arange(n_samples // 4, 3 * n_samples // 4)
    rate[move] = 0.05 * (1.0 - np.cos(2.0 * np.pi * (move - move[0]) / move.shape[0]))
    return rate


def test_the_friction_slope_is_fc_over_vs_at_rest_and_vanishes_in_motion():
    """d/dv Fc tanh(v / vs) = Fc / vs sech^2(v / vs), added to the viscous damping."""
    rate = np.array([0.0, VS, -VS, 0.1, 1e3])
    got = friction_damping(DESIGN, 0, 5.0, VS, rate)
    gamma = DESIGN.model_damping[0]
    sech2 = 1.0 / np.cosh(1.0) ** 2
    assert got == pytest.approx([gamma + 5e3, gamma + 5e3 * sech2, gamma + 5e3 * sech2, gamma,
                                 gamma], rel=1e-12)


@pytest.mark.parametrize('delay, bandwidth', [(0, 0.0), (1, 2000.0), (2, 1000.0)])
def test_constant_damping_gives_the_time_invariant_loop(delay, bandwidth):
    """With one damping throughout, column j is column 0 shifted by j: the Toeplitz model."""
    block = design(bandwidth=7.8, model_delay=delay, model_amplifier_bandwidth=bandwidth)
    damping = np.full(SHORT, block.model_damping[1])
    got = linearised_responses(block, 1, TS, damping, delay, bandwidth)
    markov = impulse_response(block, 1, TS, SHORT, delay, bandwidth)
    scale = np.max(np.abs(markov))
    for j in (0, 1, 37, SHORT - 1):
        assert np.allclose(got[j:, j], markov[:SHORT - j], rtol=0.0, atol=1e-12 * scale)
        assert not np.any(got[:j, j])


@pytest.mark.parametrize('delay, bandwidth', [(0, 0.0), (1, 2000.0)])
def test_a_varying_damping_gives_the_hand_built_time_varying_loop(delay, bandwidth,
                                                                  monkeypatch):
    """Y[k, j] = C A_(k-1) ... A_(j+1) B_j with each sample's own (A, B), built by hand."""
    block = design(bandwidth=7.8, model_delay=delay, model_amplifier_bandwidth=bandwidth)
    # The PID is the design's (tuned on the viscous damping); only the plant's damping varies.
    gains = design_pid_gains(block)
    monkeypatch.setattr(test_noilc, 'design_pid_gains', lambda _: gains)
    damping = friction_damping(block, 2, FRICTION[2], VS, move_and_dwell(SHORT))
    assert damping.max() > 20.0 * damping.min()  # the model really varies
    got = linearised_responses(block, 2, TS, damping, delay, bandwidth)
    steps = [closed_loop_state_space(dataclasses.replace(block, model_damping=(c, c, c)), 2,
                                     delay, bandwidth) for c in damping]
    expected = np.zeros((SHORT, SHORT))
    for j in range(SHORT):
        state = steps[j][1].copy()  # the impulse at j enters through B_j
        for k in range(j + 1, SHORT):
            expected[k, j] = state[0]
            state = steps[k][0] @ state
    scale = np.max(np.abs(expected))
    assert np.allclose(got, expected, rtol=0.0, atol=1e-9 * scale)


def test_the_lifted_model_is_linearised_along_the_reference_rate():
    """G is the time-varying response from u(0..n-1) to y(lead..N-1); without r' it is refused."""
    block = design(model_delay=1, model_coulomb_friction=FRICTION)
    rate = move_and_dwell(SHORT)
    lifted = noilc.lifted_model(block, 0, TS, SHORT, rate)
    damping = friction_damping(block, 0, FRICTION[0], VS, rate)
    full = linearised_responses(block, 0, TS, damping, 1, block.model_amplifier_bandwidth)
    assert np.array_equal(lifted, full[2:, :SHORT - 2])
    assert not np.any(np.triu(lifted, 1)) and np.all(np.diag(lifted) != 0.0)
    error, memory = random_trial(SHORT)
    with pytest.raises(ConfigError, match=r'noilc\.model_coulomb_friction'):
        noilc.update(block, TrialSignals(1, error, error, memory, memory, TS))


def test_the_update_minimises_the_cost_on_the_time_varying_model():
    """u_{j+1} solves (G'G + r + s) du = -(r u_j + G'e_j) per axis with the time-varying G."""
    block = design(model_delay=1, model_coulomb_friction=FRICTION, input_weight=0.5,
                   change_weight=2.0)
    rate = move_and_dwell(SHORT)
    error, memory = random_trial(SHORT)
    got = noilc.update(block, TrialSignals(1, error, error, memory, memory, TS, rate))
    for axis in range(3):
        g = noilc.lifted_model(block, axis, TS, SHORT, rate) / noilc.MICROMETRE
        n = g.shape[0]
        u, e = memory[:n, axis], error[2:, axis] / noilc.MICROMETRE
        step = np.linalg.solve(g.T @ g + 2.5 * np.eye(n), -(0.5 * u + g.T @ e))
        assert np.allclose(got[:n, axis], u + step, rtol=1e-9, atol=1e-12)
        assert np.all(got[n:, axis] == got[n - 1, axis])


def test_the_q_filter_smooths_the_updated_memory():
    """q_cutoff > 0: the memory is the zero-phase low-pass of the update, q_passes times."""
    error, memory = random_trial(SHORT)
    signals = TrialSignals(1, error, error, memory, memory, TS)
    plain = noilc.update(design(), signals)
    filtered = noilc.update(design(q_cutoff=20.0), signals)
    assert np.array_equal(filtered, zero_phase_lowpass(plain, 20.0, TS))
    assert not np.allclose(filtered, plain)
    twice = noilc.update(design(q_cutoff=20.0, q_passes=2), signals)
    assert np.array_equal(twice, zero_phase_lowpass(filtered, 20.0, TS))


def test_a_model_with_friction_without_the_reference_rate_is_refused_by_name():
    """plans and lifted_model both need the rate to linearise along: a clear error."""
    block = dataclasses.replace(DESIGN, model_coulomb_friction=FRICTION)
    for call in (lambda: noilc.plans(block, SHORT, TS),
                 lambda: noilc.lifted_model(block, 0, TS, SHORT)):
        with pytest.raises(ConfigError, match="noilc.model_coulomb_friction: .* reference's "
                                              'rate, which was not given'):
            call()
