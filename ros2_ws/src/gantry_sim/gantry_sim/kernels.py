"""
The plant's compiled cores: right-hand side, RK4 period, sensor, envelope and reference.

Scalar Python on floats and float64 arrays, compiled by :func:`gantry_common.jit.jit`
(plain Python with ``GANTRY_JIT=0``). :class:`gantry_sim.plant.GantryPlant`, the plant
node and the offline trial kernel all compute through these functions. The expressions
keep one operation order and use ``math.*`` (libm, as CPython does), so compiled and
plain Python give the same floats.

Kernels take no Python objects. The plant parameters are one float64 array ``pp`` of
length :data:`PLANT_LEN` (built by ``gantry_sim.plant.plant_kernel_params``)::

    0..15  the constants of rhs(), in its argument order (PP_INV_M1 .. PP_WAVE):
           1/M1, 1/M2, 1/me, Gamma_1, Gamma_2, Gamma_e/me, the flexure coefficient on X1
           (-Kv restoring, +Kv literal), 1/L, Fc (X1, X2, Y), cogging A (X1, X2, Y),
           1/vs, 2 pi / p
    16     PP_KF       motor constant Kf (N/A)
    17     PP_TS       sample period Ts (s)
    18     PP_SUBSTEPS RK4 substeps per period (an integer, stored as a float)
    19     PP_ENC_Q    encoder quantum (m), 0 = ideal sensor
    20     PP_TRAVEL   travel limit (m)
    21     PP_CURRENT  current limit (A)

The state ``x`` is float64 (6,): y1, y2, yy, v1, v2, vy; ``last_pos`` (3,) holds the
quantised positions of the previous sample (the encoder's backward difference).

Envelope codes: :data:`ENV_OK`; ``ENV_CURRENT + j``: axis j commanded beyond the current
limit; ``ENV_TRAVEL + j``: axis j beyond the travel limit (j = 0, 1, 2 for x1, x2, y).
"""

from __future__ import annotations

import math

import numpy as np

from gantry_common.jit import jit

PP_INV_M1, PP_INV_M2, PP_INV_ME, PP_G1, PP_G2, PP_GE_OVER_ME, PP_KV_X1, PP_INV_L = range(8)
PP_FC1, PP_FC2, PP_FCY, PP_AMP1, PP_AMP2, PP_AMPY, PP_INV_VS, PP_WAVE = range(8, 16)
RHS_LEN = 16
"""pp[:RHS_LEN] are rhs()'s constant arguments, in order."""
PP_KF, PP_TS, PP_SUBSTEPS, PP_ENC_Q, PP_TRAVEL, PP_CURRENT = range(16, 22)
PLANT_LEN = 22

ENV_OK = 0
ENV_CURRENT = 1
ENV_TRAVEL = 4


@jit
def rhs(y1: float, y2: float, yy: float, v1: float, v2: float, vy: float,
        f1: float, f2: float, fy: float,
        inv_m1: float, inv_m2: float, inv_me: float, g1: float, g2: float,
        ge_over_me: float, kv_x1: float, inv_l: float, fc1: float, fc2: float, fcy: float,
        amp1: float, amp2: float, ampy: float, inv_vs: float,
        wave: float) -> tuple[float, float, float, float, float, float]:
    """
    Return ``x' = f(x, F)``: the equations of motion, with F the total force per axis (N).

    ``Me yy'' = F - (Ge / cos T) yy' + d`` with ``Me = me / cos T`` gives ``yy'' = (F + d)
    cos T / me - (Ge / me) yy'``, and ``cos(atan(z)) = 1 / sqrt(1 + z^2)``.
    """
    skew = y1 - y2
    flex = kv_x1 * skew
    z = skew * inv_l
    cos_theta = 1.0 / math.sqrt(1.0 + z * z)
    return (
        v1, v2, vy,
        (f1 - g1 * v1 + flex - fc1 * math.tanh(v1 * inv_vs) - amp1 * math.sin(wave * y1))
        * inv_m1,
        (f2 - g2 * v2 - flex - fc2 * math.tanh(v2 * inv_vs) - amp2 * math.sin(wave * y2))
        * inv_m2,
        (fy - fcy * math.tanh(vy * inv_vs) - ampy * math.sin(wave * yy)) * cos_theta * inv_me
        - ge_over_me * vy,
    )


@jit
def rk4_period(pp: np.ndarray, x: np.ndarray, f1: float, f2: float, fy: float) -> None:
    """
    Integrate x (6,) in place over one period Ts: classic RK4 in PP_SUBSTEPS equal steps.

    The forces (N) are held over the period (zero-order hold).
    """
    c0 = float(pp[0])
    c1 = float(pp[1])
    c2 = float(pp[2])
    c3 = float(pp[3])
    c4 = float(pp[4])
    c5 = float(pp[5])
    c6 = float(pp[6])
    c7 = float(pp[7])
    c8 = float(pp[8])
    c9 = float(pp[9])
    c10 = float(pp[10])
    c11 = float(pp[11])
    c12 = float(pp[12])
    c13 = float(pp[13])
    c14 = float(pp[14])
    c15 = float(pp[15])
    substeps = int(pp[PP_SUBSTEPS])
    h = float(pp[PP_TS]) / substeps
    half = 0.5 * h
    sixth = h / 6.0
    x0 = float(x[0])
    x1 = float(x[1])
    x2 = float(x[2])
    x3 = float(x[3])
    x4 = float(x[4])
    x5 = float(x[5])
    for _ in range(substeps):
        a0, a1, a2, a3, a4, a5 = rhs(
            x0, x1, x2, x3, x4, x5, f1, f2, fy,
            c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11, c12, c13, c14, c15)
        b0, b1, b2, b3, b4, b5 = rhs(
            x0 + half * a0, x1 + half * a1, x2 + half * a2,
            x3 + half * a3, x4 + half * a4, x5 + half * a5, f1, f2, fy,
            c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11, c12, c13, c14, c15)
        d0, d1, d2, d3, d4, d5 = rhs(
            x0 + half * b0, x1 + half * b1, x2 + half * b2,
            x3 + half * b3, x4 + half * b4, x5 + half * b5, f1, f2, fy,
            c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11, c12, c13, c14, c15)
        e0, e1, e2, e3, e4, e5 = rhs(
            x0 + h * d0, x1 + h * d1, x2 + h * d2,
            x3 + h * d3, x4 + h * d4, x5 + h * d5, f1, f2, fy,
            c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11, c12, c13, c14, c15)
        x0 += sixth * (a0 + 2.0 * (b0 + d0) + e0)
        x1 += sixth * (a1 + 2.0 * (b1 + d1) + e1)
        x2 += sixth * (a2 + 2.0 * (b2 + d2) + e2)
        x3 += sixth * (a3 + 2.0 * (b3 + d3) + e3)
        x4 += sixth * (a4 + 2.0 * (b4 + d4) + e4)
        x5 += sixth * (a5 + 2.0 * (b5 + d5) + e5)
    x[0] = x0
    x[1] = x1
    x[2] = x2
    x[3] = x3
    x[4] = x4
    x[5] = x5


@jit
def quantise(y: float, q: float) -> float:
    """
    Return y rounded to a multiple of the quantum q, half to even (Python's ``round``).

    ``rint`` rounds half to even like ``round``; ``+ 0.0`` turns its -0.0 into the +0.0
    of Python's integer 0, so ``round(y / q) * q`` and this agree bit for bit.
    """
    return float(np.rint(y / q) + 0.0) * q


@jit
def measure(pp: np.ndarray, x: np.ndarray, last_pos: np.ndarray, pos: np.ndarray,
            vel: np.ndarray) -> None:
    """
    Write the sensor reading of state x into pos (3,) and vel (3,).

    Ideal sensor: the state itself. With an encoder quantum the positions are quantised
    and the velocity is their backward difference against ``last_pos`` over Ts.
    """
    q = float(pp[PP_ENC_Q])
    if q == 0.0:
        for j in range(3):
            pos[j] = x[j]
            vel[j] = x[3 + j]
        return
    ts = float(pp[PP_TS])
    for j in range(3):
        p = quantise(float(x[j]), q)
        pos[j] = p
        vel[j] = (p - last_pos[j]) / ts


@jit
def plant_step(pp: np.ndarray, x: np.ndarray, last_pos: np.ndarray, u1: float, u2: float,
               uy: float, e1: float, e2: float, ey: float,
               has_extra: bool) -> tuple[float, float, float]:
    """
    Apply the currents u (A) over one period: x advances one sample in place.

    ``e1, e2, ey`` is the non-repeating force of this sample (N), added when has_extra.
    With an encoder, ``last_pos`` becomes the quantised positions before the step, for
    the next sample's backward difference. Returns the applied forces (N).
    """
    kf = float(pp[PP_KF])
    f1 = kf * u1
    f2 = kf * u2
    fy = kf * uy
    if has_extra:
        f1 = f1 + e1
        f2 = f2 + e2
        fy = fy + ey
    q = float(pp[PP_ENC_Q])
    if q != 0.0:
        for j in range(3):
            last_pos[j] = quantise(float(x[j]), q)
    rk4_period(pp, x, f1, f2, fy)
    return f1, f2, fy


@jit
def envelope_code(pp: np.ndarray, x: np.ndarray, u1: float, u2: float, uy: float,
                  check_current: bool) -> int:
    """
    Return ENV_OK, or the first reason the commands or the positions leave the envelope.

    The commands first (when check_current), then the positions; NaN trips, as the test
    is ``not abs(value) <= limit``.
    """
    if check_current:
        limit = pp[PP_CURRENT]
        if not abs(u1) <= limit:
            return ENV_CURRENT
        if not abs(u2) <= limit:
            return ENV_CURRENT + 1
        if not abs(uy) <= limit:
            return ENV_CURRENT + 2
    travel = pp[PP_TRAVEL]
    for j in range(3):
        if not abs(x[j]) <= travel:
            return ENV_TRAVEL + j
    return ENV_OK


@jit
def reference_sample(t: float, distance: float, move_time: float) -> tuple[float, float]:
    """Return ``(r, r_dot)`` of the quintic S-curve at time t (m, m/s)."""
    tau = t / move_time
    if tau >= 1.0:
        return distance, 0.0
    if tau <= 0.0:
        return 0.0, 0.0
    tau2 = tau * tau
    r = distance * tau2 * tau * (10.0 - 15.0 * tau + 6.0 * tau2)
    r_dot = distance / move_time * 30.0 * tau2 * (1.0 - 2.0 * tau + tau2)
    return r, r_dot


def warm_up(pp: np.ndarray) -> None:
    """
    Compile (or load from the cache) every per-sample kernel, with the argument types used.

    Called when a plant is built, so that no sample waits for numba: the node's watchdog
    allows 0.5 s per sample.
    """
    x = np.zeros(6)
    last = np.zeros(3)
    out = np.zeros(3)
    measure(pp, x, last, out, out.copy())
    envelope_code(pp, x, 0.0, 0.0, 0.0, True)
    plant_step(pp, x, last, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)
    reference_sample(0.0, 1.0, 1.0)
