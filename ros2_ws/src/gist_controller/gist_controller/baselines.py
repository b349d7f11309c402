"""
Baseline controllers for the comparison with GIST-ILC, and the zero-phase Q-filter.

**PID** (feedforward-free), per axis, with ``e = y - r`` as in the GIST law::

    d(k)  = d(k-1) + a (e'(k) - d(k-1)),   a = Ts / (Ts + tau_d)   (filtered derivative)
    u_fb  = -(kp e + ki z + kd d),         z(k+1) = z(k) + Ts e(k)  (conditional integration)
    u     = sat(u_fb + f_i(k), u_max)       f_i: the ILC feedforward (0 for plain PID)

``e'`` is the measured velocity minus the reference velocity, the same signal the GIST
law uses (with an encoder quantum it is the backward difference of quantised positions);
``tau_d`` low-passes it. The integrator does not integrate while the command saturates in
the direction that would wind it up.

**Tuning** (:func:`pole_placement_pid`): on the nominal per-axis model ``Kf u = M y'' +
Gamma y'`` (flexure, friction, cogging and the cross-arm angle ignored) the loop with the
PID has the characteristic polynomial ``M s^3 + (Gamma + Kf kd) s^2 + Kf kp s + Kf ki``.
Placing a triple pole at ``-w`` gives::

    kp = 3 M w^2 / Kf,   ki = M w^3 / Kf,   kd = (3 M w - Gamma) / Kf

with ``M = M1, M2, me`` and ``Gamma = Gamma1, Gamma2, Gamma_e`` for X1, X2, Y. The
bandwidth ``w`` is the one tuning knob (see ``gantry_experiments.compare`` for the value used
and how it was chosen); ``tau_d = 1 / (10 w)`` keeps the derivative filter a decade above
the closed-loop poles.

**PD-type ILC** (:func:`pd_ilc_update`): with ``e = y - r`` the learning law
``u_{i+1} = Q(u_i + L e_i)`` of the ``r - y`` convention reads::

    f_{i+1}(k) = Q[ f_i(k) - (lp e_i(k + delta) + ld e_i'(k + delta)) ]

a one-sample lead ``delta`` (u(k) first shows in y(k + 1)) and ``Q`` the zero-phase
low-pass :func:`gantry_common.filters.zero_phase_lowpass` (scipy).

Every function is pure numpy / scipy / standard library; no ROS. The PID's per-sample
arithmetic is :func:`gist_controller.kernels.pid_step`, compiled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gantry_common.filters import butterworth2, zero_phase_lowpass  # noqa: F401
from gantry_common.spec import param, validate_fields
from gist_controller import kernels
from gist_controller.law import AxisOutput


@dataclass(frozen=True)
class PidGains:
    """Gains of one axis' PID: kp (A/m), ki (A/(m*s)), kd (A*s/m), tau_d (s)."""

    kp: float
    ki: float
    kd: float
    tau_d: float


def pole_placement_pid(mass: float, damping: float, k_f: float,
                       bandwidth: float) -> PidGains:
    """
    Return the PID gains that put a triple pole at ``-bandwidth`` (rad/s).

    On the nominal model ``Kf u = mass y'' + damping y'`` (see the module docstring).
    """
    w = bandwidth
    kd = (3.0 * mass * w - damping) / k_f
    if kd < 0.0:
        raise ValueError(f'bandwidth {w!r} rad/s is below what the damping gives; kd < 0')
    return PidGains(kp=3.0 * mass * w * w / k_f, ki=mass * w ** 3 / k_f, kd=kd,
                    tau_d=1.0 / (10.0 * w))


@dataclass(frozen=True)
class PidDesign:
    """
    The ``pid`` gain block: a pole-placement PID on a stated design model.

    The design model (per axis X1, X2, Y: mass M, damping Gamma, and the motor constant
    Kf) is what the PID is tuned on; the plant it runs against may differ from it (the
    comparison's mismatch scenarios). The default file states the nominal plant's model.
    """

    bandwidth: float = param('Closed-loop triple pole at -2 pi bandwidth', 'Hz', low=0.0,
                             low_open=True, read_only=False)
    derivative_filter: float = param(
        'Derivative filter tau_d = 1 / (derivative_filter * 2 pi bandwidth)', '', low=0.0,
        low_open=True, read_only=False)
    u_max: float = param('Current saturation |u| <= u_max', 'A', low=0.0, low_open=True,
                         read_only=False)
    lam: float = param('lambda of the reported s = lambda e + de/dt (not used by the law)',
                       '1/s', low=0.0, low_open=True, read_only=False)
    model_mass: tuple[float, ...] = param('Design model: moving mass of X1, X2, Y', 'kg',
                                          low=0.0, low_open=True, length=3, read_only=False)
    model_damping: tuple[float, ...] = param('Design model: viscous damping of X1, X2, Y',
                                             'N*s/m', low=0.0, length=3, read_only=False)
    model_k_f: float = param('Design model: motor force constant', 'N/A', low=0.0,
                             low_open=True, read_only=False)

    def __post_init__(self) -> None:
        """Validate every field."""
        validate_fields(self, 'pid')


@dataclass(frozen=True)
class PdIlcDesign(PidDesign):
    """The ``pid_ilc`` gain block: that PID plus the PD-type ILC (see the module docstring)."""

    learning_gain: float = param('PD-ILC gains lp, ld as this fraction of the kp, kd', '',
                                 low=0.0, read_only=False)
    lead: int = param('PD-ILC lead delta', 'samples', low=0, read_only=False)
    q_cutoff: float = param("Cutoff of the PD-ILC's zero-phase Q-filter; 0 = Q is 1", 'Hz',
                            low=0.0, read_only=False)

    def __post_init__(self) -> None:
        """Validate every field."""
        validate_fields(self, 'pid_ilc')


def design_pid_gains(design: PidDesign) -> list[PidGains]:
    """Return the PID gains of X1, X2 and Y from a design block (pole placement)."""
    w = 2.0 * math.pi * design.bandwidth
    out = []
    for mass, damping in zip(design.model_mass, design.model_damping):
        g = pole_placement_pid(mass, damping, design.model_k_f, w)
        out.append(PidGains(g.kp, g.ki, g.kd, 1.0 / (design.derivative_filter * w)))
    return out


def pid_kernel_params(gains: PidGains, sample_time: float, u_max: float,
                      lam: float) -> np.ndarray:
    """Return the PID parameter array of :mod:`gist_controller.kernels`."""
    row = np.zeros(kernels.LAW_LEN)
    row[kernels.PG_KP] = gains.kp
    row[kernels.PG_KI] = gains.ki
    row[kernels.PG_KD] = gains.kd
    row[kernels.PG_ALPHA] = sample_time / (sample_time + gains.tau_d)
    row[kernels.PG_TS] = sample_time
    row[kernels.PG_UMAX] = u_max
    row[kernels.PG_LAM] = lam
    return row


class PidAxisController:
    """
    A discrete PID for one carriage, with the same step interface as the GIST law.

    The :class:`AxisOutput` diagnostics mean: ``s = lam e + e'`` (the GIST sliding
    variable, only so that RMSSV is comparable), ``phi = rho = 0.0`` (not used),
    ``v`` = the integrator state ``z = sum Ts e`` (m*s), ``u_st`` = the PID feedback
    current ``u_fb``, ``u_ilc`` = the feedforward sample f_i(k) (the memory), ``u`` = the
    saturated command. Each step is one call of :func:`gist_controller.kernels.pid_step`.
    """

    kernel_law = kernels.LAW_PID
    """The law kind of the offline trial kernel."""

    def __init__(self, gains: PidGains, sample_time: float, u_max: float,
                 lam: float) -> None:
        """Hold the gains, Ts (s), the saturation (A) and lambda (1/s) for ``s``."""
        self.gains = gains
        self.sample_time = sample_time
        self.u_max = u_max
        self.lam = lam
        # The kernels' parameters (read only: fixed at construction) and state.
        self.kernel_params = pid_kernel_params(gains, sample_time, u_max, lam)
        self.alpha = float(self.kernel_params[kernels.PG_ALPHA])
        self._state = np.zeros(kernels.LAW_STATE_LEN)
        kernels.warm_up(kernels.LAW_PID, self.kernel_params)
        kernels.pid_reset(self._state)

    @property
    def z(self) -> float:
        """Return the integrator state z (m*s)."""
        return float(self._state[kernels.PS_Z])

    @property
    def d(self) -> float:
        """Return the filtered error rate (m/s)."""
        return float(self._state[kernels.PS_D])

    @property
    def k(self) -> int:
        """Return the number of samples stepped in this trial."""
        return int(self._state[kernels.PS_K])

    def reset(self) -> None:
        """Start a trial: integrator and derivative filter at zero."""
        kernels.pid_reset(self._state)

    def step(self, y: float, y_dot: float, r: float, r_dot: float,
             memory: float) -> AxisOutput:
        """Return the command for this sample (memory = the feedforward f_i(k), A)."""
        return AxisOutput(*kernels.pid_step(self.kernel_params, self._state, float(y),
                                            float(y_dot), float(r), float(r_dot),
                                            float(memory)))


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
