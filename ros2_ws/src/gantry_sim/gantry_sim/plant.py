"""
Dynamics of the flexure-joint dual-drive H-gantry and its fixed-step integrator.

State ``x = (y1, y2, yy, v1, v2, vy)``: positions (m) and velocities (m/s) of the X1,
X2 and Y carriages. Input: the motor currents ``u = (u1, u2, uy)`` in A, held constant
over each sample period (zero-order hold), plus an optional external force (N).

Equations of motion (restoring flexure, the default)::

    M1 y1'' = Kf u1 - G1 y1' - Kv (y1 - y2) + d1
    M2 y2'' = Kf u2 - G2 y2' + Kv (y1 - y2) + d2
    Me yy'' = Kf uy - (Ge / cos T) yy' + dy

with ``M1 = (me + mc)/2 + m1``, ``M2 = (me + mc)/2 + m2``, ``Me = me / cos T`` and the
cross-arm angle ``T = atan((y1 - y2) / L)``. The paper prints ``+v`` on X1 and ``-v``
on X2 for ``v = Kv (y1 - y2)``, which pushes the carriages apart; ``flexure_sign =
'literal'`` runs that sign as printed. The lumped disturbance is friction plus cogging:
``d_j = -Fc_j tanh(y_j' / vs) - A_j sin(2 pi y_j / p)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from gantry_common.interface import AXES
from gantry_common.spec import ConfigError, param, validate_fields
from gantry_common.timing import Timing

State = tuple[float, float, float, float, float, float]
Triple = tuple[float, float, float]

ZERO_STATE: State = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PlantParams:
    """Physical parameters (Table I of the paper) and the assumptions it leaves open."""

    m_e: float = param('Mass of the end-effector (Table I)', 'kg', low=0.0, low_open=True)
    m_c: float = param('Mass of the cross-arm (Table I)', 'kg', low=0.0)
    m_1: float = param('Mass of the X1 carriage (Table I)', 'kg', low=0.0, low_open=True)
    m_2: float = param('Mass of the X2 carriage (Table I)', 'kg', low=0.0, low_open=True)
    k_v: float = param('Stiffness of the flexure Kv (Table I)', 'N/m', low=0.0)
    gamma_1: float = param('Viscous damping of X1 (Table I)', 'N*s/m', low=0.0)
    gamma_2: float = param('Viscous damping of X2 (Table I)', 'N*s/m', low=0.0)
    gamma_e: float = param('Viscous damping of Y (Table I)', 'N*s/m', low=0.0)
    k_f: float = param('Motor force constant Kf (Table I)', 'N/A', low=0.0, low_open=True)
    cross_arm_length: float = param(
        'Cross-arm length L in T = atan((y1 - y2) / L); assumed, not in the paper', 'm',
        low=0.0, low_open=True)
    flexure_sign: str = param(
        "'restoring': -Kv(y1-y2) on X1; 'literal': the paper's printed +Kv(y1-y2) on X1",
        choices=('restoring', 'literal'))
    coulomb_friction: tuple[float, ...] = param(
        'Coulomb friction Fc of (X1, X2, Y)', 'N', low=0.0, length=3)
    friction_velocity: float = param(
        'Velocity scale vs of the tanh friction model', 'm/s', low=0.0, low_open=True)
    cogging_amplitude: tuple[float, ...] = param(
        'Cogging force amplitude A of (X1, X2, Y)', 'N', low=0.0, length=3)
    cogging_period: float = param('Cogging period p (magnet pitch)', 'm',
                                  low=0.0, low_open=True)
    substeps: int = param('RK4 substeps per sample period', '', low=1, high=10000)
    random_force_std: float = param(
        'Std. dev. of a seeded non-repeating force per sample and axis; 0 = off', 'N', low=0.0)
    random_seed: int = param('Seed of the non-repeating force (with the trial number)', '',
                             low=0)
    travel_limit: float = param(
        'Safety envelope: a carriage beyond +-travel_limit trips the trial', 'm',
        low=0.0, low_open=True)
    current_limit: float = param(
        'Safety envelope: a command beyond +-current_limit trips the trial', 'A',
        low=0.0, low_open=True)
    encoder_resolution: float = param(
        'Encoder quantum of the measured positions; 0 = ideal sensor', 'm', low=0.0)

    def __post_init__(self) -> None:
        """Validate every field."""
        validate_fields(self, 'plant')

    @property
    def mass_x1(self) -> float:
        """Return M1 = (me + mc)/2 + m1."""
        return 0.5 * (self.m_e + self.m_c) + self.m_1

    @property
    def mass_x2(self) -> float:
        """Return M2 = (me + mc)/2 + m2."""
        return 0.5 * (self.m_e + self.m_c) + self.m_2


def cross_arm_angle(y1: float, y2: float, params: PlantParams) -> float:
    """Return the cross-arm angle T = atan((y1 - y2) / L) in rad."""
    return math.atan((y1 - y2) / params.cross_arm_length)


Rhs = Callable[..., State]
"""``rhs(y1, y2, yy, v1, v2, vy, f1, f2, fy) -> x'``: scalars in, so RK4 needs no tuples."""


def make_rhs(params: PlantParams) -> Rhs:
    """
    Return the right-hand side ``x' = f(x, F)`` with every constant bound in a closure.

    ``F`` is the total input force per axis in N (``Kf u`` plus any external force).
    This is the single implementation of the equations of motion. ``Me yy'' = F -
    (Ge / cos T) yy' + d`` with ``Me = me / cos T`` gives ``yy'' = (F + d) cos T / me -
    (Ge / me) yy'``, and ``cos(atan(z)) = 1 / sqrt(1 + z^2)``.
    """
    tanh = math.tanh
    sin = math.sin
    sqrt = math.sqrt
    inv_m1 = 1.0 / params.mass_x1
    inv_m2 = 1.0 / params.mass_x2
    inv_me = 1.0 / params.m_e
    g1 = params.gamma_1
    g2 = params.gamma_2
    ge_over_me = params.gamma_e / params.m_e
    # The flexure force on X1 is kv_x1 * (y1 - y2); X2 gets the opposite.
    kv_x1 = -params.k_v if params.flexure_sign == 'restoring' else params.k_v
    inv_l = 1.0 / params.cross_arm_length
    fc1, fc2, fcy = params.coulomb_friction
    amp1, amp2, ampy = params.cogging_amplitude
    inv_vs = 1.0 / params.friction_velocity
    wave = 2.0 * math.pi / params.cogging_period

    def rhs(y1: float, y2: float, yy: float, v1: float, v2: float, vy: float,
            f1: float, f2: float, fy: float) -> State:
        skew = y1 - y2
        flex = kv_x1 * skew
        z = skew * inv_l
        cos_theta = 1.0 / sqrt(1.0 + z * z)
        return (
            v1, v2, vy,
            (f1 - g1 * v1 + flex - fc1 * tanh(v1 * inv_vs) - amp1 * sin(wave * y1)) * inv_m1,
            (f2 - g2 * v2 - flex - fc2 * tanh(v2 * inv_vs) - amp2 * sin(wave * y2)) * inv_m2,
            (fy - fcy * tanh(vy * inv_vs) - ampy * sin(wave * yy)) * cos_theta * inv_me
            - ge_over_me * vy,
        )

    return rhs


def derivatives(x: State, force: Triple, params: PlantParams) -> State:
    """Return ``x'`` for state x and input forces (N); the pure form of :func:`make_rhs`."""
    return make_rhs(params)(*x, *force)


def rk4_period(rhs: Rhs, x: State, force: Triple, period: float, substeps: int) -> State:
    """Integrate one sample period with classic RK4 in ``substeps`` equal steps."""
    f = rhs
    f1, f2, fy = force
    h = period / substeps
    half = 0.5 * h
    sixth = h / 6.0
    x0, x1, x2, x3, x4, x5 = x
    for _ in range(substeps):
        a0, a1, a2, a3, a4, a5 = f(x0, x1, x2, x3, x4, x5, f1, f2, fy)
        b0, b1, b2, b3, b4, b5 = f(x0 + half * a0, x1 + half * a1, x2 + half * a2,
                                   x3 + half * a3, x4 + half * a4, x5 + half * a5, f1, f2, fy)
        c0, c1, c2, c3, c4, c5 = f(x0 + half * b0, x1 + half * b1, x2 + half * b2,
                                   x3 + half * b3, x4 + half * b4, x5 + half * b5, f1, f2, fy)
        d0, d1, d2, d3, d4, d5 = f(x0 + h * c0, x1 + h * c1, x2 + h * c2,
                                   x3 + h * c3, x4 + h * c4, x5 + h * c5, f1, f2, fy)
        x0 += sixth * (a0 + 2.0 * (b0 + c0) + d0)
        x1 += sixth * (a1 + 2.0 * (b1 + c1) + d1)
        x2 += sixth * (a2 + 2.0 * (b2 + c2) + d2)
        x3 += sixth * (a3 + 2.0 * (b3 + c3) + d3)
        x4 += sixth * (a4 + 2.0 * (b4 + c4) + d4)
        x5 += sixth * (a5 + 2.0 * (b5 + c5) + d5)
    return (x0, x1, x2, x3, x4, x5)


def non_repeating_force(params: PlantParams, timing: Timing, trial: int) -> np.ndarray | None:
    """
    Return the seeded non-repeating force, shape (N, 3) in N, or None when it is off.

    It depends only on ``(random_seed, trial)``, so every layout draws the same numbers,
    and it differs from trial to trial, so learning cannot cancel it.
    """
    if params.random_force_std == 0.0:
        return None
    if trial < 1:
        raise ConfigError(f'trial = {trial}: trials are numbered from 1')
    rng = np.random.default_rng([params.random_seed, trial])
    return rng.normal(0.0, params.random_force_std, size=(timing.samples_per_trial, 3))


class Measurement(NamedTuple):
    """What the sensors report at one sample: positions (m), velocities (m/s)."""

    position: Triple
    velocity: Triple


class GantryPlant:
    """
    The simulated stage: state, sensors and the per-sample step.

    One trial: :meth:`reset`, then for k = 0..N-1 :meth:`measure` (the sample taken
    before u(k) acts) and :meth:`step` with u(k). The node and the offline runner call
    exactly these methods in this order.
    """

    def __init__(self, params: PlantParams, timing: Timing) -> None:
        """Build the dynamics; the state starts at rest at the origin."""
        self.params = params
        self.timing = timing
        self.rhs = make_rhs(params)
        self.state: State = ZERO_STATE
        self.applied_force: Triple = (0.0, 0.0, 0.0)
        self.sample = 0
        self._extra: np.ndarray | None = None
        self._last_measured: Triple = (0.0, 0.0, 0.0)

    def reset(self, trial: int) -> None:
        """Return to the initial state (all zeros) for trial number ``trial`` (from 1)."""
        self.state = ZERO_STATE
        self.applied_force = (0.0, 0.0, 0.0)
        self.sample = 0
        self._extra = non_repeating_force(self.params, self.timing, trial)
        self._last_measured = (0.0, 0.0, 0.0)

    def measure(self) -> Measurement:
        """
        Return the sensor reading of the current sample.

        With an encoder quantum q the positions are rounded to q, and the velocity is
        the backward difference of the quantised positions, as a drive would estimate.
        """
        y1, y2, yy, v1, v2, vy = self.state
        q = self.params.encoder_resolution
        if q == 0.0:
            return Measurement((y1, y2, yy), (v1, v2, vy))
        pos = (round(y1 / q) * q, round(y2 / q) * q, round(yy / q) * q)
        prev = self._last_measured
        ts = self.timing.sample_time
        vel = ((pos[0] - prev[0]) / ts, (pos[1] - prev[1]) / ts, (pos[2] - prev[2]) / ts)
        return Measurement(pos, vel)

    def envelope_violation(self, current: Triple | None = None) -> str | None:
        """
        Return why the state or the commands leave the safety envelope, or None.

        Checked before each step (commands) and after it (positions); a violation trips
        the trial to the safe state: zero force.
        """
        limit = self.params.current_limit
        if current is not None:
            for axis, u in zip(AXES, current):
                if not abs(u) <= limit:
                    return (f'current limit: {axis} commanded {u!r} A, beyond +-{limit} A '
                            f'at sample {self.sample}')
        travel = self.params.travel_limit
        for axis, y in zip(AXES, self.state[:3]):
            if not abs(y) <= travel:
                return (f'travel limit: {axis} at {y!r} m, beyond +-{travel} m at sample '
                        f'{self.sample}')
        return None

    def step(self, current: Triple) -> None:
        """Apply the currents u(k) (A) over one period and advance to sample k + 1."""
        kf = self.params.k_f
        force = (kf * current[0], kf * current[1], kf * current[2])
        if self._extra is not None:
            e = self._extra[self.sample]
            force = (force[0] + float(e[0]), force[1] + float(e[1]), force[2] + float(e[2]))
        if self.params.encoder_resolution != 0.0:
            self._last_measured = self.measure().position
        self.applied_force = force
        self.state = rk4_period(self.rhs, self.state, force, self.timing.sample_time,
                                self.params.substeps)
        self.sample += 1
