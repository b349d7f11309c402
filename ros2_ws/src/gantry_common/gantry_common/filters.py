"""
The zero-phase low-pass of the learning options and of PD-ILC, on ``scipy.signal``.

A second-order Butterworth low-pass, run forward then backward (``|Q|`` = Butterworth
squared, phase exactly zero), with odd-reflection padding of ``ceil(3 / (fc Ts))``
samples at both ends and the filter state started at the steady state of the first
padded value, so that a constant passes unchanged. The recursion is
``scipy.signal.sosfilt`` (direct form II transposed); the coefficients are the bilinear
transform with frequency prewarping written out (:func:`butterworth2`), which
``scipy.signal.butter(2, fc, fs=1/Ts)`` matches to rounding. Pure numpy and scipy.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import sosfilt

Coefficients = tuple[tuple[float, float, float], tuple[float, float]]
"""``((b0, b1, b2), (a1, a2))`` of one biquad with a0 = 1."""


def butterworth2(cutoff: float, sample_time: float) -> Coefficients:
    """
    Return ``((b0, b1, b2), (a1, a2))`` of a 2nd-order Butterworth low-pass (bilinear).

    ``cutoff`` in Hz, below the Nyquist frequency; the DC gain is exactly 1 in exact
    arithmetic (``b0 + b1 + b2 = 1 + a1 + a2``). Not ``scipy.signal.butter(..., output='sos')``:
    its coefficients differ in the last bits, and 20 learning trials amplify that beyond the
    recorded tolerance (tuned GIST-ILC on masses x0.7: final MaxAE -4 %, tv_u drift -26 %).
    """
    nyquist = 0.5 / sample_time
    if not 0.0 < cutoff < nyquist:
        raise ValueError(f'cutoff {cutoff!r} Hz: must be in (0, {nyquist}) Hz')
    k = math.tan(math.pi * cutoff * sample_time)
    root2 = math.sqrt(2.0)
    norm = 1.0 / (1.0 + root2 * k + k * k)
    b0 = k * k * norm
    return (b0, 2.0 * b0, b0), (2.0 * (k * k - 1.0) * norm, (1.0 - root2 * k + k * k) * norm)


def _run(x: np.ndarray, sos: np.ndarray) -> np.ndarray:
    """Filter one padded column, its state at the steady state of its first value."""
    b0, _, b2, _, _, a2 = sos[0]
    zi = np.array([[x[0] * (1.0 - b0), x[0] * (b2 - a2)]])
    return sosfilt(sos, x, zi=zi)[0]


def zero_phase_lowpass(signal: np.ndarray, cutoff: float, sample_time: float) -> np.ndarray:
    """
    Return ``signal`` filtered forward and backward by a 2nd-order Butterworth low-pass.

    ``signal`` has shape (N,) or (N, m) (each column filtered alone); ``cutoff`` in Hz.
    The result has zero phase: the impulse response is symmetric, a sine is not delayed.
    """
    data = np.asarray(signal, dtype=float)
    columns = data.reshape(data.shape[0], -1)
    n = columns.shape[0]
    (b0, b1, b2), (a1, a2) = butterworth2(cutoff, sample_time)
    sos = np.array([[b0, b1, b2, 1.0, a1, a2]])
    pad = min(n - 1, int(math.ceil(3.0 / (cutoff * sample_time))))
    out = np.empty_like(columns)
    for j in range(columns.shape[1]):
        x = columns[:, j]
        if pad > 0:
            head = 2.0 * x[0] - x[pad:0:-1]
            tail = 2.0 * x[-1] - x[-2:-pad - 2:-1]
            x = np.concatenate([head, x, tail])
        forward = _run(x, sos)
        backward = _run(forward[::-1].copy(), sos)[::-1]
        out[:, j] = backward[pad:pad + n]
    return out.reshape(data.shape)
