"""The multisine, the closed-loop estimator and the FRF file, against independent computations."""

import math

import numpy as np
import pytest
from scipy import signal

from gantry_sim.plant import PlantParams
from ilc_core.frf_model import plant_response
from ilc_core.identify import (FrequencyResponse, closed_loop_frf, design_multisine,
                               estimate_response, excitation_profile, load_frf,
                               measured_process_sensitivity, save_frf)
from ilc_core.scenario_file import load_scenario

TS = 1e-3


def crest_factor(x: np.ndarray) -> float:
    """Return peak over RMS."""
    return float(np.max(np.abs(x)) / np.sqrt(np.mean(x ** 2)))


def test_multisine_excites_its_lines_only_at_its_rms():
    """Odd grid: odd harmonics in the band, equal amplitudes, nothing elsewhere, the RMS asked."""
    sine = design_multisine(TS, 0.5, 5.0, 100.0, 0.7, grid='odd')
    assert sine.period == 500
    assert np.all(sine.lines % 2 == 1)
    assert sine.frequencies.min() >= 5.0 and sine.frequencies.max() <= 100.0
    assert list(sine.lines) == list(range(3, 51, 2))
    x = sine.one_period()
    assert math.isclose(np.sqrt(np.mean(x ** 2)), 0.7, rel_tol=1e-12)
    spectrum = np.abs(np.fft.rfft(x))
    others = np.setdiff1d(np.arange(spectrum.size), sine.lines)
    assert np.max(spectrum[others]) < 1e-9 * np.max(spectrum)
    assert np.ptp(spectrum[sine.lines]) < 1e-9 * np.max(spectrum)
    full = design_multisine(TS, 0.5, 5.0, 100.0, 0.7, grid='full')
    assert list(full.lines) == list(range(3, 51))


def test_schroeder_phases_lower_the_crest_factor():
    """Schroeder's phases: a crest factor below 2, where equal phases give sqrt(2 K)."""
    sine = design_multisine(TS, 1.0, 1.0, 200.0, 1.0, grid='full')
    zero = type(sine)(sine.period, TS, sine.lines, np.zeros(sine.lines.size), 1.0)
    assert crest_factor(sine.one_period()) < 2.0
    assert math.isclose(crest_factor(zero.one_period()), math.sqrt(2 * sine.lines.size),
                        rel_tol=1e-6)
    random = design_multisine(TS, 1.0, 1.0, 200.0, 1.0, phase='random', seed=3)
    again = design_multisine(TS, 1.0, 1.0, 200.0, 1.0, phase='random', seed=3)
    assert np.array_equal(random.phases, again.phases)


@pytest.mark.parametrize('args, words', [
    ((TS, 0.5, 600.0, 700.0, 1.0), 'no line'),
    ((TS, 0.5, 5.0, 100.0, 0.0), 'rms'),
])
def test_bad_multisines_are_refused(args, words):
    """A band without lines, or no amplitude, is an error that says which."""
    with pytest.raises(ValueError, match=words):
        design_multisine(*args)


def test_estimator_recovers_a_filter_exactly_and_noise_lowers_the_coherence():
    """
    A known discrete filter: the estimate is freqz's response at the lines; with output
    noise the coherence falls where the response is small and the error stays within
    the standard bound for that coherence.
    """
    sine = design_multisine(TS, 0.5, 2.0, 400.0, 1.0, grid='full')
    b, a = signal.butter(2, 50.0, fs=1.0 / TS)
    d = sine.signal(8)
    y = signal.lfilter(b, a, d)
    h, coherence = estimate_response(d, y[:, None], sine.period, 2, sine.lines)
    _, expected = signal.freqz(b, a, worN=sine.frequencies, fs=1.0 / TS)
    assert np.max(np.abs(h[:, 0] / expected - 1.0)) < 1e-9
    assert np.min(coherence) > 1.0 - 1e-12
    noise = np.random.default_rng(0).normal(0.0, 0.05, d.size)
    h, coherence = estimate_response(d, (y + noise)[:, None], sine.period, 2, sine.lines)
    coherence = coherence[:, 0]
    low = sine.frequencies < 20.0
    assert np.min(coherence[low]) > 0.99 and np.max(coherence[sine.frequencies > 300]) < 0.9
    bands = [(sine.frequencies >= f) & (sine.frequencies < f + 100.0) for f in (0, 100, 200)]
    means = [np.mean(coherence[band]) for band in bands]
    assert means[0] > means[1] > means[2]  # falls with |H|
    # Where coherent, |error| / |H| ~ sqrt((1 - coherence) / coherence) (6 periods: a
    # factor 4 margin); with few periods a low coherence is itself too noisy to bound by.
    good = coherence > 0.9
    bound = 4.0 * np.sqrt((1.0 - coherence[good]) / coherence[good])
    assert np.all(np.abs(h[good, 0] / expected[good] - 1.0) < bound)


def test_closed_loop_frf_takes_the_plant_out_of_a_loop():
    """A 3 x 3 static gain plant closed by a static gain: PS S^-1 gives the plant back."""
    sine = design_multisine(TS, 0.2, 5.0, 100.0, 1.0)
    plant = np.array([[2.0, 0.5, 0.0], [0.3, 1.5, 0.0], [0.0, 0.0, 1.0]])
    gain = np.diag([0.4, 0.6, 0.2])
    s = np.linalg.inv(np.eye(3) + gain @ plant)
    runs = []
    for axis in range(3):
        d = excitation_profile(sine, 1, 3, axis)
        u = d @ s.T
        runs.append((d[:, axis], u @ plant.T, u))
    frf = closed_loop_frf(sine, 1, runs)
    assert np.allclose(frf.plant, plant[None], atol=1e-12)
    assert np.allclose(frf.s, s[None], atol=1e-12)
    assert np.allclose(frf.axis_ps(), np.diagonal(plant @ s)[None], atol=1e-12)


def test_frf_file_round_trip_and_the_measured_ps(tmp_path):
    """save_frf / load_frf keep every array; measured_process_sensitivity is PS's diagonal."""
    rng = np.random.default_rng(1)
    shape = (7, 3, 3)

    def cplx() -> np.ndarray:
        return rng.normal(size=shape) + 1j * rng.normal(size=shape)
    frf = FrequencyResponse(np.linspace(1.0, 7.0, 7), cplx(), cplx() + 3 * np.eye(3),
                            rng.uniform(size=shape), rng.uniform(size=shape), TS)
    path = tmp_path / 'frf.npz'
    save_frf(frf, path)
    back = load_frf(path)
    for name in ('freqs_hz', 'ps', 's', 'coherence_ps', 'coherence_s'):
        assert np.array_equal(getattr(back, name), getattr(frf, name))
    assert back.sample_time == TS
    freqs, ps = measured_process_sensitivity(path)
    assert np.array_equal(freqs, frf.freqs_hz)
    assert ps.shape == (7, 3) and np.array_equal(ps[:, 1], frf.ps[:, 1, 1])


def test_a_file_that_is_not_an_frf_is_named(tmp_path):
    """A wrong or missing file: ValueError with its path and what is missing."""
    path = tmp_path / 'other.npz'
    np.savez(path, freqs_hz=np.ones(2))
    with pytest.raises(ValueError, match=f'{path}.*missing ps'):
        load_frf(path)
    with pytest.raises(ValueError, match='cannot read'):
        load_frf(tmp_path / 'absent.npz')


def test_rigid_y_axis_model_is_the_zoh_of_kf_over_s_times_m_s_plus_gamma():
    """The analytic Y axis (no mode, no cogging) equals scipy's ZOH of Kf / (s (me s + Ge))."""
    base = load_scenario().plant
    params = PlantParams(**{**base.__dict__, 'cogging_amplitude': (0.0, 0.0, 0.0)})
    freqs = np.array([1.0, 10.0, 100.0, 400.0])
    py, pv = plant_response(params, TS, freqs)
    num, den, _ = signal.cont2discrete(([params.k_f], [params.m_e, params.gamma_e, 0.0]), TS,
                                       method='zoh')
    _, expected = signal.freqz(num[0], den, worN=freqs, fs=1.0 / TS)
    assert np.max(np.abs(py[:, 2, 2] / expected - 1.0)) < 1e-9
    assert np.all(py[:, 2, :2] == 0.0)
