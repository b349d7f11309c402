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

Limits of a real stage, each off by default (then the equations and floats are the
above): ``command_delay`` (the command of sample k acts from k + d), ``amplifier_bandwidth``
(a first-order current loop ``i' = wc (u - i)`` between the command u and the current i
whose force Kf i acts), ``encoder_noise`` (white noise on the measured positions, before
the quantiser) and a structural mode per axis (``mode_frequency``, ``mode_damping``,
``mode_mass_fraction``): the axis mass M splits into a motor side (1 - mu) M, which takes
every force above, and the measured part mu M that the encoder reads, joined by
``k = w^2 mu (1 - mu) M`` and ``c = 2 zeta w mu (1 - mu) M``, so that w is the mode's
natural frequency. On Y the motor side keeps the cos T of the equation above (with its
mass (1 - mu) me); the link acts along the guide, without cos T (a choice: T is the
small skew angle, so cos T differs from 1 only in second order).
The RK4 substeps resolve a mode above Nyquist (500 Hz at 1 kHz); w h <= 1 is required.
The state then carries the modes' deflections, the actual currents and the delay line
(layout: :mod:`gantry_sim.kernels`); :attr:`GantryPlant.state` stays the six rigid (with
a mode, motor-side) states, and the envelope checks the command as received and the
motor-side positions.

The arithmetic is written once, in the compiled kernels of :mod:`gantry_sim.kernels`
(``GANTRY_JIT=0`` runs them as plain Python); this module holds the parameters, the
per-sample API of the node and of the offline loop; :mod:`gantry_sim.draws` the seeded
non-repeating force and encoder noise (drawn with numpy, at reset).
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
from gantry_sim.draws import encoder_noise_draws, non_repeating_force

State = tuple[float, float, float, float, float, float]
Triple = tuple[float, float, float]

MAX_DELAY = 100
"""The longest command delay, samples."""
MODE_STEP_LIMIT = 1.0
"""The largest w h of a mode per RK4 substep h: RK4 is stable to |w h| < 2.8 on the
imaginary axis; its phase error, (w h)^5 / 120 a substep, is 8e-3 rad there at most."""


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
    command_delay: int = param(
        'Dead time: the command of sample k acts from sample k + d (zero before), as a '
        'loop closed over a fieldbus; 0 = none', 'samples', low=0, high=MAX_DELAY)
    amplifier_bandwidth: float = param(
        "Bandwidth f of each axis's current loop, di/dt = 2 pi f (u - i): the drive's lag "
        'from commanded to actual current; 0 = ideal current source', 'Hz', low=0.0,
        high=1e7)
    encoder_noise: float = param(
        'Std. dev. of white noise on each measured position, added before the quantiser '
        '(the read head\'s electronic noise), seeded per trial; 0 = off', 'm', low=0.0,
        high=1e-3)
    mode_frequency: tuple[float, ...] = param(
        'Natural frequency f of a structural mode of (X1, X2, Y) between the motor and '
        'the measured carriage (non-collocated); 0 = rigid axis', 'Hz', low=0.0,
        high=1e5, length=3)
    mode_damping: tuple[float, ...] = param(
        'Damping ratio zeta of each structural mode of (X1, X2, Y)', '', low=0.0,
        high=1.0, length=3)
    mode_mass_fraction: tuple[float, ...] = param(
        'Share mu of the axis mass on the measured side of each mode of (X1, X2, Y); in '
        '(0, 1) when the mode is on', '', low=0.0, high=1.0, length=3)

    def __post_init__(self) -> None:
        """Validate every field, and each mode that is on."""
        validate_fields(self, 'plant')
        for j, (f, mu) in enumerate(zip(self.mode_frequency, self.mode_mass_fraction)):
            if f != 0.0 and not 0.0 < mu < 1.0:
                raise ConfigError(
                    f'plant.mode_mass_fraction[{j}] = {mu!r}: must be in (0, 1) while '
                    f'plant.mode_frequency[{j}] = {f!r} Hz is on')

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


def check_modes(params: PlantParams, sample_time: float) -> None:
    """Refuse a mode that the RK4 substep h = Ts / substeps does not resolve."""
    h = sample_time / params.substeps
    for j, f in enumerate(params.mode_frequency):
        if 2.0 * math.pi * f * h > MODE_STEP_LIMIT:
            needed = math.ceil(2.0 * math.pi * f * sample_time / MODE_STEP_LIMIT)
            raise ConfigError(
                f'plant.mode_frequency[{j}] = {f!r} Hz: 2 pi f h = {2.0 * math.pi * f * h:.3g}'
                f' > {MODE_STEP_LIMIT} with the RK4 substep h = Ts / plant.substeps = {h!r} s;'
                f' raise plant.substeps to at least {needed}')


def rhs_constants(params: PlantParams) -> list[float]:
    """Return rhs()'s constants, pp[:RHS_LEN]; with a mode, the motor side's masses."""
    masses = [params.mass_x1, params.mass_x2, params.m_e]
    for j, (f, mu) in enumerate(zip(params.mode_frequency, params.mode_mass_fraction)):
        if f != 0.0:  # the motor side takes the forces; the measured part hangs on it
            masses[j] = (1.0 - mu) * masses[j]
    pp = np.zeros(kernels.RHS_LEN)
    pp[kernels.PP_INV_M1] = 1.0 / masses[0]
    pp[kernels.PP_INV_M2] = 1.0 / masses[1]
    pp[kernels.PP_INV_ME] = 1.0 / masses[2]
    pp[kernels.PP_G1] = params.gamma_1
    pp[kernels.PP_G2] = params.gamma_2
    pp[kernels.PP_GE_OVER_ME] = params.gamma_e / masses[2]
    # The flexure force on X1 is kv_x1 * (y1 - y2); X2 gets the opposite.
    pp[kernels.PP_KV_X1] = -params.k_v if params.flexure_sign == 'restoring' else params.k_v
    pp[kernels.PP_INV_L] = 1.0 / params.cross_arm_length
    pp[kernels.PP_FC1:kernels.PP_FCY + 1] = params.coulomb_friction
    pp[kernels.PP_AMP1:kernels.PP_AMPY + 1] = params.cogging_amplitude
    pp[kernels.PP_INV_VS] = 1.0 / params.friction_velocity
    pp[kernels.PP_WAVE] = 2.0 * math.pi / params.cogging_period
    return pp.tolist()


def plant_kernel_params(params: PlantParams, sample_time: float) -> np.ndarray:
    """
    Return the kernels' parameter array ``pp`` (layout: :mod:`gantry_sim.kernels`).

    The derived constants (inverse masses, ``Ge / me``, the signed flexure coefficient,
    ``1 / L``, ``1 / vs``, ``2 pi / p``, the amplifier's decay over a substep, the modes'
    coefficients) are computed here, once per plant.
    """
    check_modes(params, sample_time)
    pp = np.zeros(kernels.PLANT_LEN)
    pp[:kernels.RHS_LEN] = rhs_constants(params)
    pp[kernels.PP_KF] = params.k_f
    pp[kernels.PP_TS] = sample_time
    pp[kernels.PP_SUBSTEPS] = params.substeps
    pp[kernels.PP_ENC_Q] = params.encoder_resolution
    pp[kernels.PP_TRAVEL] = params.travel_limit
    pp[kernels.PP_CURRENT] = params.current_limit
    pp[kernels.PP_DELAY] = params.command_delay
    pp[kernels.PP_ENC_NOISE] = params.encoder_noise
    if params.amplifier_bandwidth != 0.0:
        wc = 2.0 * math.pi * params.amplifier_bandwidth
        wch = wc * (sample_time / params.substeps)
        pp[kernels.PP_AMP_WC] = wc
        pp[kernels.PP_AMP_DECAY] = math.exp(-wch)
        pp[kernels.PP_AMP_MEAN] = -math.expm1(-wch) / wch
    for j, (f, zeta, mu) in enumerate(zip(params.mode_frequency, params.mode_damping,
                                          params.mode_mass_fraction)):
        if f != 0.0:
            w = 2.0 * math.pi * f
            pp[kernels.PP_MODE_W2 + j] = w * w
            pp[kernels.PP_MODE_2ZW + j] = 2.0 * zeta * w
            pp[kernels.PP_MODE_MU + j] = mu
    flexible = params.amplifier_bandwidth != 0.0 or any(params.mode_frequency)
    pp[kernels.PP_FLEXIBLE] = 1.0 if flexible else 0.0
    return pp


def state_length(params: PlantParams) -> int:
    """Return the length of the plant's state (layout: :mod:`gantry_sim.kernels`)."""
    return kernels.STATE_LEN + 3 * params.command_delay


Rhs = Callable[..., State]
"""``rhs(y1, y2, yy, v1, v2, vy, f1, f2, fy) -> x'``: scalars in, a 6-tuple out."""


def make_rhs(params: PlantParams) -> Rhs:
    """
    Return the right-hand side ``x' = f(x, F)`` with the constants of ``params`` bound.

    ``F`` is the total input force per axis in N (``Kf u`` plus any external force). It
    calls :func:`gantry_sim.kernels.rhs`, the one implementation of the equations.
    """
    constants = tuple(rhs_constants(params))
    kernel = kernels.rhs

    def rhs(y1: float, y2: float, yy: float, v1: float, v2: float, vy: float,
            f1: float, f2: float, fy: float) -> State:
        return kernel(float(y1), float(y2), float(yy), float(v1), float(v2), float(vy),
                      float(f1), float(f2), float(fy), *constants)

    return rhs


def derivatives(x: State, force: Triple, params: PlantParams) -> State:
    """Return ``x'`` for state x and input forces (N)."""
    return make_rhs(params)(*x, *force)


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
        self._x = np.zeros(state_length(params))
        self._last_pos = np.zeros(3)
        self._pos = np.zeros(3)
        self._vel = np.zeros(3)
        self.applied_force: Triple = (0.0, 0.0, 0.0)
        self.sample = 0
        # The non-repeating force and the encoder noise of the current trial, (N, 3), or None.
        self.extra_force: np.ndarray | None = None
        self.encoder_noise: np.ndarray | None = None
        self._no_noise = np.zeros(3)
        kernels.warm_up(self.kernel_params)

    @property
    def state(self) -> State:
        """Return the rigid states ``(y1, y2, yy, v1, v2, vy)`` (with a mode, motor side)."""
        return tuple(self._x[:6].tolist())

    @state.setter
    def state(self, value: Sequence[float]) -> None:
        """Set the rigid state (six floats); the rest of the full state is left as it is."""
        self._x[:6] = value

    @property
    def full_state(self) -> np.ndarray:
        """Return a copy of the whole state: modes, currents, delay line too (kernels)."""
        return self._x.copy()

    @full_state.setter
    def full_state(self, value: np.ndarray) -> None:
        """Set the whole state (:func:`state_length` floats)."""
        self._x[:] = value

    def _noise(self) -> np.ndarray:
        """Return the encoder noise of the current sample (zeros when off)."""
        noise = self.encoder_noise
        return self._no_noise if noise is None else noise[self.sample]

    def reset(self, trial: int) -> None:
        """Return to the initial state (all zeros) for trial number ``trial`` (from 1)."""
        self._x[:] = 0.0
        self.applied_force = (0.0, 0.0, 0.0)
        self.sample = 0
        self.extra_force = non_repeating_force(self.params, self.timing, trial)
        self.encoder_noise = encoder_noise_draws(self.params, self.timing, trial)
        self._last_pos[:] = 0.0

    def measure(self) -> Measurement:
        """
        Return the sensor reading of the current sample.

        The positions are the measured parts' (with a mode), plus the sample's encoder
        noise, rounded to the encoder quantum q; with noise or q the velocity is the
        backward difference of the measured positions, as a drive would estimate.
        """
        kernels.measure(self.kernel_params, self._x, self._last_pos, self._noise(),
                        self._pos, self._vel)
        return Measurement(tuple(self._pos.tolist()), tuple(self._vel.tolist()))

    def envelope_violation(self, current: Sequence[float] | None = None) -> str | None:
        """
        Return why the state or the commands leave the safety envelope, or None.

        Checked before each step (the commands as received, before any delay) and after it
        (the motor-side positions); a violation trips the trial to the safe state: zero force.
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
        """
        Take the currents u(k) (A), apply them over one period, advance to sample k + 1.

        With a command delay d the plant applies u(k - d) (zero for k < d): on the wall
        clock, u(k) is the command it took at the deadline (the newest, or the one held).
        """
        u1, u2, uy = float(current[0]), float(current[1]), float(current[2])
        extra = self.extra_force
        if extra is None:
            force = kernels.plant_step(self.kernel_params, self._x, self._last_pos,
                                       self._noise(), u1, u2, uy, 0.0, 0.0, 0.0, False)
        else:
            e1, e2, ey = extra[self.sample].tolist()
            force = kernels.plant_step(self.kernel_params, self._x, self._last_pos,
                                       self._noise(), u1, u2, uy, e1, e2, ey, True)
        self.applied_force = force
        self.sample += 1
