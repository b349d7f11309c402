"""
Closed-loop frequency-response identification with a periodic multisine (free of ROS).

A multisine ``d(k) = sum_l A cos(2 pi l k / P + phi_l)`` of period P samples excites the
lines l of the grid ``l / (P Ts)`` Hz between ``f_min`` and ``f_max`` (every line, or the
odd ones only: then a nonlinearity's even harmonics fall on unexcited lines), with
Schroeder phases ``phi_l = -pi n (n - 1) / K`` (n = 1..K, a low crest factor) or seeded
random ones. It is added to the command of the running feedback, one axis at a time; the
first ``settle`` periods let the loop's transient die out and are dropped.

Estimator (the standard one for periodic excitation, averaged over periods as blocks): per
period p the DFT at the excited lines gives D_p, Y_p, U_p; then ::

    PS = sum_p Y_p conj(D_p) / sum_p |D_p|^2        (d -> measured position y)
    S  = sum_p U_p conj(D_p) / sum_p |D_p|^2        (d -> total command u)
    coherence = |sum_p Y_p conj(D_p)|^2 / (sum_p |Y_p|^2 sum_p |D_p|^2)

The coherence falls below 1 where a period's response differs from the others: noise,
transients, nonlinearity (friction). With every axis excited in turn, PS and S are 3 x 3
(row: the output's axis, column: the excited axis) and the plant is ``P = PS S^-1``; its
diagonal is each axis's plant, PS's diagonal each axis's process sensitivity, the ``PS``
of the learning's convergence condition.

:func:`save_frf` writes a :class:`FrequencyResponse` as ``.npz``; :func:`load_frf` reads it
back and :func:`measured_process_sensitivity` gives a learning design ``(f, PS_jj)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

PHASES = ('schroeder', 'random')
GRIDS = ('odd', 'full')
FRF_KEYS = ('freqs_hz', 'ps', 's', 'coherence_ps', 'coherence_s', 'sample_time')


@dataclass(frozen=True)
class Multisine:
    """One period of a multisine: its lines (harmonics of 1 / (P Ts)) and their phases."""

    period: int              # P, samples
    sample_time: float       # Ts, s
    lines: np.ndarray        # (K,) harmonic numbers l, 1 <= l < P / 2
    phases: np.ndarray       # (K,) rad
    rms: float               # A, the RMS of the signal

    @property
    def frequencies(self) -> np.ndarray:
        """Return the excited frequencies l / (P Ts) (Hz)."""
        return self.lines / (self.period * self.sample_time)

    def one_period(self) -> np.ndarray:
        """Return d(k), k = 0..P-1, scaled to the RMS."""
        spectrum = np.zeros(self.period // 2 + 1, dtype=complex)
        spectrum[self.lines] = np.exp(1j * self.phases)
        signal = np.fft.irfft(spectrum, n=self.period)
        return signal * (self.rms / math.sqrt(np.mean(signal ** 2)))

    def signal(self, periods: int) -> np.ndarray:
        """Return ``periods`` periods of d back to back."""
        return np.tile(self.one_period(), periods)


def design_multisine(sample_time: float, period: float, f_min: float, f_max: float,
                     rms: float, grid: str = 'odd', phase: str = 'schroeder',
                     seed: int = 0) -> Multisine:
    """
    Return the multisine of period ``period`` s exciting ``[f_min, f_max]`` Hz.

    The period is rounded to whole samples; the lines are its harmonics in the band (odd
    ones only with grid 'odd'); ``seed`` draws the random phases.
    """
    if grid not in GRIDS:
        raise ValueError(f'grid {grid!r}: expected one of {", ".join(GRIDS)}')
    if phase not in PHASES:
        raise ValueError(f'phase {phase!r}: expected one of {", ".join(PHASES)}')
    if not rms > 0.0:
        raise ValueError(f'rms {rms!r} A: must be > 0')
    samples = int(round(period / sample_time))
    base = 1.0 / (samples * sample_time)
    nyquist = samples // 2
    lines = np.arange(1, nyquist if samples % 2 == 0 else nyquist + 1)
    lines = lines[(lines * base >= f_min * (1 - 1e-9)) & (lines * base <= f_max * (1 + 1e-9))]
    if grid == 'odd':
        lines = lines[lines % 2 == 1]
    if lines.size == 0:
        raise ValueError(f'no line of {base:g} Hz spacing (period {samples} samples) lies in '
                         f'[{f_min:g}, {f_max:g}] Hz below Nyquist {0.5 / sample_time:g} Hz')
    count = lines.size
    if phase == 'schroeder':
        n = np.arange(1, count + 1)
        phases = -math.pi * n * (n - 1) / count
    else:
        phases = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi, count)
    return Multisine(samples, sample_time, lines, phases, rms)


def excitation_profile(multisine: Multisine, settle: int, periods: int, axis: int,
                       axes: int = 3) -> np.ndarray:
    """Return the feedforward (N, axes): the multisine on ``axis``, zero elsewhere."""
    profile = np.zeros(((settle + periods) * multisine.period, axes))
    profile[:, axis] = multisine.signal(settle + periods)
    return profile


def period_spectra(signal: np.ndarray, period: int, settle: int,
                   lines: np.ndarray) -> np.ndarray:
    """Return the DFT at ``lines`` of each period after ``settle``: (periods, K, ...)."""
    signal = np.asarray(signal, dtype=float)
    periods = signal.shape[0] // period - settle
    if periods < 1:
        raise ValueError(f'{signal.shape[0]} samples hold no period of {period} after '
                         f'{settle} settling ones')
    kept = signal[settle * period:(settle + periods) * period]
    blocks = kept.reshape(periods, period, *signal.shape[1:])
    return np.fft.rfft(blocks, axis=1)[:, lines]


def estimate_response(excitation: np.ndarray, outputs: np.ndarray, period: int, settle: int,
                      lines: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (H, coherence) from ``excitation`` (N,) to each column of ``outputs`` (N, m).

    H (K, m) is the averaged cross spectrum over the auto spectrum, coherence (K, m) the
    magnitude-squared coherence over the periods after ``settle`` (module docstring).
    """
    d = period_spectra(excitation, period, settle, lines)           # (p, K)
    y = period_spectra(outputs, period, settle, lines)              # (p, K, m)
    cross = np.sum(y * np.conj(d)[:, :, None], axis=0)
    auto_d = np.sum(np.abs(d) ** 2, axis=0)[:, None]
    auto_y = np.sum(np.abs(y) ** 2, axis=0)
    with np.errstate(invalid='ignore', divide='ignore'):
        coherence = np.where(auto_y > 0.0, np.abs(cross) ** 2 / (auto_d * auto_y), 0.0)
    return cross / auto_d, coherence


@dataclass(frozen=True)
class FrequencyResponse:
    """
    The measured closed-loop responses at the excited lines, every axis excited in turn.

    ``ps[f, i, j]`` is d_j -> y_i, ``s[f, i, j]`` d_j -> u_i; the coherences likewise.
    """

    freqs_hz: np.ndarray       # (F,)
    ps: np.ndarray             # (F, 3, 3) m/A
    s: np.ndarray              # (F, 3, 3)
    coherence_ps: np.ndarray   # (F, 3, 3)
    coherence_s: np.ndarray    # (F, 3, 3)
    sample_time: float

    @property
    def plant(self) -> np.ndarray:
        """Return the plant P = PS S^-1 (F, 3, 3), m/A: the loop's feedback removed."""
        return self.ps @ np.linalg.inv(self.s)

    def axis_ps(self) -> np.ndarray:
        """Return each axis's process sensitivity PS_jj (F, 3)."""
        return np.diagonal(self.ps, axis1=1, axis2=2).copy()

    def axis_s(self) -> np.ndarray:
        """Return each axis's sensitivity S_jj (F, 3)."""
        return np.diagonal(self.s, axis1=1, axis2=2).copy()

    def axis_plant(self) -> np.ndarray:
        """Return each axis's plant P_jj (F, 3), from the 3 x 3 P."""
        return np.diagonal(self.plant, axis1=1, axis2=2).copy()

    def axis_coherence(self) -> np.ndarray:
        """Return per axis the lower of the coherences of PS_jj and S_jj (F, 3)."""
        return np.minimum(np.diagonal(self.coherence_ps, axis1=1, axis2=2),
                          np.diagonal(self.coherence_s, axis1=1, axis2=2))


def closed_loop_frf(multisine: Multisine, settle: int,
                    runs: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> FrequencyResponse:
    """
    Return the responses from one run per excited axis, in axis order.

    Each run is ``(d, y, u)``: the excitation (N,) on that axis, the measured positions
    (N, 3) and the total commands (N, 3) of its trial.
    """
    columns_ps, columns_s, coh_ps, coh_s = [], [], [], []
    for d, y, u in runs:
        h_y, c_y = estimate_response(d, y, multisine.period, settle, multisine.lines)
        h_u, c_u = estimate_response(d, u, multisine.period, settle, multisine.lines)
        columns_ps.append(h_y)
        columns_s.append(h_u)
        coh_ps.append(c_y)
        coh_s.append(c_u)
    return FrequencyResponse(multisine.frequencies, np.stack(columns_ps, axis=2),
                             np.stack(columns_s, axis=2), np.stack(coh_ps, axis=2),
                             np.stack(coh_s, axis=2), multisine.sample_time)


def save_frf(frf: FrequencyResponse, path: Path) -> None:
    """Write the responses to ``path`` (.npz; the keys of :data:`FRF_KEYS`)."""
    with open(path, 'wb') as stream:
        np.savez(stream, freqs_hz=frf.freqs_hz, ps=frf.ps, s=frf.s,
                 coherence_ps=frf.coherence_ps, coherence_s=frf.coherence_s,
                 sample_time=np.float64(frf.sample_time))


def load_frf(path: Path) -> FrequencyResponse:
    """Read a file of :func:`save_frf`; ValueError naming the file if it is not one."""
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in FRF_KEYS if k not in data.files]
            if missing:
                raise ValueError(f'{path}: not a frequency-response file (missing '
                                 f'{", ".join(missing)})')
            frf = FrequencyResponse(data['freqs_hz'], data['ps'], data['s'],
                                    data['coherence_ps'], data['coherence_s'],
                                    float(data['sample_time']))
    except (OSError, EOFError) as exc:
        raise ValueError(f'{path}: cannot read a frequency-response file ({exc})') from None
    count = frf.freqs_hz.shape[0]
    for name in FRF_KEYS[1:5]:
        if getattr(frf, name).shape != (count, 3, 3):
            raise ValueError(f'{path}: {name} has shape {getattr(frf, name).shape}, '
                             f'expected ({count}, 3, 3)')
    return frf


def measured_process_sensitivity(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Return (freqs_hz (F,), PS_jj (F, 3) complex, m/A) of a saved frequency response."""
    frf = load_frf(path)
    return frf.freqs_hz.copy(), frf.axis_ps()
