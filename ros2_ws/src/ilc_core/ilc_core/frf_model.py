"""
The analytic frequency response of the simulated stage and of the PID around it at rest.

The plant of :mod:`gantry_sim.kernels`, linearised at rest at the origin: Coulomb friction
left out (at rest it is not linear; see docs/tools.md), cogging as its stiffness
``A 2 pi / p`` at y = 0, the cross-arm angle at 0 (cos T = 1). Per axis j, with the
motor-side mass ``m_j`` (``(1 - mu) M_j`` with a mode, else ``M_j``)::

    m_j a_j = Kf i_j - Gamma_j v_j + flex_j - A_j (2 pi / p) x_j
    v_j' = a_j + mu_j s_j,   q_j'' = -s_j - a_j,   s_j = w_j^2 q_j + 2 zeta_j w_j q_j'

with the flexure ``flex_1 = -flex_2 = -Kv (x1 - x2)`` (restoring; ``+Kv`` literal), the
measured position ``x_j + q_j`` and velocity ``v_j + q_j'``. The current i is the command
(ideal amplifier), or, with ``amplifier_bandwidth``, the simulator's substep scheme: over
each RK4 substep h the force is Kf times the substep's mean current (the exact mean of
``i' = wc (u - i)``), held. The mechanics are discretised exactly over h (zero-order hold
of that force), h composed over Ts with u held, and the command delay is ``z^-d``. The
result is the response of sample k's command to sample k's measurement (taken before the
command acts), as the controllers see it.

The PID kernel (:func:`gist_controller.kernels.pid_step`, r = 0) is, with ``z^-1`` a
sample's delay::

    u = d - (kp + ki Ts z^-1 / (1 - z^-1)) y - kd alpha / (1 - (1 - alpha) z^-1) v

so the loop is ``S = (I + Cy Py + Cv Pv)^-1`` (3 x 3) and ``PS = Py S``.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from scipy.linalg import expm

from gantry_sim.plant import PlantParams
from gist_controller import kernels as law
from ilc_core.scenario import Scenario

RIGID = 6
MECHANICAL = 12
"""States x1, x2, xy, v1, v2, vy, then the modes' q (3) and q' (3)."""


def mechanical_matrices(params: PlantParams) -> tuple[np.ndarray, np.ndarray]:
    """Return (A (12, 12), B (12, 3)) of the linearised mechanics, input: forces (N)."""
    masses = [params.mass_x1, params.mass_x2, params.m_e]
    damping = [params.gamma_1, params.gamma_2, params.gamma_e]
    stiffness = [a * 2.0 * math.pi / params.cogging_period for a in params.cogging_amplitude]
    kv = -params.k_v if params.flexure_sign == 'restoring' else params.k_v
    # The motor side's acceleration a = rows of (x, v, force) on the rigid states.
    accel_x = np.zeros((3, 3))
    accel_v = np.zeros((3, 3))
    accel_f = np.zeros((3, 3))
    for j in range(3):
        mu = params.mode_mass_fraction[j] if params.mode_frequency[j] != 0.0 else 0.0
        inverse = 1.0 / ((1.0 - mu) * masses[j])
        accel_x[j, j] = -stiffness[j] * inverse
        accel_v[j, j] = -damping[j] * inverse
        accel_f[j, j] = inverse
    for j, sign in ((0, 1.0), (1, -1.0)):  # flex on X1 = kv (x1 - x2); X2 the opposite
        inverse = accel_f[j, j]
        accel_x[j, 0] += sign * kv * inverse
        accel_x[j, 1] -= sign * kv * inverse
    a = np.zeros((MECHANICAL, MECHANICAL))
    b = np.zeros((MECHANICAL, 3))
    a[0:3, 3:6] = np.eye(3)
    a[3:6, 0:3] = accel_x
    a[3:6, 3:6] = accel_v
    b[3:6] = accel_f
    for j in range(3):
        f = params.mode_frequency[j]
        if f == 0.0:
            continue
        w = 2.0 * math.pi * f
        mu = params.mode_mass_fraction[j]
        link = np.zeros(MECHANICAL)
        link[6 + j] = w * w
        link[9 + j] = 2.0 * params.mode_damping[j] * w
        a[3 + j] += mu * link
        a[6 + j, 9 + j] = 1.0
        a[9 + j] = -link - a[3 + j] + mu * link  # q'' = -s - a, a without the mu s
        b[9 + j] = -b[3 + j]
    return a, b


def zero_order_hold(a: np.ndarray, b: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Return (Phi, Gamma) of x' = A x + B u over ``step`` s with u held."""
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = a * step
    block[:n, n:] = b * step
    held = expm(block)
    return held[:n, :n], held[:n, n:]


def sampled_plant(params: PlantParams, sample_time: float) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (A, B) of the plant over one sample, u held: the mechanics and the currents.

    The state is the 12 mechanical ones, then the three actual currents (zero and unused
    with an ideal amplifier); the delay is not in it (:func:`plant_response`).
    """
    a_m, b_m = mechanical_matrices(params)
    h = sample_time / params.substeps
    phi, gamma = zero_order_hold(a_m, b_m * params.k_f, h)
    n = MECHANICAL + 3
    step_a = np.zeros((n, n))
    step_b = np.zeros((n, 3))
    step_a[:MECHANICAL, :MECHANICAL] = phi
    if params.amplifier_bandwidth != 0.0:
        wch = 2.0 * math.pi * params.amplifier_bandwidth * h
        decay = math.exp(-wch)
        mean = -math.expm1(-wch) / wch
        step_a[:MECHANICAL, MECHANICAL:] = gamma * mean      # force of the mean current
        step_b[:MECHANICAL] = gamma * (1.0 - mean)
        step_a[MECHANICAL:, MECHANICAL:] = decay * np.eye(3)
        step_b[MECHANICAL:] = (1.0 - decay) * np.eye(3)
    else:
        step_b[:MECHANICAL] = gamma
    a, b = np.eye(n), np.zeros((n, 3))
    for _ in range(params.substeps):
        a, b = step_a @ a, step_a @ b + step_b
    return a, b


def output_matrices(params: PlantParams) -> tuple[np.ndarray, np.ndarray]:
    """Return (Cy, Cv) (3, 15): the measured positions and velocities of the state."""
    cy = np.zeros((3, MECHANICAL + 3))
    cv = np.zeros((3, MECHANICAL + 3))
    for j in range(3):
        cy[j, j] = 1.0
        cv[j, 3 + j] = 1.0
        if params.mode_frequency[j] != 0.0:
            cy[j, 6 + j] = 1.0
            cv[j, 9 + j] = 1.0
    return cy, cv


def plant_response(params: PlantParams, sample_time: float,
                   freqs_hz: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (Py, Pv) (F, 3, 3): command -> measured position, -> measured velocity.

    With an encoder quantum or noise the drive's velocity is the backward difference of
    the positions, ``Pv = Py (1 - z^-1) / Ts``, as the sensor computes it.
    """
    a, b = sampled_plant(params, sample_time)
    cy, cv = output_matrices(params)
    eye = np.eye(a.shape[0])
    py = np.empty((len(freqs_hz), 3, 3), dtype=complex)
    pv = np.empty_like(py)
    for n, f in enumerate(freqs_hz):
        z = np.exp(2j * math.pi * f * sample_time)
        x = np.linalg.solve(z * eye - a, b) * z ** -params.command_delay
        py[n] = cy @ x
        if params.encoder_resolution != 0.0 or params.encoder_noise != 0.0:
            pv[n] = py[n] * (1.0 - 1.0 / z) / sample_time
        else:
            pv[n] = cv @ x
    return py, pv


def pid_response(kernel_params: Sequence[np.ndarray], sample_time: float,
                 freqs_hz: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Return (Cy, Cv) (F, 3): each axis's PID kernel on the position and the velocity."""
    z_inv = np.exp(-2j * math.pi * np.asarray(freqs_hz, dtype=float) * sample_time)
    cy = np.empty((z_inv.size, 3), dtype=complex)
    cv = np.empty_like(cy)
    for j, row in enumerate(kernel_params):
        kp, ki, kd = row[law.PG_KP], row[law.PG_KI], row[law.PG_KD]
        alpha, ts = row[law.PG_ALPHA], row[law.PG_TS]
        cy[:, j] = kp + ki * ts * z_inv / (1.0 - z_inv)
        cv[:, j] = kd * alpha / (1.0 - (1.0 - alpha) * z_inv)
    return cy, cv


def closed_loop_response(params: PlantParams, kernel_params: Sequence[np.ndarray],
                         sample_time: float, freqs_hz: Sequence[float]
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (PS, S, Py) (F, 3, 3) of the PID loop at rest (module docstring)."""
    py, pv = plant_response(params, sample_time, freqs_hz)
    cy, cv = pid_response(kernel_params, sample_time, freqs_hz)
    loop = cy[:, :, None] * py + cv[:, :, None] * pv
    s = np.linalg.inv(np.eye(3)[None] + loop)
    return py @ s, s, py


def pid_kernel_rows(scenario: Scenario) -> list[np.ndarray]:
    """Return each axis's PID kernel parameters; ValueError if the law is not a PID's."""
    definition, gains = scenario.law_definition, scenario.law_gains
    rows = []
    for j in range(3):
        kind = None if definition.kernel is None else definition.kernel(
            gains, j, scenario.timing.sample_time)
        if kind is None or kind[0] != law.LAW_PID:
            raise ValueError(f'law {scenario.law!r}: the analytic loop is that of the PID '
                             'kernel (pid, pid_ilc, noilc) only')
        rows.append(kind[1])
    return rows


def scenario_response(scenario: Scenario, freqs_hz: Sequence[float]
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (PS, S, Py) of the scenario's plant and PID at rest (ValueError: not a PID)."""
    return closed_loop_response(scenario.plant, pid_kernel_rows(scenario),
                                scenario.timing.sample_time, freqs_hz)


def deviation(measured: np.ndarray, model: np.ndarray) -> tuple[float, float]:
    """Return the largest |20 log10 |measured / model|| (dB) and |phase| of it (deg)."""
    if measured.size == 0:
        return math.nan, math.nan
    ratio = measured / model
    return (float(np.max(np.abs(20.0 * np.log10(np.abs(ratio))))),
            float(np.max(np.abs(np.degrees(np.angle(ratio))))))
