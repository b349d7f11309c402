"""The scipy zero-phase low-pass: bit for bit the hand-written filter it replaced, and sound."""

import math

import numpy as np
import pytest
from scipy.signal import butter, freqz

from gantry_common.filters import butterworth2, zero_phase_lowpass

TS = 1e-3


def biquad_by_hand(x, b, a):
    """The per-sample recursion the project used before scipy (direct form II transposed)."""
    (b0, b1, b2), (a1, a2) = b, a
    z1, z2 = x[0] * (1.0 - b0), x[0] * (b2 - a2)
    out = []
    for xk in x:
        yk = b0 * xk + z1
        z1 = b1 * xk - a1 * yk + z2
        z2 = b2 * xk - a2 * yk
        out.append(yk)
    return out


def lowpass_by_hand(signal, cutoff, sample_time):
    """The filter as it was written by hand, padding and all."""
    columns = np.asarray(signal, dtype=float).reshape(len(signal), -1)
    n = columns.shape[0]
    b, a = butterworth2(cutoff, sample_time)
    pad = min(n - 1, int(math.ceil(3.0 / (cutoff * sample_time))))
    out = np.empty_like(columns)
    for j in range(columns.shape[1]):
        x = columns[:, j]
        x = np.concatenate([2.0 * x[0] - x[pad:0:-1], x, 2.0 * x[-1] - x[-2:-pad - 2:-1]])
        forward = biquad_by_hand(x.tolist(), b, a)
        out[:, j] = biquad_by_hand(forward[::-1], b, a)[::-1][pad:pad + n]
    return out.reshape(np.shape(signal))


@pytest.mark.parametrize('cutoff, n', [(10.0, 1500), (40.0, 1500), (100.0, 300), (5.0, 50)])
def test_scipy_filter_equals_the_hand_written_one_bit_for_bit(cutoff, n):
    """The same floats, so the learning runs' results did not move with the change."""
    rng = np.random.default_rng(7)
    x = rng.normal(size=(n, 3)) + np.linspace(0.0, 2.0, n)[:, None]
    assert np.array_equal(zero_phase_lowpass(x, cutoff, TS), lowpass_by_hand(x, cutoff, TS))


def test_the_coefficients_are_scipys_butterworth():
    """scipy.signal.butter designs the same filter, to rounding."""
    b, a = butterworth2(40.0, TS)
    b_ref, a_ref = butter(2, 40.0, fs=1.0 / TS)
    assert np.allclose(b, b_ref, rtol=1e-12) and np.allclose((1.0, *a), a_ref, rtol=1e-12)


def test_zero_phase_and_squared_magnitude():
    """A sine well inside the band is not delayed; at the cutoff it loses |H|^2 = 1/2."""
    t = np.arange(4000) * TS
    slow = np.sin(2 * np.pi * 2.0 * t)
    y = zero_phase_lowpass(slow, 40.0, TS)
    assert np.max(np.abs(y[500:-500] - slow[500:-500])) < 1e-3
    b, a = butterworth2(40.0, TS)
    _, h = freqz(b, (1.0, *a), worN=[40.0], fs=1.0 / TS)
    assert abs(abs(h[0]) ** 2 - 0.5) < 1e-9
    at_cutoff = np.sin(2 * np.pi * 40.0 * t)
    gain = np.std(zero_phase_lowpass(at_cutoff, 40.0, TS)[1000:-1000]) / np.std(at_cutoff)
    assert gain == pytest.approx(0.5, abs=0.01)


def test_a_constant_passes_unchanged_and_bad_cutoffs_are_refused():
    """The steady-state start keeps a constant; a cutoff at or above Nyquist is an error."""
    assert np.allclose(zero_phase_lowpass(np.full(100, 0.3), 10.0, TS), 0.3, rtol=1e-12)
    with pytest.raises(ValueError, match='cutoff'):
        butterworth2(500.0, TS)
