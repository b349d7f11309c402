"""
The design model of the model-based learning laws: the PID's loop on a stated nominal axis.

Per axis ``m x'' + gamma x' = Kf i`` with the block's ``model_mass``, ``model_damping``,
``model_k_f``; the current ``i`` follows the command ``u`` through the drive's current loop
``i' = 2 pi f_c (u - i)`` (``model_amplifier_bandwidth`` f_c; 0 = an ideal current source,
i = u), and the command acts ``model_delay`` samples late, as the plant's
``amplifier_bandwidth`` and ``command_delay`` do (:mod:`gantry_sim.plant`). A structural
mode (frequency, damping ratio, mass fraction mu) splits the mass as the plant's does: the
motor side (1 - mu) m takes the force, the mode's coordinate q adds to the measured position
and velocity (:mod:`ilc_core.frf_model` writes the same equations for the whole stage). The axis is
discretised exactly with a zero-order hold on u and closed by the PID exactly as the
compiled kernel computes it: :func:`impulse_response` steps that kernel with r = 0 and a
1 A impulse in the memory. Its output, the Markov parameters of the process sensitivity
PS = P / (1 + C P) from the feedforward current to the measured position, is what NO-ILC
lifts (:mod:`gist_controller.laws.noilc`) and what PD-ILC's inverse learning filter
inverts (:mod:`gist_controller.laws.pid_ilc`). Pure numpy and scipy.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from gantry_common.spec import ConfigError
from gist_controller import kernels
from gist_controller.laws import pid


Mode = tuple[float, float, float]
"""A structural mode of the design model: (frequency Hz, damping ratio, mass fraction)."""
RIGID: Mode = (0.0, 0.0, 0.0)
"""No mode: the axis is one rigid mass."""


def axis_matrices(mass: float, damping: float, k_f: float, sample_time: float,
                  amplifier_bandwidth: float = 0.0, mode: Mode = RIGID
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """
    Return (Ad, Bd, c_y, c_v) of one axis under a zero-order hold on the command u.

    State (x, x') of ``m x'' + gamma x' = Kf u``; with a ``mode`` (f, zeta, mu), f > 0, the
    motor side ``(1 - mu) m a = Kf i - gamma x'`` and the mode's (q, q') follow x'::

        x'' = a + mu s,   q'' = -s - a,   s = w^2 q + 2 zeta w q',   w = 2 pi f

    and then, with ``amplifier_bandwidth`` f_c > 0, the current ``i' = 2 pi f_c (u - i)``
    (else i = u). c_y and c_v give the measured position and velocity, x + q and x' + q'.
    """
    frequency, zeta, fraction = mode
    flexible = frequency != 0.0
    rigid = 4 if flexible else 2
    size = rigid + (amplifier_bandwidth != 0.0)
    motor = (1.0 - fraction) * mass if flexible else mass
    augmented = np.zeros((size + 1, size + 1))
    accel = np.zeros(size + 1)  # a, the motor side's acceleration, on (state, u)
    accel[1] = -damping / motor
    accel[rigid] = k_f / motor  # the current's column, or u's without a current loop
    augmented[0, 1] = 1.0
    augmented[1] = accel
    if flexible:
        w = 2.0 * math.pi * frequency
        link = np.zeros(size + 1)  # s on the state
        link[2], link[3] = w * w, 2.0 * zeta * w
        augmented[1] += fraction * link
        augmented[2, 3] = 1.0
        augmented[3] = -link - accel
    if size > rigid:
        wc = 2.0 * math.pi * amplifier_bandwidth
        augmented[rigid, rigid] = -wc
        augmented[rigid, size] = wc
    transition = expm(augmented * sample_time)
    c_y, c_v = np.zeros(size), np.zeros(size)
    c_y[0], c_v[1] = 1.0, 1.0
    if flexible:
        c_y[2], c_v[3] = 1.0, 1.0
    return transition[:size, :size], transition[:size, size], c_y, c_v


def impulse_response(design: pid.PidDesign, axis: int, sample_time: float, n_samples: int,
                     delay: int = 0, amplifier_bandwidth: float = 0.0,
                     block: str = 'noilc', mode: Mode = RIGID) -> np.ndarray:
    """
    Return y(k), k = 0..n-1 (m), of the design loop after a 1 A memory impulse at k = 0.

    The compiled PID kernel of ``axis`` with r = 0 against the discretised design model
    (with its structural ``mode``, :func:`axis_matrices`), its command applied ``delay``
    samples late through the current loop of ``amplifier_bandwidth`` (Hz; 0 = none). A loop
    that saturates is unstable: ConfigError naming ``block``.
    """
    kind, params = pid.kernel(design, axis, sample_time)
    reset, step = kernels.KERNEL_FUNCTIONS[kind]
    state = np.zeros(kernels.LAW_STATE_LEN)
    reset(state)
    transition, drive, c_y, c_v = axis_matrices(
        design.model_mass[axis], design.model_damping[axis], design.model_k_f, sample_time,
        amplifier_bandwidth, mode)
    queue = [0.0] * delay  # commands not yet applied, oldest first
    out = np.empty(n_samples)
    flexible = mode[0] != 0.0
    if flexible:  # four or five states: a matrix product per sample
        axis_state = np.zeros(transition.shape[0])
        x, v = 0.0, 0.0
    elif amplifier_bandwidth == 0.0:  # two states, written out (NO-ILC's recorded floats)
        (a11, a12), (a21, a22) = transition.tolist()
        b1, b2 = drive.tolist()
        x, v = 0.0, 0.0
    else:  # three states, written out too (a matrix product per sample is 10x slower)
        (a11, a12, a13), (a21, a22, a23), (a31, a32, a33) = transition.tolist()
        b1, b2, b3 = drive.tolist()
        x, v, i = 0.0, 0.0, 0.0
    for k in range(n_samples):
        out[k] = x
        impulse = 1.0 if k == 0 else 0.0
        u_fb, command = step(params, state, x, v, 0.0, 0.0, impulse)[4::2]
        if abs(u_fb + impulse) >= design.u_max:  # saturated: no longer the linear loop
            raise ConfigError(f'{block}.model_delay = {delay}: the PID on the design model of '
                              f'axis {axis} saturates on a 1 A impulse (the loop is unstable)')
        queue.append(command)
        applied = queue.pop(0)
        if flexible:
            axis_state = transition @ axis_state + drive * applied
            x, v = float(c_y @ axis_state), float(c_v @ axis_state)
        elif amplifier_bandwidth == 0.0:
            x, v = a11 * x + a12 * v + b1 * applied, a21 * x + a22 * v + b2 * applied
        else:
            x, v, i = (a11 * x + a12 * v + a13 * i + b1 * applied,
                       a21 * x + a22 * v + a23 * i + b2 * applied,
                       a31 * x + a32 * v + a33 * i + b3 * applied)
    return out


def friction_damping(design: pid.PidDesign, axis: int, coulomb_friction: float,
                     friction_velocity: float, reference_rate: np.ndarray) -> np.ndarray:
    """
    Return the design loop's damping (N*s/m) per sample, linearised along ``reference_rate``.

    The friction ``Fc tanh(v / vs)`` of the plant (:mod:`gantry_sim.plant`) has the slope
    ``Fc / vs sech^2(v / vs)``: at rest it adds ``Fc / vs`` (5,000 N*s/m at the nominal 5 N
    and 1 mm/s, 30 times the viscous damping), in motion nothing.
    """
    ratio = np.minimum(np.abs(np.asarray(reference_rate, dtype=float)) / friction_velocity,
                       300.0)  # sech^2 is below 1e-260 there; cosh would overflow beyond
    return design.model_damping[axis] + coulomb_friction / friction_velocity / np.cosh(ratio) ** 2


def linearised_responses(design: pid.PidDesign, axis: int, sample_time: float,
                         damping: np.ndarray, delay: int = 0,
                         amplifier_bandwidth: float = 0.0, mode: Mode = RIGID) -> np.ndarray:
    """
    Return Y (N x N, m/A): ``Y[k, j]`` = y(k) of the design loop after a 1 A memory impulse at j.

    The loop of :func:`impulse_response` with the axis's damping varying per sample
    (``damping`` (N,), N*s/m, discretised exactly per sample): a linear time-varying loop,
    so column j is its own response, not a shift of column 0. All N impulses are stepped at
    once (one column each); the PID is written out as its kernel computes it below
    saturation (``tests`` check both against the kernel).
    """
    n_samples = damping.shape[0]
    _, params = pid.kernel(design, axis, sample_time)
    kp, ki, kd, alpha = (float(params[kernels.PG_KP]), float(params[kernels.PG_KI]),
                         float(params[kernels.PG_KD]), float(params[kernels.PG_ALPHA]))
    _, _, c_y, c_v = axis_matrices(design.model_mass[axis], design.model_damping[axis],
                                   design.model_k_f, sample_time, amplifier_bandwidth, mode)
    state = np.zeros((c_y.shape[0], n_samples))  # x, x' (, q, q') (, i): a column per impulse
    filtered_rate = np.zeros(n_samples)
    integral = np.zeros(n_samples)
    queue = [np.zeros(n_samples) for _ in range(delay)]
    discrete: dict[float, tuple[np.ndarray, np.ndarray]] = {}
    out = np.empty((n_samples, n_samples))
    for k in range(n_samples):
        position, rate = c_y @ state, c_v @ state
        out[k] = position
        filtered_rate = filtered_rate + alpha * (rate - filtered_rate)
        command = -(kp * position + ki * integral + kd * filtered_rate)
        command[k] += 1.0
        integral = integral + sample_time * position
        queue.append(command)
        applied = queue.pop(0)
        value = float(damping[k])
        if value not in discrete:
            discrete[value] = axis_matrices(design.model_mass[axis], value, design.model_k_f,
                                            sample_time, amplifier_bandwidth, mode)[:2]
        transition, drive = discrete[value]
        state = transition @ state + drive[:, None] * applied
    return out
