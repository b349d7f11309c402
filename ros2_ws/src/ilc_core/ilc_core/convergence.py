"""
The convergence condition of a learning design, over frequency, before any run.

With ``e = y - r`` and the feedforward f added to the command of the fixed feedback,
``e_i = e_0 + PS f_i`` (PS: the process sensitivity, feedforward current to measured
position). A learning update ``f_{i+1} = Q(f_i - L e_i)`` then gives
``f_{i+1} = Q (1 - L PS) f_i + ...``, and the memory converges where::

    |Q(e^{jw}) (1 - L(e^{jw}) PS(e^{jw}))| < 1

at every frequency (the standard frequency-domain condition: for a trial much longer than
the loop's impulse response; the edges of the trial are not in it). What each law's L and
Q are:

- **PD-ILC, learning_filter pd**: ``L PS = z^lead (lp PS + ld PS_v)`` with ``lp, ld =
  learning_gain (kp, kd)`` and PS_v the feedforward-to-measured-velocity response (e' is
  the measured velocity minus r'); Q the zero-phase Butterworth at ``q_cutoff``
  (``|H|^2``).
- **PD-ILC, learning_filter inverse**: ``L PS = learning_gain PS_d^* PS / (|PS_d|^2 + b)``,
  L built on the design model PS_d (:func:`gist_controller.laws.pid_ilc.inverse_response`;
  b from the peak of PS_d on the law's own FFT grid). Its truncation to the trial and the
  held tail are edge effects, not in the condition.
- **NO-ILC**: its frequency-domain form ``1 - (r + G_d^* G)/(|G_d|^2 + r + s)`` (G in um/A,
  the lead cancels in ``G_d^* G``), for the bands; its verdict is the lifted one
  (:mod:`ilc_core.convergence_lifted`: the spectral radius of the trial-to-trial operator
  with the design's model delay and current loop), which is exact for the finite trial.
  sync_weight is taken as 0 (each axis on its own).
- the ``learning`` block's memory filter multiplies Q; ``gain_decay`` only shrinks the
  learning step from trial to trial, the check takes the full step.
- **GIST-ILC is not covered**: its increment ``-2 q beta rho(s)`` has the term
  ``1/2 sgn(s)`` and a hold band, discontinuous at s = 0, so it has no linearisation about
  the converged (zero-error) trial and no L to put in the condition (:data:`NOT_COVERED`).

**On what PS.** ``source``: ``design`` (the law's design model: ``model_mass``,
``model_damping``, ``model_k_f``, ``model_delay``, ``model_amplifier_bandwidth`` with its
PID, :mod:`gist_controller.laws.loop_model`; what the design assumes), ``plant`` (the
scenario's plant linearised at rest with the same PID, :mod:`ilc_core.frf_model`: modes,
delay, current loop, encoder; what the run will meet), or a measured frequency response
of ``gantry-identify`` (its PS_jj, at the excited lines; PS_v taken as the backward
difference ``PS (1 - z^-1) / Ts``, the encoder drive's velocity). Axes are checked one at
a time (PS_jj; the X1-X2 coupling is not in it).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gantry_common.files import atomic_write_text
from gantry_common.filters import butterworth2
from gantry_common.spec import ConfigError
from gist_controller.laws import pid, pid_ilc
from gist_controller.laws.loop_model import RIGID, Mode, axis_matrices
from gist_controller.laws.noilc import MICROMETRE, NormOptimalDesign, model_mode
from ilc_core import frf_model
from ilc_core.convergence_lifted import lifted_check, plant_responses
from ilc_core.identify import load_frf
from ilc_core.results import CHECKS_FILE
from ilc_core.scenario import Scenario

SOURCES = ('design', 'plant', 'frf')
"""Where PS comes from: the design model, the scenario's plant linearised, a measured FRF."""
LEARNING_LAWS = ('pid_ilc', 'noilc')
"""The laws the check covers."""
NOT_COVERED = {'gist': 'GIST-ILC is not covered: its learning increment -2 q beta rho(s) '
               'holds 1/2 sgn(s) and a hold band, discontinuous at s = 0, so it has no '
               'linearisation about the converged trial (no L for the condition)'}
"""Learning laws the check does not cover, and why."""
GRID_POINTS = 2000
"""Frequencies of the default grid: (1..GRID_POINTS) / GRID_POINTS of the Nyquist frequency."""
AXES = ('X1', 'X2', 'Y')


@dataclass(frozen=True)
class Band:
    """A run of frequencies of one axis where the condition is >= 1."""

    axis: int
    low_hz: float
    high_hz: float
    peak: float

    def describe(self) -> str:
        """Return e.g. ``X1 45.2-61.0 Hz (peak 1.31)``."""
        span = (f'{self.low_hz:.4g} Hz' if self.low_hz == self.high_hz
                else f'{self.low_hz:.4g}-{self.high_hz:.4g} Hz')
        return f'{AXES[self.axis]} {span} (peak {self.peak:.3g})'


@dataclass(frozen=True)
class ConvergenceCheck:
    """The condition |Q (1 - L PS)| of one design on one PS, per frequency and axis."""

    law: str
    source: str                  # 'design', 'plant' or 'frf FILE'
    freqs_hz: np.ndarray         # (F,)
    magnitude: np.ndarray        # (F, 3): |Q (1 - L PS)| per axis
    lifted_radius: tuple[float, ...] | None = None   # NO-ILC: per axis, the verdict
    lifted_norm: tuple[float, ...] | None = None     # NO-ILC: induced 2-norm per axis
    note: str = ''

    @property
    def maximum(self) -> float:
        """Return the largest magnitude over frequency and axes."""
        return float(np.max(self.magnitude))

    @property
    def frequency_of_maximum(self) -> float:
        """Return the frequency (Hz) of :attr:`maximum`."""
        return float(self.freqs_hz[np.unravel_index(np.argmax(self.magnitude),
                                                    self.magnitude.shape)[0]])

    @property
    def bands(self) -> tuple[Band, ...]:
        """Return the bands where the magnitude is >= 1, per axis, in frequency order."""
        return bands_of(self.freqs_hz, self.magnitude)

    @property
    def converges(self) -> bool:
        """Return the verdict: the lifted radius < 1 for NO-ILC, else no band >= 1."""
        if self.lifted_radius is not None:
            return max(self.lifted_radius) < 1.0
        return not self.bands

    def summary(self) -> str:
        """Return one line: the verdict, the maximum and the bands."""
        where = 'the design model' if self.source == 'design' else (
            "the scenario's plant (linearised)" if self.source == 'plant' else self.source)
        text = (f'{self.law}: |Q (1 - L PS)| on {where}: max {self.maximum:.3g} at '
                f'{self.frequency_of_maximum:.4g} Hz')
        if self.lifted_radius is not None:
            text += f'; lifted spectral radius {max(self.lifted_radius):.6g}'
        bands = self.bands
        if bands:
            text += '; >= 1 in ' + ', '.join(b.describe() for b in bands[:6])
            text += f' and {len(bands) - 6} more' if len(bands) > 6 else ''
        return text + ('; converges' if self.converges else '; does NOT converge')


def bands_of(freqs_hz: np.ndarray, magnitude: np.ndarray) -> tuple[Band, ...]:
    """Return the contiguous runs of ``magnitude`` (F, axes) >= 1, per axis."""
    out = []
    for axis in range(magnitude.shape[1]):
        above = magnitude[:, axis] >= 1.0
        edges = np.flatnonzero(np.diff(np.concatenate([[0], above.astype(int), [0]])))
        for start, stop in zip(edges[::2], edges[1::2]):
            out.append(Band(axis, float(freqs_hz[start]), float(freqs_hz[stop - 1]),
                            float(np.max(magnitude[start:stop, axis]))))
    return tuple(sorted(out, key=lambda b: (b.low_hz, b.axis)))


def default_grid(sample_time: float, points: int = GRID_POINTS) -> np.ndarray:
    """Return (1..points) / points of the Nyquist frequency (Hz); DC is left out (PS = 0)."""
    return np.arange(1, points + 1) * (0.5 / sample_time / points)


def zero_phase_gain(freqs_hz: np.ndarray, cutoff: float, sample_time: float) -> np.ndarray:
    """Return |H|^2 of :func:`gantry_common.filters.zero_phase_lowpass` (1 for cutoff 0)."""
    if cutoff == 0.0:
        return np.ones(len(freqs_hz))
    (b0, b1, b2), (a1, a2) = butterworth2(cutoff, sample_time)
    z_inv = np.exp(-2j * math.pi * np.asarray(freqs_hz) * sample_time)
    h = (b0 + b1 * z_inv + b2 * z_inv ** 2) / (1.0 + a1 * z_inv + a2 * z_inv ** 2)
    return np.abs(h) ** 2


def condition(q: np.ndarray, learned: np.ndarray) -> np.ndarray:
    """Return ``|Q (1 - L PS)|`` from Q (F,) or (F, m) and ``L PS`` (F, m)."""
    q = np.asarray(q)
    return np.abs((q[:, None] if q.ndim == 1 else q) * (1.0 - learned))


def design_loop(design: pid.PidDesign, axis: int, sample_time: float, freqs_hz: np.ndarray,
                delay: int, amplifier_bandwidth: float,
                mode: Mode = RIGID) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (PS, PS_v) (F,) of the design loop: m/A and m/(A s), z-domain, analytic.

    The same loop :func:`gist_controller.laws.loop_model.impulse_response` steps: the
    discretised design axis (with its ``mode``), the command ``delay`` samples late, closed by
    the PID kernel.
    """
    transition, drive, out_y, out_v = axis_matrices(
        design.model_mass[axis], design.model_damping[axis], design.model_k_f, sample_time,
        amplifier_bandwidth, mode)
    eye = np.eye(transition.shape[0])
    z = np.exp(2j * math.pi * np.asarray(freqs_hz) * sample_time)
    state = np.stack([np.linalg.solve(zk * eye - transition, drive) * zk ** -delay
                      for zk in z])
    p_y, p_v = state @ out_y, state @ out_v
    _, row = pid.kernel(design, axis, sample_time)
    c_y, c_v = frf_model.pid_response([row], sample_time, freqs_hz)
    loop = 1.0 + c_y[:, 0] * p_y + c_v[:, 0] * p_v
    return p_y / loop, p_v / loop


def design_responses(scenario: Scenario, freqs_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (PS, PS_v) (F, 3) of the law's design model (its delay and current loop)."""
    gains, ts = scenario.law_gains, scenario.timing.sample_time
    modes = [model_mode(gains, a) if isinstance(gains, NormOptimalDesign) else RIGID
             for a in range(3)]
    pairs = [design_loop(gains, a, ts, freqs_hz, gains.model_delay,
                         gains.model_amplifier_bandwidth, modes[a]) for a in range(3)]
    return np.stack([p[0] for p in pairs], axis=1), np.stack([p[1] for p in pairs], axis=1)


def measured_responses(path: Path, sample_time: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (freqs, PS_jj, PS_v) of a gantry-identify file (PS_v: backward difference)."""
    frf = load_frf(Path(path))
    if not math.isclose(frf.sample_time, sample_time, rel_tol=1e-9):
        raise ConfigError(f'{path}: measured with Ts = {frf.sample_time} s, the scenario '
                          f'runs Ts = {sample_time} s')
    ps = frf.axis_ps()
    z_inv = np.exp(-2j * math.pi * frf.freqs_hz * sample_time)
    return frf.freqs_hz.copy(), ps, ps * ((1.0 - z_inv) / sample_time)[:, None]


def learned_pid_ilc(scenario: Scenario, freqs_hz: np.ndarray, ps: np.ndarray,
                    ps_v: np.ndarray) -> np.ndarray:
    """Return PD-ILC's ``L PS`` (F, 3) on the given PS (module docstring)."""
    design, ts = scenario.law_gains, scenario.timing.sample_time
    if design.learning_filter == 'pd':
        gains = pid.design_pid_gains(design)
        lead = np.exp(2j * math.pi * freqs_hz * ts * design.lead)
        return np.stack([lead * design.learning_gain * (g.kp * ps[:, a] + g.kd * ps_v[:, a])
                         for a, g in enumerate(gains)], axis=1)
    model, _ = design_responses(scenario, freqs_hz)
    n = scenario.timing.samples_per_trial
    columns = []
    for a in range(3):
        peak = np.max(np.abs(np.fft.rfft(pid_ilc.design_markov(design, a, n, ts))))
        floor = (design.inverse_regularization * peak) ** 2
        inverse = np.conj(model[:, a]) / (np.abs(model[:, a]) ** 2 + floor)
        columns.append(design.learning_gain * inverse * ps[:, a])
    return np.stack(columns, axis=1)


def learned_noilc(scenario: Scenario, freqs_hz: np.ndarray, ps: np.ndarray) -> np.ndarray:
    """Return NO-ILC's ``(r + G_d^* G)/(|G_d|^2 + r + s)`` (F, 3), G in um/A."""
    design = scenario.law_gains
    model = design_responses(scenario, freqs_hz)[0] / MICROMETRE
    truth = ps / MICROMETRE
    r, s = design.input_weight, design.change_weight
    return (r + np.conj(model) * truth) / (np.abs(model) ** 2 + r + s)


def check(scenario: Scenario, source: str = 'design', frf_path: Path | None = None,
          freqs_hz: np.ndarray | None = None, lifted: bool = True) -> ConvergenceCheck | None:
    """
    Return the condition of the scenario's learning design on ``source``'s PS.

    None for a law that does not learn; ConfigError for one :data:`NOT_COVERED`, an
    unknown source, or ``frf`` without ``frf_path``. ``lifted`` (NO-ILC, source design or
    plant): also the lifted verdict, a few seconds at N = 1500.
    """
    law = scenario.law
    if law in NOT_COVERED:
        raise ConfigError(NOT_COVERED[law])
    if law not in LEARNING_LAWS:
        return None
    if source not in SOURCES:
        raise ConfigError(f'convergence source {source!r}: expected one of {", ".join(SOURCES)}')
    ts = scenario.timing.sample_time
    if source == 'frf':
        if frf_path is None:
            raise ConfigError('convergence source frf: needs the file of gantry-identify')
        freqs_hz, ps, ps_v = measured_responses(frf_path, ts)
        label = f'the measured FRF {frf_path}'
    else:
        freqs_hz = default_grid(ts) if freqs_hz is None else np.asarray(freqs_hz, float)
        ps, ps_v = (design_responses if source == 'design' else plant_responses)(scenario,
                                                                                  freqs_hz)
        label = source
    q = zero_phase_gain(freqs_hz, scenario.learning.memory_filter_cutoff, ts)
    radius = norm = None
    note = ''
    if law == 'pid_ilc':
        q = q * zero_phase_gain(freqs_hz, scenario.law_gains.q_cutoff, ts)
        learned = learned_pid_ilc(scenario, freqs_hz, ps, ps_v)
    else:
        gains = scenario.law_gains
        q = q * zero_phase_gain(freqs_hz, gains.q_cutoff, ts) ** gains.q_passes
        learned = learned_noilc(scenario, freqs_hz, ps)
        if lifted and source != 'frf':
            radius, norm = lifted_check(scenario, source)
        elif source == 'frf':
            note = 'lifted verdict not available on a measured FRF (frequency form only)'
    return ConvergenceCheck(law, label, freqs_hz, condition(q, learned), radius, norm, note)


def checks(scenario: Scenario, sources: tuple[str, ...] = ('design', 'plant'),
           lifted: bool = True) -> list[ConvergenceCheck]:
    """Return the checks of the scenario's design on each of ``sources`` ([]: no learning)."""
    if scenario.law not in LEARNING_LAWS:
        return []
    found = [check(scenario, source, lifted=lifted and source == 'plant') for source in sources]
    return [c for c in found if c is not None]


def violations(scenario: Scenario, sources: tuple[str, ...] = ('design', 'plant'),
               lifted: bool = True) -> list[ConvergenceCheck]:
    """Return the checks of the scenario's design that fail, on each of ``sources``."""
    return [c for c in checks(scenario, sources, lifted) if not c.converges]


def check_record(found: ConvergenceCheck) -> dict[str, Any]:
    """Return one check as the JSON record ``gantry-report`` plots (magnitude per axis)."""
    return {'law': found.law, 'source': found.source, 'converges': found.converges,
            'maximum': found.maximum, 'frequency_of_maximum': found.frequency_of_maximum,
            'lifted_radius': found.lifted_radius, 'summary': found.summary(),
            'freqs_hz': found.freqs_hz.tolist(), 'magnitude': found.magnitude.tolist()}


def write_checks(root: Path, found: list[ConvergenceCheck]) -> None:
    """Write the checks of a run into its results folder (:data:`CHECKS_FILE`)."""
    atomic_write_text(Path(root) / CHECKS_FILE,
                      json.dumps([check_record(c) for c in found], indent=1) + '\n')


def warning_line(failed: ConvergenceCheck) -> str:
    """Return the warning of a failed check: where, the bands in Hz, what it means."""
    return (f'the learning design violates its convergence condition: {failed.summary()}; '
            'its memory grows in those bands from trial to trial (docs/tuning.md, '
            '"Convergence before any run")')
