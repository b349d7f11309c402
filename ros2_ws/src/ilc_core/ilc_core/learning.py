"""
Options that shape the stored memory between trials (beyond the paper; all off by default).

The paper's update is ``m_{i+1} = u_ilc_i`` (the u_ilc profile trial i applied; another
law proposes its own m_{i+1}, written u_ilc_i below). With the options of the ``learning``
section, after trial i (counting from ``start_trial``)::

    delta_i  = u_ilc_i - m_i                               (what trial i learned)
    g_i      = gain_decay ** (i - start_trial + 1)         (iteration-varying gain)
    m_{i+1}  = Q[ m_i + g_i delta_i ]                      (Q: zero-phase low-pass)

``Q`` is :func:`gantry_common.filters.zero_phase_lowpass` with cutoff
``memory_filter_cutoff`` (Hz; 0 = Q is the identity), ``gain_decay = 1`` keeps the
paper's full step. Before ``start_trial`` (and whenever both options are off) the update
is exactly the paper's, with the same floats. The offline runner and the manager node
both call :func:`next_memory`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gantry_common.spec import param, validate_fields
from gantry_common.timing import Timing
from gantry_common.filters import zero_phase_lowpass
from gist_controller.laws import Law, TrialSignals
from ilc_core.memory import LearningMemory
from ilc_core.trial import TrialRecord


@dataclass(frozen=True)
class LearningOptions:
    """How the manager turns a finished trial into the next memory; defaults = the paper."""

    memory_filter_cutoff: float = param(
        'Cutoff of the zero-phase Q-filter on the stored memory; 0 = off (the paper)', 'Hz',
        low=0.0)
    gain_decay: float = param(
        'Iteration-varying learning gain g_i = gain_decay^(i - start_trial + 1); 1 = off',
        '', low=0.0, low_open=True, high=1.0)
    start_trial: int = param(
        'First trial whose memory update the options shape (earlier: the paper)', '',
        low=1)

    def __post_init__(self) -> None:
        """Validate every field."""
        validate_fields(self, 'learning')

    @property
    def active(self) -> bool:
        """Return True when any option changes the paper's update."""
        return self.memory_filter_cutoff != 0.0 or self.gain_decay != 1.0


PAPER_LEARNING = LearningOptions(memory_filter_cutoff=0.0, gain_decay=1.0, start_trial=1)
"""The paper's update: every option off (the default of the scenario file)."""


def shape_memory(applied: np.ndarray, previous: np.ndarray, trial: int,
                 options: LearningOptions, sample_time: float) -> np.ndarray:
    """
    Return the next memory profile (N, 3) from trial ``trial``'s u_ilc and its memory.

    ``applied`` is the u_ilc profile of trial ``trial``, ``previous`` its memory m_i.
    Returns ``applied`` itself when the options do not act on this trial.
    """
    if not options.active or trial < options.start_trial:
        return applied
    out = applied
    if options.gain_decay != 1.0:
        gain = options.gain_decay ** (trial - options.start_trial + 1)
        out = previous + gain * (applied - previous)
    if options.memory_filter_cutoff != 0.0:
        out = zero_phase_lowpass(out, options.memory_filter_cutoff, sample_time)
    return out


def trial_signals(record: TrialRecord, memory: LearningMemory,
                  sample_time: float) -> TrialSignals:
    """Return what a law's memory update sees of trial ``record.trial`` run with m_i."""
    return TrialSignals(trial=record.trial,
                        error=record.position - record.reference[:, None],
                        error_rate=record.velocity - record.reference_rate[:, None],
                        u_ilc=record.diagnostic('u_ilc'), memory=memory.profile,
                        sample_time=sample_time, reference_rate=record.reference_rate)


def next_memory(record: TrialRecord, memory: LearningMemory, options: LearningOptions,
                timing: Timing, fingerprint: str, law: Law, gains: Any) -> LearningMemory:
    """
    Return m_{i+1} after ``record`` (trial i, run with ``memory`` = m_i) under ``law``.

    The law proposes m_{i+1} (for GIST: the u_ilc profile applied, the same floats as
    ``record.next_memory``); the options, when active, shape that proposal.
    """
    proposed = law.next_profile(gains, trial_signals(record, memory, timing.sample_time))
    nxt = LearningMemory(record.trial + 1, proposed, fingerprint)
    if not options.active or record.trial < options.start_trial:
        return nxt
    profile = shape_memory(nxt.profile, memory.profile, record.trial, options,
                           timing.sample_time)
    return LearningMemory(nxt.trial, profile, fingerprint)
