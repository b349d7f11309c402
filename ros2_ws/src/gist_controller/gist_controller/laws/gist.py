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
    """Return m_{i+1}: the paper's, the u_ilc profile trial i applied."""
    return signals.u_ilc.copy()


LAW = Law('gist', GistGains, update=update, block='controller', kernel=kernel)
