"""The convergence condition: closed forms, an independent loop response, and offline runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gantry_common.spec import ConfigError
from gist_controller.laws.loop_model import impulse_response
from ilc_core import convergence
from ilc_core.convergence_lifted import lifted_truth, operator_radius_norm
from ilc_core.offline import TrialAborted, run_offline
from ilc_core.scenario_file import load_scenario

TRIALS = 20


def realistic(mode_hz: float) -> list[str]:
    """Return one sample of delay, a 1 kHz current loop and a mode of ``mode_hz`` on every axis."""
    return ['plant.command_delay:=1', 'plant.amplifier_bandwidth:=1000.0',
            f'plant.mode_frequency:=[{mode_hz},{mode_hz},{mode_hz}]',
            'plant.mode_damping:=[0.02,0.02,0.02]', 'plant.mode_mass_fraction:=[0.2,0.2,0.2]']


def feedback(law: str) -> list[str]:
    """Return the realistic-tuned PID (7.8 Hz, derivative filter 2) as ``law``'s feedback."""
    return [f'controller.law:={law}', f'{law}.bandwidth:=7.8', f'{law}.derivative_filter:=2.0']


PD_ILC = ['pid_ilc.learning_gain:=1.0', 'pid_ilc.lead:=2']
NO_ILC = ['noilc.model_delay:=1', 'noilc.input_weight:=30000.0', 'noilc.change_weight:=1000.0']


def test_static_gain_condition_is_one_minus_the_loop_gain():
    """A static PS = p with a static L = l and Q = 1: the condition is |1 - l p| exactly."""
    freqs = np.linspace(1.0, 400.0, 5)
    for product in (0.5, 1.0, 1.9, 2.5):
        learned = np.full((freqs.size, 1), product, dtype=complex)
        magnitude = convergence.condition(np.ones(freqs.size), learned)
        assert np.allclose(magnitude, abs(1.0 - product), rtol=0.0, atol=1e-15)
    bands = convergence.bands_of(freqs, np.full((freqs.size, 1), 1.5))
    assert [(b.low_hz, b.high_hz) for b in bands] == [(1.0, 400.0)]


def test_zero_phase_q_is_the_squared_butterworth():
    """|H|^2 of the forward-backward Butterworth: 1 at DC, 1/2 at the cutoff, 1 when off."""
    gain = convergence.zero_phase_gain(np.array([0.0, 12.0, 490.0]), 12.0, 1e-3)
    assert gain[0] == pytest.approx(1.0, abs=1e-12)
    assert gain[1] == pytest.approx(0.5, abs=1e-12)
    assert gain[2] < 1e-6
    assert np.all(convergence.zero_phase_gain(np.array([1.0, 300.0]), 0.0, 1e-3) == 1.0)


def test_lifted_static_gain_radius_in_closed_form():
    """G_d = p I, G = p_t I: T = (1 - (r + p p_t) / (p^2 + r + s)) I, radius = norm = its |.|."""
    n_samples, p, p_t, r, s = 40, 2.0, 3.5, 0.7, 0.2
    markov = np.zeros(n_samples)
    markov[1] = p
    truth_markov = np.zeros(n_samples)
    truth_markov[1] = p_t
    radius, norm = operator_radius_norm(markov, lifted_truth(truth_markov, 1), 1, r, s)
    expected = abs(1.0 - (r + p * p_t) / (p * p + r + s))
    assert radius == pytest.approx(expected, rel=1e-8)
    assert norm == pytest.approx(expected, rel=1e-8)


def test_design_loop_matches_the_stepped_kernel():
    """The analytic PS of the design loop is the DFT of the PID kernel stepped on the model."""
    scenario = load_scenario(None, feedback('pid_ilc') + [
        'pid_ilc.model_delay:=1', 'pid_ilc.model_amplifier_bandwidth:=1000.0'])
    design, ts, size = scenario.law_gains, 1e-3, 12000
    markov = impulse_response(design, 2, ts, size, 1, 1000.0)
    freqs = np.fft.rfftfreq(size, ts)[1:2000:97]
    stepped = np.fft.rfft(markov)[1:2000:97]
    analytic, _ = convergence.design_loop(design, 2, ts, freqs, 1, 1000.0)
    assert np.max(np.abs(analytic - stepped)) < 1e-6 * np.max(np.abs(stepped))


def test_inverse_filter_converges_on_its_design_model():
    """L PS = g |PS|^2 / (|PS|^2 + b) on the design model: the condition is below 1 for g = 1."""
    scenario = load_scenario(None, feedback('pid_ilc') + [
        'pid_ilc.learning_filter:=inverse', 'pid_ilc.learning_gain:=1.0',
        'pid_ilc.inverse_regularization:=0.1'])
    check = convergence.check(scenario, 'design')
    assert check.converges and check.maximum < 1.0 and not check.bands


def test_no_ilc_s_q_filter_scales_its_condition_by_q_per_pass():
    """With q_cutoff and q_passes the frequency form is |Q|^passes times the one without Q."""
    base = feedback('noilc') + NO_ILC + realistic(50.0)
    plain = convergence.check(load_scenario(None, base), 'plant', lifted=False)
    filtered = convergence.check(load_scenario(None, base + [
        'noilc.q_cutoff:=20.0', 'noilc.q_passes:=2']), 'plant', lifted=False)
    ts = load_scenario().timing.sample_time
    q = convergence.zero_phase_gain(plain.freqs_hz, 20.0, ts) ** 2
    assert np.allclose(filtered.magnitude, plain.magnitude * q[:, None], rtol=1e-12)
    assert plain.bands and not filtered.bands  # the mode's band is filtered out


def test_gist_is_refused_and_a_law_without_learning_has_no_condition():
    """GIST-ILC is not covered (a clear error); the PID alone learns nothing (None)."""
    with pytest.raises(ConfigError, match='GIST-ILC is not covered'):
        convergence.check(load_scenario(None, ['controller.law:=gist']))
    assert convergence.check(load_scenario(None, ['controller.law:=pid'])) is None


def maxae_per_trial(scenario) -> list[float]:
    """Return each trial's MaxAE offline; a trip of the stage ends the list with inf."""
    try:
        return [r.metrics()['maxae'] for r in run_offline(scenario, TRIALS)]
    except TrialAborted:
        return [math.inf]


# Measured (MaxAE of e_d, trial 1 -> 20): PD-ILC q 8 Hz 23 -> 6.0 um; q 200 Hz 23 um -> 79 mm;
# NO-ILC 80 Hz mode 22 -> 2.8 um; 50 Hz mode 23 um -> 21 mm. Check on the plant: peaks 0.998,
# 8.3 (14-92 Hz), lifted radius 0.61 and 4.3 (22-54 Hz).
@pytest.mark.parametrize('name, settings, converges, band', [
    ('pd_ilc_q8', realistic(50.0) + feedback('pid_ilc') + PD_ILC + ['pid_ilc.q_cutoff:=8.0'],
     True, None),
    ('pd_ilc_q200', realistic(50.0) + feedback('pid_ilc') + PD_ILC
     + ['pid_ilc.q_cutoff:=200.0'], False, 43.0),
    ('noilc_80hz', realistic(80.0) + feedback('noilc') + NO_ILC, True, None),
    ('noilc_50hz', realistic(50.0) + feedback('noilc') + NO_ILC, False, 43.0),
])
def test_the_check_predicts_the_offline_runs(name, settings, converges, band):
    """Called convergent: MaxAE falls over 20 trials; divergent: it grows at least 100x."""
    scenario = load_scenario(None, settings)
    check = convergence.check(scenario, 'plant')
    assert check.converges is converges, check.summary()
    if band is not None:
        assert any(b.low_hz <= band <= b.high_hz for b in check.bands), check.summary()
    maxae = maxae_per_trial(scenario)
    if converges:
        assert len(maxae) == TRIALS and maxae[-1] < 0.5 * maxae[0], maxae
    else:
        assert max(maxae) > 100.0 * maxae[0] or maxae == [math.inf], maxae


def test_a_measured_frf_gives_the_condition_at_its_lines(tmp_path):
    """An FRF file holding the design loop's PS gives the design model's condition there."""
    from ilc_core.identify import FrequencyResponse, save_frf
    scenario = load_scenario(None, feedback('pid_ilc') + [
        'pid_ilc.learning_filter:=inverse', 'pid_ilc.learning_gain:=1.5'])
    freqs = np.array([2.0, 10.0, 40.0, 120.0])
    ps, _ = convergence.design_responses(scenario, freqs)
    full = np.zeros((freqs.size, 3, 3), dtype=complex)
    full[:, range(3), range(3)] = ps
    path = tmp_path / 'frf.npz'
    save_frf(FrequencyResponse(freqs, full, full, np.ones(full.shape), np.ones(full.shape),
                               1e-3), path)
    measured = convergence.check(scenario, 'frf', path)
    designed = convergence.check(scenario, 'design', freqs_hz=freqs)
    assert np.allclose(measured.magnitude, designed.magnitude, rtol=1e-12, atol=0.0)
    assert str(path) in measured.source
    with pytest.raises(ConfigError, match='Ts = 0.001 s, the scenario runs Ts = 0.002 s'):
        convergence.check(load_scenario(None, feedback('pid_ilc') + [
            'sample_time:=0.002']), 'frf', path)


def test_lifted_radius_on_the_design_model_is_s_over_the_smallest_eigenvalue_of_m():
    """On its own model T = s M^-1: the radius is s / (sigma_min(G_d)^2 + r + s) (ARPACK path)."""
    design = load_scenario(None, feedback('noilc') + NO_ILC).law_gains
    n_samples, lead = 600, 2  # above DENSE_BELOW: ARPACK
    markov = impulse_response(design, 0, 1e-3, n_samples, 1, 0.0) / 1e-6
    model = lifted_truth(markov, lead)
    radius, norm = operator_radius_norm(markov, model, lead, 3e4, 1e3)
    smallest = np.linalg.svd(model, compute_uv=False)[-1]
    expected = 1e3 / (smallest ** 2 + 3e4 + 1e3)
    assert radius == pytest.approx(expected, rel=1e-6)
    assert norm == pytest.approx(expected, rel=1e-6)  # s M^-1 is symmetric
