"""
The PID of :mod:`gist_controller.laws.pid` plus a PD-type ILC with a zero-phase Q-filter.

With ``e = y - r`` the learning law ``u_{i+1} = Q(u_i + L e_i)`` of the ``r - y``
convention reads::

    f_{i+1}(k) = Q[ f_i(k) - (lp e_i(k + delta) + ld e_i'(k + delta)) ]

with ``lp, ld = learning_gain * (kp, kd)`` of each axis's PID, a lead ``delta`` (u(k) first
shows in y(k + 1)) and ``Q`` the zero-phase low-pass
:func:`gantry_common.filters.zero_phase_lowpass` (scipy) at ``q_cutoff``. The feedforward
f_i is the memory; each step is the PID's compiled kernel. Its gain block is ``pid_ilc.*``.

**The inverse learning filter** (``learning_filter: inverse``; ``pd`` is the filter above)
replaces ``lp e + ld e'`` by an approximate inverse of the design loop's process
sensitivity PS (feedforward current to measured position, :mod:`.loop_model`: the PID on
the block's design model, with ``model_delay`` samples of delay and the current loop of
``model_amplifier_bandwidth``)::

    f_{i+1} = Q[ f_i - learning_gain (l * e_i) ],   L(z) = PS*(z) / (|PS(z)|^2 + b)

(``*``: the convolution over the trial, non-causal; e_{i+1} = e_i + PS (f_{i+1} - f_i)), the
regularised (Tikhonov) inverse: L PS = |PS|^2 / (|PS|^2 + b) is real, in (0, 1), and close
to 1 wherever |PS| is well above sqrt(b) = ``inverse_regularization`` max|PS|, so on the
design model ``|Q (1 - learning_gain L PS)| < 1`` at every frequency for a learning gain in
(0, 2). It inverts the delay, the current loop's lag and the sampling zeros as the design
model has them; Q stops it inverting what the model lacks (a mode) above ``q_cutoff``.
The filter's taps are the inverse FFT of L on a grid of 8 N points, kept over the lags
-(N-1)..N-1 (all that act within a trial), the error taken as zero outside the trial (a
held last error would feed the inverse's near-integrator a step: on the design loop that
leaves 7 times more residual error). ``lead`` is the PD filter's only (the inverse has its own).
The last ``inverse_tail`` samples of the trial hold the feedforward of the sample before them:
a sample near the end acts on few (or no) measured samples, and the non-causal inverse,
truncated there, makes the end of the memory grow from trial to trial (measured: a 1 kHz
current loop, q_cutoff 8 Hz, inverse_regularization 1e-3, the tail 0: the stage trips the
travel limit in trial 8; 100 samples hold it).

**Its limit.** With the PID's integrator PS is zero at DC, so L's low-frequency part is a
near-integrator whose taps reach far beyond the trial; within a finite trial the product of
the two truncated operators is then not close to I at low frequency, and a small
``inverse_regularization`` lets the memory's low-frequency content drift from trial to
trial (measured on the realistic PID, a 50 Hz mode and no delay, model_delay 1, 1 kHz,
q_cutoff 12 Hz, learning_gain 0.5: 0.01 diverges within 50 trials, 0.1 holds, at the
price of inverting less below a few Hz). NO-ILC's lifted inverse has no such edge.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from gantry_common.filters import zero_phase_lowpass
from gantry_common.spec import ConfigError, param, validate_fields
from gist_controller.laws import pid
from gist_controller.laws.base import Law, TrialSignals
from gist_controller.laws.loop_model import impulse_response

FILTERS = ('pd', 'inverse')
"""The learning filters: the PID's own PD gains, or the inverse of the loop's PS."""
GRID_FACTOR = 8
"""The inverse is designed on an FFT grid of this many times N points."""
SETTLED = 1e-6
"""The design loop's impulse response must fall below this share of its peak on the grid."""


@dataclass(frozen=True)
class PdIlcDesign(pid.PidDesign):
    """The ``pid_ilc`` gain block: that PID plus the PD-type ILC (see the module docstring)."""

    learning_gain: float = param('PD-ILC gains lp, ld as this fraction of the kp, kd', '',
                                 low=0.0, read_only=False)
    lead: int = param('PD-ILC lead delta', 'samples', low=0, read_only=False)
    q_cutoff: float = param("Cutoff of the PD-ILC's zero-phase Q-filter; 0 = Q is 1", 'Hz',
                            low=0.0, read_only=False)
    learning_filter: str = param(
        "PD-ILC learning filter: 'pd' = learning_gain (kp, kd) with the lead; 'inverse' = "
        'learning_gain times the regularised inverse of the design loop (PID, model, delay, '
        'current loop)', choices=FILTERS, read_only=False)
    model_delay: int = param('Inverse filter design model: delay of the command', 'samples',
                             low=0, high=1000, read_only=False)
    model_amplifier_bandwidth: float = param(
        "Inverse filter design model: bandwidth of the drive's current loop; 0 = ideal "
        'current source', 'Hz', low=0.0, high=1e7, read_only=False)
    inverse_regularization: float = param(
        'Inverse filter: |PS| is inverted where it is well above this share of its peak',
        '', low=0.0, low_open=True, high=1.0, read_only=False)
    inverse_tail: int = param(
        'Inverse filter: the last samples of the trial whose feedforward holds the sample '
        'before them (too little of their effect is measured to learn them)', 'samples',
        low=0, read_only=False)

    def __post_init__(self) -> None:
        """Validate every field."""
        validate_fields(self, 'pid_ilc')


def lead(signal: np.ndarray, delta: int) -> np.ndarray:
    """Return ``signal(k + delta)`` along axis 0, holding the last value at the end."""
    if delta == 0:
        return np.array(signal, dtype=float)
    return np.concatenate([signal[delta:], np.repeat(signal[-1:], delta, axis=0)])


def pd_ilc_update(feedforward: np.ndarray, error: np.ndarray, error_rate: np.ndarray,
                  lp: np.ndarray, ld: np.ndarray, delta: int, cutoff: float,
                  sample_time: float) -> np.ndarray:
    """
    Return ``f_{i+1} = Q[f_i - (lp e_i(k + delta) + ld e_i'(k + delta))]``.

    Arrays have shape (N, 3) (``lp``, ``ld`` broadcast per axis, A/m and A*s/m);
    ``e = y - r``; ``cutoff`` (Hz) of the zero-phase Q, or 0 for Q = 1.
    """
    raw = feedforward - (lp * lead(error, delta) + ld * lead(error_rate, delta))
    if cutoff == 0.0:
        return raw
    return zero_phase_lowpass(raw, cutoff, sample_time)


def inverse_response(markov: np.ndarray, regularization: float) -> np.ndarray:
    """
    Return L = PS* / (|PS|^2 + b) on the rfft grid of ``markov`` (PS's settled impulse response).

    ``sqrt(b) = regularization * max|PS|``; L in A/m, at the frequencies k / (len Ts).
    """
    response = np.fft.rfft(markov)
    floor = (regularization * np.max(np.abs(response))) ** 2
    return np.conj(response) / (np.abs(response) ** 2 + floor)


def inverse_taps(markov: np.ndarray, n_samples: int, regularization: float) -> np.ndarray:
    """
    Return the taps l(-(n-1)..n-1) (A/m) of the regularised inverse of ``markov`` (m/A).

    The lags that act within a trial of n samples, from the inverse FFT of
    :func:`inverse_response`; index n - 1 is lag 0.
    """
    taps = np.fft.irfft(inverse_response(markov, regularization), markov.shape[0])
    if n_samples == 1:
        return taps[:1]
    return np.concatenate([taps[-(n_samples - 1):], taps[:n_samples]])


def design_markov(design: PdIlcDesign, axis: int, n_samples: int,
                  sample_time: float) -> np.ndarray:
    """Return PS's impulse response on the design grid (GRID_FACTOR n samples), settled."""
    markov = impulse_response(design, axis, sample_time, GRID_FACTOR * n_samples,
                              design.model_delay, design.model_amplifier_bandwidth,
                              'pid_ilc')
    tail = np.max(np.abs(markov[-n_samples:]))
    if not tail <= SETTLED * np.max(np.abs(markov)):
        raise ConfigError(f'pid_ilc.model_delay = {design.model_delay}: the PID on the '
                          f'design model of axis {axis} has not settled within '
                          f'{GRID_FACTOR * n_samples} samples (the loop is unstable)')
    return markov


@functools.lru_cache(maxsize=4)
def inverse_filters(design: PdIlcDesign, n_samples: int,
                    sample_time: float) -> tuple[np.ndarray, ...]:
    """Return each axis's inverse taps (cached: one design per (gains, N, Ts))."""
    return tuple(inverse_taps(design_markov(design, axis, n_samples, sample_time), n_samples,
                              design.inverse_regularization) for axis in range(3))


def filtered_error(taps: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Return ``(l * e)(k)``, k = 0..N-1, the error taken as zero outside the trial."""
    n = error.shape[0]
    return np.convolve(error, taps)[n - 1:2 * n - 1]


def inverse_update(design: PdIlcDesign, signals: TrialSignals) -> np.ndarray:
    """Return ``f_{i+1} = Q[f_i - learning_gain (l * e_i)]`` per axis (module docstring)."""
    error = np.asarray(signals.error, dtype=float)
    taps = inverse_filters(design, error.shape[0], float(signals.sample_time))
    learned = np.column_stack([filtered_error(taps[a], error[:, a]) for a in range(3)])
    raw = signals.memory - design.learning_gain * learned
    # The end of the trial sees too little of its own effect to learn: hold the last sample.
    tail = min(design.inverse_tail, raw.shape[0] - 1)
    if tail:
        raw[raw.shape[0] - tail:] = raw[raw.shape[0] - tail - 1]
    if design.q_cutoff == 0.0:
        return raw
    return zero_phase_lowpass(raw, design.q_cutoff, signals.sample_time)


def update(design: PdIlcDesign, signals: TrialSignals) -> np.ndarray:
    """Return f_{i+1} from trial i's errors: the PD filter (scaled PID gains) or the inverse."""
    if design.learning_filter == 'inverse':
        return inverse_update(design, signals)
    gains = pid.design_pid_gains(design)
    lp = np.array([design.learning_gain * g.kp for g in gains])
    ld = np.array([design.learning_gain * g.kd for g in gains])
    return pd_ilc_update(signals.memory, signals.error, signals.error_rate, lp, ld,
                         design.lead, design.q_cutoff, signals.sample_time)


LAW = Law('pid_ilc', PdIlcDesign, update=update, kernel=pid.kernel)
