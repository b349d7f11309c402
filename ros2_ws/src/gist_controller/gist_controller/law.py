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
u_ilc profile just applied. The law uses no plant model. Its arithmetic is written once, in
the compiled kernels of :mod:`gist_controller.kernels` (``GANTRY_JIT=0``: plain Python).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from gantry_common.interface import DIAGNOSTIC_FIELDS as INTERFACE_FIELDS
from gantry_common.spec import param, validate_fields
from gist_controller import kernels
from gist_controller.kernels import phi_of, rho_of, sgn  # noqa: F401 (the law's API)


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


def gist_kernel_params(gains: ControllerGains, sample_time: float) -> np.ndarray:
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

    A trial is :meth:`reset` followed by one :meth:`step` per sample k = 0..N-1; each
    step is one call of :func:`gist_controller.kernels.gist_step`.
    """

    kernel_law = kernels.LAW_GIST
    """The law kind of the offline trial kernel."""

    def __init__(self, gains: ControllerGains, sample_time: float) -> None:
        """Hold the gains and the sample period Ts (s)."""
        self._gains = gains
        self._sample_time = sample_time
        # The kernels' parameters (read only; rebuilt when the gains change) and state.
        self.kernel_params = gist_kernel_params(gains, sample_time)
        self._state = np.zeros(kernels.LAW_STATE_LEN)
        kernels.warm_up(kernels.LAW_GIST, self.kernel_params)
        kernels.gist_reset(self._state)

    @property
    def gains(self) -> ControllerGains:
        """Return the gains."""
        return self._gains

    @gains.setter
    def gains(self, gains: ControllerGains) -> None:
        """Replace the gains (the runtime does so between trials only)."""
        self._gains = gains
        self.kernel_params = gist_kernel_params(gains, self._sample_time)

    @property
    def sample_time(self) -> float:
        """Return Ts (s)."""
        return self._sample_time

    @sample_time.setter
    def sample_time(self, sample_time: float) -> None:
        """Replace Ts (s)."""
        self._sample_time = sample_time
        self.kernel_params = gist_kernel_params(self._gains, sample_time)

    @property
    def v(self) -> float:
        """Return the integral state v."""
        return float(self._state[kernels.GS_V])

    @v.setter
    def v(self, value: float) -> None:
        """Set the integral state v."""
        self._state[kernels.GS_V] = value

    @property
    def k(self) -> int:
        """Return the number of samples stepped in this trial."""
        return int(self._state[kernels.GS_K])

    def reset(self) -> None:
        """Start a trial: v = 0 and sample index 0."""
        kernels.gist_reset(self._state)

    def step(self, y: float, y_dot: float, r: float, r_dot: float,
             memory: float) -> AxisOutput:
        """
        Return the command for this sample and advance the law by one sample.

        ``y, y_dot`` are the measurement (m, m/s), ``r, r_dot`` the reference sample and
        ``memory`` the previous trial's u_ilc at this sample, m_i(k) (A).
        """
        return AxisOutput(*kernels.gist_step(self.kernel_params, self._state, float(y),
                                             float(y_dot), float(r), float(r_dot),
                                             float(memory)))
