"""
The identification trials: each axis excited in turn in closed loop, at rest, learning off.

The multisine reaches the command through the path the learning uses: it is the trial's
memory m_i, which every law adds to its command (the PID: ``u = sat(u_fb + m_i)``), so the
excitation d is the feedforward and ``u`` the total command. One trial per axis of
``(settle + periods) P`` samples, with the reference held at rest (``reference.distance``
= 0: the loop is then time-invariant and the response periodic; the effect of friction at
rest is in docs/tools.md). The memory is never updated: each trial runs from its own m_i.
Trial numbers 1, 2, 3 (X1, X2, Y) seed the non-repeating force and encoder noise.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from gantry_common.interface import AXES
from gist_controller import kernels
from gist_controller.memory import LearningMemory
from ilc_core.frf_model import deviation, scenario_response
from ilc_core.identify import (FrequencyResponse, Multisine, closed_loop_frf,
                               design_multisine, excitation_profile)
from ilc_core.offline import OfflineLoop
from ilc_core.scenario import Scenario


@dataclass(frozen=True)
class IdentifyOptions:
    """The excitation: multisine period, periods kept and dropped, band, level, phases."""

    period: float = 1.0       # s: the line spacing is 1 / period
    periods: int = 6          # periods averaged
    settle: int = 1           # periods dropped first (the loop's transient)
    f_min: float = 2.0        # Hz
    f_max: float = 200.0      # Hz
    rms: float = 0.5          # A, per excited axis
    grid: str = 'odd'         # 'odd' or 'full' harmonic grid
    phase: str = 'schroeder'  # 'schroeder' or 'random'
    seed: int = 0             # of the random phases

    def problem(self) -> str:
        """Return what is wrong with these options, or ''."""
        if self.periods < 2:
            return f'periods = {self.periods}: need at least 2 (the coherence compares them)'
        if self.settle < 0:
            return f'settle = {self.settle}: must be >= 0'
        if not 0.0 < self.f_min <= self.f_max:
            return f'band [{self.f_min}, {self.f_max}] Hz: need 0 < f_min <= f_max'
        if not self.rms > 0.0:
            return f'rms = {self.rms} A: must be > 0'
        if not self.period > 0.0:
            return f'period = {self.period} s: must be > 0'
        return ''


def injection_warning(scenario: Scenario) -> str:
    """
    Return why the memory path would not add the multisine to the command, or ''.

    The PID kernel adds m_i to its command; the GIST kernel does outside its hold band
    only: while |s| <= epsilon it holds the previous u_ilc (paper eq. 21), and at rest
    |s| stays small, so with epsilon > 0 the excitation hardly reaches the command.
    """
    law, gains = scenario.law_definition, scenario.law_gains
    if law.kernel is None:
        return (f'law {scenario.law!r} is stepped sample by sample: the estimate assumes '
                'it adds its memory m_i to its command')
    kind, row = law.kernel(gains, 0, scenario.timing.sample_time)
    if kind == kernels.LAW_GIST and row[kernels.GG_EPS] > 0.0:
        return (f'law {scenario.law!r} holds its feedforward while |s| <= epsilon = '
                f'{row[kernels.GG_EPS]:g} m/s (eq. 21), so the multisine does not reach the '
                f'command sample by sample; set {law.block}.epsilon:=0.0 to identify it')
    return ''


def multisine_of(scenario: Scenario, options: IdentifyOptions) -> Multisine:
    """Return the multisine of ``options`` at the scenario's sample time."""
    return design_multisine(scenario.timing.sample_time, options.period, options.f_min,
                            options.f_max, options.rms, options.grid, options.phase,
                            options.seed)


def identification_scenario(scenario: Scenario, multisine: Multisine,
                            options: IdentifyOptions) -> Scenario:
    """Return ``scenario`` held at rest, its trials as long as the excitation."""
    samples = (options.settle + options.periods) * multisine.period
    return dataclasses.replace(
        scenario, timing=dataclasses.replace(scenario.timing, samples_per_trial=samples),
        reference=dataclasses.replace(scenario.reference, distance=0.0))


def run_identification(scenario: Scenario, options: IdentifyOptions
                       ) -> tuple[FrequencyResponse, Multisine]:
    """
    Run one excited trial per axis offline; return the responses and the multisine.

    A trip of the plant raises :class:`ilc_core.offline.TrialAborted` (lower ``rms``).
    """
    multisine = multisine_of(scenario, options)
    held = identification_scenario(scenario, multisine, options)
    loop = OfflineLoop(held)
    runs = []
    for axis in range(len(AXES)):
        profile = excitation_profile(multisine, options.settle, options.periods, axis)
        memory = LearningMemory(axis + 1, profile, held.learning_fingerprint())
        record = loop.run_trial(memory)
        runs.append((profile[:, axis], record.position, record.diagnostic('u')))
    return closed_loop_frf(multisine, options.settle, runs), multisine


def coherent_band(frf: FrequencyResponse, threshold: float = 0.99) -> list[tuple[float, float]]:
    """Return per axis the (lowest, highest) line whose coherence passes ``threshold``."""
    out = []
    coherence = frf.axis_coherence()
    for j in range(len(AXES)):
        good = frf.freqs_hz[coherence[:, j] > threshold]
        out.append((float(good.min()), float(good.max())) if good.size else (np.nan, np.nan))
    return out


def model_deviations(frf: FrequencyResponse, scenario: Scenario,
                     threshold: float = 0.99) -> list[tuple[float, float, float, float]]:
    """
    Return per axis the largest deviation from the analytic loop on the coherent lines.

    ``(PS dB, PS deg, P dB, P deg)`` against :func:`ilc_core.frf_model.scenario_response`
    (the plant linearised at rest, the PID kernel); ValueError if the law is not a PID.
    """
    ps, _, plant = scenario_response(scenario, frf.freqs_hz)
    measured_ps, measured_p = frf.axis_ps(), frf.axis_plant()
    coherence = frf.axis_coherence()
    out = []
    for j in range(len(AXES)):
        good = coherence[:, j] > threshold
        out.append(deviation(measured_ps[good, j], ps[good, j, j])
                   + deviation(measured_p[good, j], plant[good, j, j]))
    return out
