"""
The generalized iterative super-twisting (GIST) law for one axis: the paper's, the default.

Per sample k, with ``e = y - r`` (the paper's simulation section defines errors as
``y - r``; only that sign gives negative feedback with ``u = u_st + u_ilc``)::

    s     = lam e + e'
    phi   = |s|^(1/2) sgn(s) + kc s
    rho   = 1/2 sgn(s) + 3/2 kc |s|^(1/2) sgn(s) + kc^2 s        (= phi' phi)
    u_st  = -k1 phi + k2 v,       v(k+1) = v(k) - Ts rho(k),  v(0) = 0
    u_ilc = m_i(k) - 2 q beta rho          if |s| > eps
          = u_ilc(k-1)  (m_i(0) at k = 0) otherwise             (paper eq. 21)
    u     = sat(u_st + u_ilc, u_max)

``m_i`` is the memory of the previous trial; after the trial the memory becomes the
u_ilc profile just applied. The law uses no plant model. Its arithmetic is written once, in
the compiled kernel :func:`gist_controller.kernels.gist_step` (``GANTRY_JIT=0``: plain
Python). Its gain block is ``controller.*`` of the scenario, beside ``controller.law``.

**Beyond the paper: a lead on the learning term** (``learning_lead`` delta > 0; 0, the
default, is the paper's update bit for bit). With a command delay the increment a trial
learns at sample k, ``u_ilc,i(k) - m_i(k)`` (the -2 q beta rho term), answers an error that
the current of delta samples earlier caused, so the stored memory takes it delta samples
ahead::

    m_{i+1}(k) = m_i(k) + (u_ilc,i - m_i)(k + delta)     (the last value held at the end)

Its robustness filter is the ``learning`` block's zero-phase Q (``memory_filter_cutoff``),
which shapes every law's memory. This variant is not the paper's law: a result with it is
reported next to the paper's (``learning_lead`` 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from gantry_common.spec import param
from gist_controller import kernels
from gist_controller.laws.base import Law, SlidingGains, TrialSignals, kc_field, u_max_field


@dataclass(frozen=True)
class GistGains(SlidingGains):
    """Gains of the GIST law: lam, k1, k2, then these, in the order summary.json holds them."""

    BLOCK: ClassVar[str] = 'controller'
    kc: float = kc_field()
    q: float = param('Learning gain q (u_ilc steps by 2 q beta rho, rho without unit)', '',
                     low=0.0, read_only=False)
    beta: float = param('Learning gain beta (the product q beta is a current)', 'A', low=0.0,
                        read_only=False)
    epsilon: float = param('Hold band: learning pauses while |s| <= epsilon', 'm/s', low=0.0,
                           read_only=False)
    u_max: float = u_max_field()
    learning_lead: int = param(
        'Beyond the paper: lead of the learned increment m_{i+1}(k) = m_i(k) + (u_ilc - m_i)'
        '(k + lead); 0 = the paper\'s m_{i+1} = u_ilc', 'samples', low=0, high=1000,
        read_only=False)


def kernel_params(gains: GistGains, sample_time: float) -> np.ndarray:
    """Return the GIST parameter array of :mod:`gist_controller.kernels` (Ts in s)."""
    row = np.zeros(kernels.LAW_LEN)
    row[kernels.GG_LAM] = gains.lam
    row[kernels.GG_K1] = gains.k1
    row[kernels.GG_K2] = gains.k2
    row[kernels.GG_KC] = gains.kc
    row[kernels.GG_Q] = gains.q
    row[kernels.GG_BETA] = gains.beta
    row[kernels.GG_EPS] = gains.epsilon
    row[kernels.GG_UMAX] = gains.u_max
    row[kernels.GG_TS] = sample_time
    return row


def kernel(gains: GistGains, axis: int, sample_time: float) -> tuple[int, np.ndarray]:
    """Return the compiled GIST kernel and its parameters (the same on every axis)."""
    return kernels.LAW_GIST, kernel_params(gains, sample_time)


def update(gains: GistGains, signals: TrialSignals) -> np.ndarray:
    """Return m_{i+1}: the paper's, the u_ilc profile trial i applied (or led, see above)."""
    delta = gains.learning_lead
    if delta == 0:
        return signals.u_ilc.copy()
    increment = signals.u_ilc - signals.memory
    held = np.repeat(increment[-1:], min(delta, increment.shape[0]), axis=0)
    return signals.memory + np.concatenate([increment[delta:], held])[:increment.shape[0]]


LAW = Law('gist', GistGains, update=update, block='controller', kernel=kernel)
