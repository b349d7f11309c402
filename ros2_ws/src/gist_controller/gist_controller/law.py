"""
The generalized iterative super-twisting (GIST) law for one axis.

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
u_ilc profile just applied. The law uses no plant model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from gantry_common.interface import DIAGNOSTIC_FIELDS as INTERFACE_FIELDS
from gantry_common.spec import param, validate_fields


@dataclass(frozen=True)
class ControllerGains:
    """Gains of the GIST law; the defaults of the scenario are the paper's."""

    lam: float = param('Slope lambda of the sliding variable s = lambda e + de/dt', '1/s',
                       low=0.0, low_open=True, read_only=False)
    k1: float = param('Super-twisting gain k1 on phi', 'A*s^0.5/m^0.5', low=0.0,
                      low_open=True, read_only=False)
    k2: float = param('Super-twisting gain k2 on the integral state v', 'A', low=0.0,
                      low_open=True, read_only=False)
    kc: float = param('Linear-term gain kc (0 = classic super-twisting)', '1/(m/s)^0.5',
                      low=0.0, read_only=False)
    q: float = param('Learning gain q', '', low=0.0, read_only=False)
    beta: float = param('Learning gain beta', '', low=0.0, read_only=False)
    epsilon: float = param('Hold band: learning pauses while |s| <= epsilon', 'm/s', low=0.0,
                           read_only=False)
    u_max: float = param('Current saturation |u| <= u_max', 'A', low=0.0, low_open=True,
                         read_only=False)

    def __post_init__(self) -> None:
        """Validate every field."""
        validate_fields(self, 'controller')


def sgn(x: float) -> float:
    """Return the signum of x, 0 for x = 0."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def phi_of(s: float, kc: float) -> float:
    """Return phi(s) = |s|^(1/2) sgn(s) + kc s."""
    return math.sqrt(abs(s)) * sgn(s) + kc * s


def rho_of(s: float, kc: float) -> float:
    """Return rho(s) = 1/2 sgn(s) + 3/2 kc |s|^(1/2) sgn(s) + kc^2 s."""
    sign = sgn(s)
    return 0.5 * sign + 1.5 * kc * math.sqrt(abs(s)) * sign + kc * kc * s


class AxisOutput(NamedTuple):
    """The command of one sample and the law's internals that produced it."""

    s: float
    phi: float
    rho: float
    v: float
    u_st: float
    u_ilc: float
    u: float


DIAGNOSTIC_FIELDS = AxisOutput._fields
"""Names of the per-sample diagnostics, in message and file order."""
if DIAGNOSTIC_FIELDS != INTERFACE_FIELDS:
    raise ImportError('AxisOutput fields are out of step with gantry_common.interface')


class GistAxisController:
    """
    The law's state for one carriage: the integral v and the last u_ilc.

    A trial is :meth:`reset` followed by one :meth:`step` per sample k = 0..N-1.
    """

    def __init__(self, gains: ControllerGains, sample_time: float) -> None:
        """Hold the gains and the sample period Ts (s)."""
        self.gains = gains
        self.sample_time = sample_time
        self.v = 0.0
        self.k = 0
        self._last_u_ilc = 0.0

    def reset(self) -> None:
        """Start a trial: v = 0 and sample index 0."""
        self.v = 0.0
        self.k = 0
        self._last_u_ilc = 0.0

    def step(self, y: float, y_dot: float, r: float, r_dot: float,
             memory: float) -> AxisOutput:
        """
        Return the command for this sample and advance the law by one sample.

        ``y, y_dot`` are the measurement (m, m/s), ``r, r_dot`` the reference sample and
        ``memory`` the previous trial's u_ilc at this sample, m_i(k) (A).
        """
        g = self.gains
        s = g.lam * (y - r) + (y_dot - r_dot)
        phi = phi_of(s, g.kc)
        rho = rho_of(s, g.kc)
        v = self.v
        u_st = -g.k1 * phi + g.k2 * v
        if abs(s) > g.epsilon:
            u_ilc = memory - 2.0 * g.q * g.beta * rho
        else:
            u_ilc = memory if self.k == 0 else self._last_u_ilc
        u = min(max(u_st + u_ilc, -g.u_max), g.u_max)
        self.v = v - self.sample_time * rho
        self._last_u_ilc = u_ilc
        self.k += 1
        return AxisOutput(s, phi, rho, v, u_st, u_ilc, u)
