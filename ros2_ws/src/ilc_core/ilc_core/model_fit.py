"""
A learning design model fitted to a measured frequency response: delay, current loop, mode.

The model-based learning laws (NO-ILC, :mod:`gist_controller.laws.noilc`) learn on a
design model of each axis: the rigid mass and damping of the PID's own design model, and
the limits a real stage adds, which the nominal model leaves out: the command's delay (whole
samples), the drive's current loop (bandwidth f_c) and a structural mode (f, zeta, mu), as
:func:`gist_controller.laws.loop_model.axis_matrices` writes them. :func:`fit_axis` finds
those limits from a measured plant response P_jj (``gantry-identify``,
:meth:`ilc_core.identify.FrequencyResponse.axis_plant`): per structure (delay 0..
``max_delay``, with or without the current loop, with or without the mode) a nonlinear least
squares fit of log P (its log magnitude and its phase in rad, on the coherent lines from
``f_min``), from the best starts of a grid (the mode's frequency up to :data:`MODE_BAND` of
the highest line: a mode beyond the measured band is not identified, and the design treats
it as rigid). The mass stays the PID's (the fixed feedback is designed on it); a free real
gain absorbs a mass the model gets wrong, and a free damping the friction at rest, which
acts as one; both are reported, not used. Of the structures, the one with the fewest
parameters whose RMS residual is within :data:`TOLERANCE` of the best is kept. Pure numpy
and scipy.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from gist_controller.laws.loop_model import RIGID, Mode, axis_matrices
from gist_controller.laws.pid import PidDesign
from ilc_core.identify import FrequencyResponse

TOLERANCE = (2.0, 0.01)
"""A simpler structure is kept if its RMS residual is below 2 x the best's + 0.01: the
friction at rest biases the measured phase by a few hundredths of a radian (measured), which
a mode or a current loop would otherwise be fitted to."""
MODE_GRID = 24
"""Start frequencies of the mode's fit, log-spaced over its band."""
MODE_DAMPINGS = (0.02, 0.1)
MODE_FRACTIONS = (0.1, 0.3, 0.6)
"""The mode's starting damping ratios and mass fractions, with each start frequency."""
LOCAL_FITS = 1
"""Least-squares fits from the best starts of the grid, the best of them kept (each costs
as much as the whole grid's starts several times over)."""
MODE_BAND = 0.8
"""A mode is fitted up to this fraction of the highest line: at the band's edge its phase
cannot be told from a delay's."""


@dataclass(frozen=True)
class AxisFit:
    """The limits fitted to one axis's measured plant response, and how well they fit."""

    delay: int                  # samples
    amplifier_bandwidth: float  # Hz; 0 = no current loop in the model
    mode: Mode                  # (Hz, damping ratio, mass fraction); RIGID = none
    gain: float                 # measured / model at high frequency (a mass off by 1 / gain)
    damping: float              # N s/m: the fitted damping (friction at rest adds to it)
    residual: float             # RMS of log(P_model / P_measured) over the lines (1 = e)
    lines: int                  # lines fitted


def model_plant(mass: float, damping: float, k_f: float, sample_time: float,
                freqs_hz: np.ndarray, delay: int, amplifier_bandwidth: float = 0.0,
                mode: Mode = RIGID) -> np.ndarray:
    """Return the design axis's P (F,), m/A: u(k) to the position measured at sample k."""
    transition, drive, c_y, _ = axis_matrices(mass, damping, k_f, sample_time,
                                              amplifier_bandwidth, mode)
    z = np.exp(2j * math.pi * np.asarray(freqs_hz) * sample_time)
    pencil = z[:, None, None] * np.eye(transition.shape[0]) - transition  # (F, n, n)
    state = np.linalg.solve(pencil, np.broadcast_to(drive[:, None], pencil.shape[:2] + (1,)))
    return (state[:, :, 0] @ c_y) * z ** -delay


def _unpack(x: np.ndarray, loop: bool,
            flexible: bool) -> tuple[float, float, float, Mode]:
    """Return (gain, damping factor, f_c, mode) from the fit's parameters."""
    gain, damping, rest = math.exp(x[0]), math.exp(x[1]), list(x[2:])
    bandwidth = math.exp(rest.pop(0)) if loop else 0.0
    if not flexible:
        return gain, damping, bandwidth, RIGID
    log_f, log_zeta, logit_mu = rest
    return gain, damping, bandwidth, (math.exp(log_f), math.exp(log_zeta),
                                      1.0 / (1.0 + math.exp(-logit_mu)))


def fit_axis(freqs_hz: np.ndarray, plant: np.ndarray, coherence: np.ndarray, mass: float,
             damping: float, k_f: float, sample_time: float, f_min: float = 10.0,
             max_delay: int = 4, min_coherence: float = 0.99) -> AxisFit:
    """
    Return the delay, current loop and mode that best explain one axis's measured P.

    ``plant`` (F,) m/A at ``freqs_hz`` with its ``coherence``; only lines from ``f_min`` Hz
    with coherence above ``min_coherence`` are fitted. ValueError if fewer than 8 remain.
    """
    freqs_hz = np.asarray(freqs_hz, dtype=float)
    keep = (freqs_hz >= f_min) & (np.asarray(coherence) > min_coherence)
    if np.count_nonzero(keep) < 8:
        raise ValueError(f'{np.count_nonzero(keep)} coherent lines from {f_min} Hz: need 8')
    freqs, measured = freqs_hz[keep], np.asarray(plant)[keep]

    def residual(x: np.ndarray, delay: int, loop: bool, flexible: bool) -> np.ndarray:
        gain, factor, bandwidth, mode = _unpack(x, loop, flexible)
        ratio = gain * model_plant(mass, factor * damping, k_f, sample_time, freqs, delay, bandwidth,
                                   mode) / measured
        log = np.log(ratio)
        return np.concatenate([log.real, log.imag])

    top = MODE_BAND * freqs[-1]
    starts_f = np.geomspace(freqs[0], top, MODE_GRID)
    fits = []
    for delay, loop, flexible in itertools.product(range(max_delay + 1), (False, True),
                                                   (False, True)):
        base = [0.0, 0.0] + ([math.log(0.5 / sample_time)] if loop else [])
        starts = ([np.array(base + [math.log(f), math.log(zeta), math.log(mu / (1.0 - mu))])
                   for f in starts_f for zeta in MODE_DAMPINGS for mu in MODE_FRACTIONS]
                  if flexible else [np.array(base)])
        low = [-5.0, -3.0] + ([math.log(10.0)] if loop else [])
        high = [5.0, 6.0] + ([math.log(1e5)] if loop else [])
        if flexible:
            low += [math.log(0.5 * freqs[0]), math.log(1e-4), -6.0]
            high += [math.log(top), 0.0, 4.0]
        ranked = sorted(starts, key=lambda x: float(np.sum(residual(x, delay, loop, flexible)
                                                           ** 2)))
        found = min((least_squares(residual, np.clip(start, low, high), bounds=(low, high),
                                   args=(delay, loop, flexible))
                     for start in ranked[:LOCAL_FITS]), key=lambda result: result.cost)
        rms = float(np.sqrt(np.mean(found.fun ** 2)))
        fits.append((len(found.x), rms, delay, loop, flexible, found.x))
    best = min(f[1] for f in fits)
    size, rms, delay, loop, flexible, x = min(
        (f for f in fits if f[1] <= TOLERANCE[0] * best + TOLERANCE[1]),
        key=lambda f: (f[0], f[1]))
    gain, factor, bandwidth, mode = _unpack(x, loop, flexible)
    return AxisFit(delay, bandwidth, mode, gain, factor * damping, rms, int(freqs.size))


def design_limits(fits: list[AxisFit]) -> dict[str, object]:
    """
    Return the ``noilc`` model fields of the fitted axes (X1, X2, Y).

    The delay and current loop are one per design: the largest fitted delay, and the
    median of the fitted current loops if most axes have one (else 0); the modes are per axis.
    """
    loops = [f.amplifier_bandwidth for f in fits if f.amplifier_bandwidth > 0.0]
    return {
        'model_delay': max(f.delay for f in fits),
        'model_amplifier_bandwidth': float(np.median(loops)) if 2 * len(loops) > len(fits)
        else 0.0,
        'model_mode_frequency': tuple(f.mode[0] for f in fits),
        'model_mode_damping': tuple(f.mode[1] if f.mode[0] else 0.02 for f in fits),
        'model_mode_mass_fraction': tuple(f.mode[2] if f.mode[0] else 0.2 for f in fits),
    }


def fit_response(frf: FrequencyResponse, design: PidDesign,
                 min_coherence: float = 0.99) -> list[AxisFit]:
    """Return the fit of each axis (X1, X2, Y) of a measurement, on ``design``'s rigid model."""
    plant, coherence = frf.axis_plant(), frf.axis_coherence()
    return [fit_axis(frf.freqs_hz, plant[:, j], coherence[:, j], design.model_mass[j],
                     design.model_damping[j], design.model_k_f, frf.sample_time,
                     min_coherence=min_coherence) for j in range(3)]


def set_arguments(limits: dict[str, object], block: str = 'noilc') -> list[str]:
    """Return ``limits`` as ``--set`` arguments of ``block`` (gantry-experiment's syntax)."""
    def text(value: object) -> str:
        if isinstance(value, tuple):
            return '[' + ','.join(f'{v:.6g}' if v else '0.0' for v in value) + ']'
        return f'{value:.6g}' if isinstance(value, float) else str(value)
    return [f'--set {block}.{name}:={text(value)}' for name, value in limits.items()]
