"""
The plant's compiled cores: right-hand side, RK4 periods, sensor, delay and envelope.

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
           1/vs, 2 pi / p; with a structural mode on an axis its mass M there is the
           motor-side part (1 - mu) M
    16     PP_KF       motor constant Kf (N/A)
    17     PP_TS       sample period Ts (s)
    18     PP_SUBSTEPS RK4 substeps per period (an integer, stored as a float)
    19     PP_ENC_Q    encoder quantum (m), 0 = ideal sensor
    20     PP_TRAVEL   travel limit (m)
    21     PP_CURRENT  current limit (A)
    22     PP_DELAY    command delay d (samples, an integer stored as a float), 0 = none
    23     PP_FLEXIBLE 1 when the amplifier or a mode is on (the period runs
                       flexible_period), else 0 (rk4_period, today's path)
    24     PP_AMP_WC   current-loop bandwidth wc = 2 pi f (rad/s), 0 = ideal current source
    25     PP_AMP_DECAY   a = exp(-wc h) over one RK4 substep h = Ts / substeps
    26     PP_AMP_MEAN    (1 - a) / (wc h): the substep's mean of the decaying part
    27     PP_ENC_NOISE   encoder noise std (m), 0 = off (the draws come from Python)
    28..30 PP_MODE_W2  w^2 of the structural mode of X1, X2, Y ((rad/s)^2), 0 = off
    31..33 PP_MODE_2ZW 2 zeta w (1/s)
    34..36 PP_MODE_MU  mu, the measured part's share of the axis mass

The state ``x`` is float64 (STATE_LEN + 3 d,)::

    0..5   y1, y2, yy, v1, v2, vy: the rigid body; with a mode, its motor-side part
    6..8   X_Q         mode deflection q = (measured part) - (motor side), m (0 when off)
    9..11  X_W         q' (m/s)
    12..14 X_CURRENT   the amplifier's actual currents (A; 0 with an ideal amplifier)
    15     X_RING_AT   the ring slot of the delay line read and written next
    16..   X_RING      the delay line: the commands of the last d samples, 3 per slot

``last_pos`` (3,) holds the measured positions of the previous sample (the encoder's
backward difference); ``noise`` (3,) is the encoder noise of the current sample (m, read
only when PP_ENC_NOISE is not 0).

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
PP_DELAY, PP_FLEXIBLE, PP_AMP_WC, PP_AMP_DECAY, PP_AMP_MEAN, PP_ENC_NOISE = range(22, 28)
PP_MODE_W2, PP_MODE_2ZW, PP_MODE_MU = 28, 31, 34
PLANT_LEN = 37

X_Q, X_W, X_CURRENT, X_RING_AT, X_RING = 6, 9, 12, 15, 16
FLEXIBLE_LEN = 12
"""x[:FLEXIBLE_LEN] is what flexible_period integrates: the rigid states and the modes'."""
STATE_LEN = 16
"""The state's length without the delay line (3 d more)."""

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
def flexible_rhs(pp: np.ndarray, z: np.ndarray, f1: float, f2: float, fy: float,
                 dz: np.ndarray) -> None:
    """
    Write z' of z[:FLEXIBLE_LEN] (the rigid states, then the modes' q and q') into dz.

    rhs() gives the motor side's acceleration a under every existing force; a mode adds
    its link ``s = w^2 q + 2 zeta w q'``: the motor side gets ``a + mu s`` and the
    deflection ``q'' = -s - a``, i.e. the measured part mu M feels only -M mu (1 - mu) s.
    """
    a0, a1, a2, a3, a4, a5 = rhs(
        z[0], z[1], z[2], z[3], z[4], z[5], f1, f2, fy, pp[0], pp[1], pp[2], pp[3], pp[4],
        pp[5], pp[6], pp[7], pp[8], pp[9], pp[10], pp[11], pp[12], pp[13], pp[14], pp[15])
    dz[0] = a0
    dz[1] = a1
    dz[2] = a2
    accel = (a3, a4, a5)
    for j in range(3):
        w2 = pp[PP_MODE_W2 + j]
        if w2 == 0.0:
            dz[3 + j] = accel[j]
            dz[X_Q + j] = 0.0
            dz[X_W + j] = 0.0
        else:
            link = w2 * z[X_Q + j] + pp[PP_MODE_2ZW + j] * z[X_W + j]
            dz[3 + j] = accel[j] + pp[PP_MODE_MU + j] * link
            dz[X_Q + j] = z[X_W + j]
            dz[X_W + j] = -link - accel[j]


@jit
def flexible_period(pp: np.ndarray, x: np.ndarray, u1: float, u2: float, uy: float,
                    e1: float, e2: float, ey: float,
                    has_extra: bool) -> tuple[float, float, float]:
    """
    Integrate x[:FLEXIBLE_LEN] over one period with the amplifier and the modes.

    Classic RK4 in PP_SUBSTEPS steps h, as rk4_period (the same floats for the rigid
    states when every option is off). The commanded currents u are held over the period;
    with an amplifier the actual current i follows ``i' = wc (u - i)``, integrated exactly
    per substep (``i_end = u + (i0 - u) a``), and the force over the substep is Kf times
    its mean current ``u + (i0 - u) (1 - a) / (wc h)``, held (the current's own variation
    within a substep is left out). Returns the period's mean forces (N).
    """
    substeps = int(pp[PP_SUBSTEPS])
    h = float(pp[PP_TS]) / substeps
    half = 0.5 * h
    sixth = h / 6.0
    kf = float(pp[PP_KF])
    amplifier = pp[PP_AMP_WC] != 0.0
    decay = float(pp[PP_AMP_DECAY])
    mean = float(pp[PP_AMP_MEAN])
    u = np.array((u1, u2, uy))
    extra = np.array((e1, e2, ey))
    force = np.empty(3)
    charge = np.zeros(3)  # sum of the substeps' mean currents
    for j in range(3):
        force[j] = kf * u[j] + extra[j] if has_extra else kf * u[j]
    n = FLEXIBLE_LEN
    k1, k2, k3, k4, stage = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for _ in range(substeps):
        if amplifier:
            for j in range(3):
                gap = x[X_CURRENT + j] - u[j]
                current = u[j] + gap * mean
                x[X_CURRENT + j] = u[j] + gap * decay
                charge[j] += current
                force[j] = kf * current + extra[j] if has_extra else kf * current
        flexible_rhs(pp, x, force[0], force[1], force[2], k1)
        for i in range(n):
            stage[i] = x[i] + half * k1[i]
        flexible_rhs(pp, stage, force[0], force[1], force[2], k2)
        for i in range(n):
            stage[i] = x[i] + half * k2[i]
        flexible_rhs(pp, stage, force[0], force[1], force[2], k3)
        for i in range(n):
            stage[i] = x[i] + h * k3[i]
        flexible_rhs(pp, stage, force[0], force[1], force[2], k4)
        for i in range(n):
            x[i] += sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
    if amplifier:
        for j in range(3):
            current = charge[j] / substeps
            force[j] = kf * current + extra[j] if has_extra else kf * current
    return force[0], force[1], force[2]


@jit
def quantise(y: float, q: float) -> float:
    """
    Return y rounded to a multiple of the quantum q, half to even (Python's ``round``).

    ``rint`` rounds half to even like ``round``; ``+ 0.0`` turns its -0.0 into the +0.0
    of Python's integer 0, so ``round(y / q) * q`` and this agree bit for bit.
    """
    return float(np.rint(y / q) + 0.0) * q


@jit
def measured_position(pp: np.ndarray, x: np.ndarray, j: int, noise: np.ndarray) -> float:
    """
    Return the encoder's reading of axis j (m): the measured part, plus noise, quantised.

    Without a mode the measured part is the carriage itself; the noise is added before the
    quantiser, as in a real encoder's interpolator.
    """
    p = float(x[j])
    if pp[PP_MODE_W2 + j] != 0.0:
        p = p + float(x[X_Q + j])
    if pp[PP_ENC_NOISE] != 0.0:
        p = p + float(noise[j])
    q = float(pp[PP_ENC_Q])
    if q != 0.0:
        p = quantise(p, q)
    return p


@jit
def measure(pp: np.ndarray, x: np.ndarray, last_pos: np.ndarray, noise: np.ndarray,
            pos: np.ndarray, vel: np.ndarray) -> None:
    """
    Write the sensor reading of state x into pos (3,) and vel (3,).

    Ideal sensor: the state itself (the measured part's, with a mode). With an encoder
    quantum or noise the velocity is the backward difference of the measured positions
    against ``last_pos`` over Ts, as a drive would estimate it.
    """
    ts = float(pp[PP_TS])
    differenced = pp[PP_ENC_Q] != 0.0 or pp[PP_ENC_NOISE] != 0.0
    for j in range(3):
        p = measured_position(pp, x, j, noise)
        pos[j] = p
        if differenced:
            vel[j] = (p - last_pos[j]) / ts
        elif pp[PP_MODE_W2 + j] != 0.0:
            vel[j] = x[3 + j] + x[X_W + j]
        else:
            vel[j] = x[3 + j]


@jit
def delay_commands(pp: np.ndarray, x: np.ndarray, u1: float, u2: float,
                   uy: float) -> tuple[float, float, float]:
    """Store u(k) in the delay line of x; return u(k - d), zero for k < d."""
    at = int(x[X_RING_AT])
    slot = X_RING + 3 * at
    d1, d2, dy = float(x[slot]), float(x[slot + 1]), float(x[slot + 2])
    x[slot] = u1
    x[slot + 1] = u2
    x[slot + 2] = uy
    x[X_RING_AT] = (at + 1) % int(pp[PP_DELAY])
    return d1, d2, dy


@jit
def plant_step(pp: np.ndarray, x: np.ndarray, last_pos: np.ndarray, noise: np.ndarray,
               u1: float, u2: float, uy: float, e1: float, e2: float, ey: float,
               has_extra: bool) -> tuple[float, float, float]:
    """
    Apply the currents u (A) over one period: x advances one sample in place.

    ``e1, e2, ey`` is the non-repeating force of this sample (N), added when has_extra.
    With a command delay the plant applies u(k - d) instead, zero before sample d. With an
    encoder quantum or noise, ``last_pos`` becomes the measured positions before the step
    (``noise`` is this sample's), for the next sample's backward difference. Returns the
    applied forces (N; with an amplifier the mean over the period).
    """
    if pp[PP_DELAY] != 0.0:
        u1, u2, uy = delay_commands(pp, x, u1, u2, uy)
    if pp[PP_ENC_Q] != 0.0 or pp[PP_ENC_NOISE] != 0.0:
        for j in range(3):
            last_pos[j] = measured_position(pp, x, j, noise)
    if pp[PP_FLEXIBLE] != 0.0:
        return flexible_period(pp, x, u1, u2, uy, e1, e2, ey, has_extra)
    kf = float(pp[PP_KF])
    f1 = kf * u1
    f2 = kf * u2
    fy = kf * uy
    if has_extra:
        f1 = f1 + e1
        f2 = f2 + e2
        fy = fy + ey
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


def warm_up(pp: np.ndarray) -> None:
    """
    Compile (or load from the cache) every per-sample kernel, with the argument types used.

    Called when a plant is built, so that no sample waits for numba: the node's watchdog
    allows 0.5 s per sample.
    """
    x = np.zeros(STATE_LEN + 3 * int(pp[PP_DELAY]))
    last = np.zeros(3)
    out = np.zeros(3)
    measure(pp, x, last, out, out.copy(), out.copy())
    envelope_code(pp, x, 0.0, 0.0, 0.0, True)
    plant_step(pp, x, last, out, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)
