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

The arithmetic is written once, in the compiled kernels of :mod:`gantry_sim.kernels`
(``GANTRY_JIT=0`` runs them as plain Python); this module holds the parameters, the
seeded non-repeating force (drawn here, with numpy) and the per-sample API of the node
and of the offline loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NamedTuple, Sequence

import numpy as np

from gantry_common.interface import AXES
from gantry_common.spec import ConfigError, param, validate_fields
from gantry_common.timing import Timing
from gantry_sim import kernels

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


def plant_kernel_params(params: PlantParams, sample_time: float) -> np.ndarray:
    """
    Return the kernels' parameter array ``pp`` (layout: :mod:`gantry_sim.kernels`).

    The derived constants (inverse masses, ``Ge / me``, the signed flexure coefficient,
    ``1 / L``, ``1 / vs``, ``2 pi / p``) are computed here, once per plant.
    """
    pp = np.zeros(kernels.PLANT_LEN)
    pp[kernels.PP_INV_M1] = 1.0 / params.mass_x1
    pp[kernels.PP_INV_M2] = 1.0 / params.mass_x2
    pp[kernels.PP_INV_ME] = 1.0 / params.m_e
    pp[kernels.PP_G1] = params.gamma_1
    pp[kernels.PP_G2] = params.gamma_2
    pp[kernels.PP_GE_OVER_ME] = params.gamma_e / params.m_e
    # The flexure force on X1 is kv_x1 * (y1 - y2); X2 gets the opposite.
    pp[kernels.PP_KV_X1] = -params.k_v if params.flexure_sign == 'restoring' else params.k_v
    pp[kernels.PP_INV_L] = 1.0 / params.cross_arm_length
    pp[kernels.PP_FC1:kernels.PP_FCY + 1] = params.coulomb_friction
    pp[kernels.PP_AMP1:kernels.PP_AMPY + 1] = params.cogging_amplitude
    pp[kernels.PP_INV_VS] = 1.0 / params.friction_velocity
    pp[kernels.PP_WAVE] = 2.0 * math.pi / params.cogging_period
    pp[kernels.PP_KF] = params.k_f
    pp[kernels.PP_TS] = sample_time
    pp[kernels.PP_SUBSTEPS] = params.substeps
    pp[kernels.PP_ENC_Q] = params.encoder_resolution
    pp[kernels.PP_TRAVEL] = params.travel_limit
    pp[kernels.PP_CURRENT] = params.current_limit
    return pp


Rhs = Callable[..., State]
"""``rhs(y1, y2, yy, v1, v2, vy, f1, f2, fy) -> x'``: scalars in, a 6-tuple out."""


def make_rhs(params: PlantParams) -> Rhs:
    """
    Return the right-hand side ``x' = f(x, F)`` with the constants of ``params`` bound.

    ``F`` is the total input force per axis in N (``Kf u`` plus any external force). It
    calls :func:`gantry_sim.kernels.rhs`, the one implementation of the equations.
    """
    # Ts is not a constant of the right-hand side: any value will do here.
    constants = tuple(plant_kernel_params(params, 0.0)[:kernels.RHS_LEN].tolist())
    kernel = kernels.rhs

    def rhs(y1: float, y2: float, yy: float, v1: float, v2: float, vy: float,
            f1: float, f2: float, fy: float) -> State:
        return kernel(float(y1), float(y2), float(yy), float(v1), float(v2), float(vy),
                      float(f1), float(f2), float(fy), *constants)

    return rhs


def derivatives(x: State, force: Triple, params: PlantParams) -> State:
    """Return ``x'`` for state x and input forces (N)."""
    return make_rhs(params)(*x, *force)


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


def envelope_message(code: int, sample: int, currents: Sequence[float] | None,
                     state: Sequence[float], params: PlantParams) -> str | None:
    """Return the text of an envelope code of :func:`gantry_sim.kernels.envelope_code`."""
    if code == kernels.ENV_OK:
        return None
    if code < kernels.ENV_TRAVEL:
        j = code - kernels.ENV_CURRENT
        return (f'current limit: {AXES[j]} commanded {currents[j]!r} A, beyond '
                f'+-{params.current_limit} A at sample {sample}')
    j = code - kernels.ENV_TRAVEL
    return (f'travel limit: {AXES[j]} at {state[j]!r} m, beyond +-{params.travel_limit} m '
            f'at sample {sample}')


class Measurement(NamedTuple):
    """What the sensors report at one sample: positions (m), velocities (m/s)."""

    position: Triple
    velocity: Triple


class GantryPlant:
    """
    The simulated stage: state, sensors and the per-sample step.

    One trial: :meth:`reset`, then for k = 0..N-1 :meth:`measure` (the sample taken
    before u(k) acts) and :meth:`step` with u(k). The node and the offline runner call
    exactly these methods in this order; each is one call of a compiled kernel.
    """

    def __init__(self, params: PlantParams, timing: Timing) -> None:
        """Build the dynamics; the state starts at rest at the origin."""
        self.params = params
        self.timing = timing
        self.rhs = make_rhs(params)
        # The kernels' pp (read only); the offline trial kernel takes it from here.
        self.kernel_params = plant_kernel_params(params, timing.sample_time)
        self._x = np.zeros(6)
        self._last_pos = np.zeros(3)
        self._pos = np.zeros(3)
        self._vel = np.zeros(3)
        self.applied_force: Triple = (0.0, 0.0, 0.0)
        self.sample = 0
        # The non-repeating force of the current trial, (N, 3) in N, or None.
        self.extra_force: np.ndarray | None = None
        kernels.warm_up(self.kernel_params)

    @property
    def state(self) -> State:
        """Return the state ``(y1, y2, yy, v1, v2, vy)`` (m, m/s)."""
        return tuple(self._x.tolist())

    @state.setter
    def state(self, value: Sequence[float]) -> None:
        """Set the state (six floats)."""
        self._x[:] = value

    def reset(self, trial: int) -> None:
        """Return to the initial state (all zeros) for trial number ``trial`` (from 1)."""
        self._x[:] = 0.0
        self.applied_force = (0.0, 0.0, 0.0)
        self.sample = 0
        self.extra_force = non_repeating_force(self.params, self.timing, trial)
        self._last_pos[:] = 0.0

    def measure(self) -> Measurement:
        """
        Return the sensor reading of the current sample.

        With an encoder quantum q the positions are rounded to q, and the velocity is
        the backward difference of the quantised positions, as a drive would estimate.
        """
        kernels.measure(self.kernel_params, self._x, self._last_pos, self._pos, self._vel)
        return Measurement(tuple(self._pos.tolist()), tuple(self._vel.tolist()))

    def envelope_violation(self, current: Sequence[float] | None = None) -> str | None:
        """
        Return why the state or the commands leave the safety envelope, or None.

        Checked before each step (commands) and after it (positions); a violation trips
        the trial to the safe state: zero force.
        """
        if current is None:
            code = kernels.envelope_code(self.kernel_params, self._x, 0.0, 0.0, 0.0, False)
        else:
            code = kernels.envelope_code(self.kernel_params, self._x, float(current[0]),
                                         float(current[1]), float(current[2]), True)
        if code == kernels.ENV_OK:
            return None
        return envelope_message(code, self.sample, current, self.state, self.params)

    def step(self, current: Sequence[float]) -> None:
        """Apply the currents u(k) (A) over one period and advance to sample k + 1."""
        u1, u2, uy = float(current[0]), float(current[1]), float(current[2])
        extra = self.extra_force
        if extra is None:
            force = kernels.plant_step(self.kernel_params, self._x, self._last_pos,
                                       u1, u2, uy, 0.0, 0.0, 0.0, False)
        else:
            e1, e2, ey = extra[self.sample].tolist()
            force = kernels.plant_step(self.kernel_params, self._x, self._last_pos,
                                       u1, u2, uy, e1, e2, ey, True)
        self.applied_force = force
        self.sample += 1
