"""
The plant's limits: command delay, current amplifier, encoder noise, structural modes.

Each is checked against a computation written here independently of the kernels: shifted
commands for the delay, the closed-form step response for the amplifier, numpy's own
draws for the noise and ``scipy.linalg.expm`` of the two-mass system for a mode.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.linalg import expm

from gantry_common.spec import ConfigError
from gantry_common.timing import Timing
from gantry_sim import kernels
from gantry_sim.draws import encoder_noise_draws, non_repeating_force
from gantry_sim.plant import GantryPlant, PlantParams, plant_kernel_params
from gantry_sim.session import safe_step
from ilc_core.scenario_file import load_scenario

SCENARIO = load_scenario()
PLANT = SCENARIO.plant
TS = SCENARIO.timing.sample_time
SHORT = Timing(sample_time=TS, samples_per_trial=300)
LINEAR = dataclasses.replace(
    PLANT, k_v=0.0, coulomb_friction=(0.0, 0.0, 0.0), cogging_amplitude=(0.0, 0.0, 0.0))
"""No flexure, friction or cogging: each axis is M y'' = Kf i - G y'."""
MODES = {'mode_frequency': (400.0, 350.0, 300.0), 'mode_damping': (0.02, 0.03, 0.05),
         'mode_mass_fraction': (0.3, 0.2, 0.4)}
ALL_ON = dataclasses.replace(PLANT, command_delay=2, amplifier_bandwidth=2000.0,
                             encoder_noise=1.6e-9, encoder_resolution=2.5e-9,
                             random_force_std=0.5, **MODES)


def commands(n: int, seed: int = 3) -> np.ndarray:
    """Return n random commands (A) of the three axes."""
    return np.random.default_rng(seed).uniform(-1.0, 1.0, size=(n, 3))


def run(params: PlantParams, timing: Timing, currents: np.ndarray, trial: int = 1) -> dict:
    """Step a reset plant through ``currents``; return what it measured, applied and was."""
    plant = GantryPlant(params, timing)
    plant.reset(trial)
    rows = {'position': [], 'velocity': [], 'force': [], 'state': []}
    for current in currents.tolist():
        meas = plant.measure()
        rows['position'].append(meas.position)
        rows['velocity'].append(meas.velocity)
        plant.step(current)
        rows['force'].append(plant.applied_force)
        rows['state'].append(plant.state)
    return {key: np.array(value) for key, value in rows.items()}


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Return whether two float arrays are equal bit for bit."""
    return a.shape == b.shape and a.tobytes() == b.tobytes()


# --- off by default: today's path ---------------------------------------------------------

def test_the_flexible_period_with_every_option_off_is_rk4_period():
    """Forced through flexible_period, the default plant gives rk4_period's bits."""
    pp = plant_kernel_params(PLANT, TS)
    assert pp[kernels.PP_FLEXIBLE] == 0.0 and not pp[kernels.PP_DELAY:].any()
    x_default = np.zeros(kernels.STATE_LEN)
    x_default[:6] = (1e-3, -2e-3, 5e-3, 0.02, -0.01, 0.03)
    x_flexible = x_default.copy()
    for u in commands(200).tolist():
        f = [PLANT.k_f * c for c in u]
        kernels.rk4_period(pp, x_default, *f)
        kernels.flexible_period(pp, x_flexible, *u, 0.0, 0.0, 0.0, False)
    assert same_bits(x_flexible, x_default)


# --- command delay ----------------------------------------------------------------------

@pytest.mark.parametrize('base', [PLANT, dataclasses.replace(ALL_ON, command_delay=0)],
                         ids=['default', 'other limits on'])
@pytest.mark.parametrize('delay', [1, 3])
def test_a_delay_is_the_plant_fed_shifted_commands(base, delay):
    """Delay d equals, bit for bit, the undelayed plant fed u(k - d) (zeros first)."""
    currents = commands(SHORT.samples_per_trial)
    shifted = np.vstack([np.zeros((delay, 3)), currents[:-delay]])
    delayed = run(dataclasses.replace(base, command_delay=delay), SHORT, currents)
    undelayed = run(base, SHORT, shifted)
    for key in delayed:
        assert same_bits(delayed[key], undelayed[key]), key
    assert not same_bits(delayed['position'], run(base, SHORT, currents)['position'])


def test_the_envelope_checks_the_command_as_received():
    """A command beyond the limit trips when it comes, not when its delay lets it act."""
    plant = GantryPlant(dataclasses.replace(PLANT, command_delay=5), SHORT)
    plant.reset(1)
    assert safe_step(plant, (0.1, 0.1, 0.1)) is None
    assert safe_step(plant, (11.0, 0.0, 0.0)).startswith('current limit: x1 commanded 11.0')


# --- current amplifier ------------------------------------------------------------------

def step_response(force: float, mass: float, damping: float, wc: float, t: np.ndarray):
    """
    Return y(t) of m y'' + G y' = F (1 - exp(-wc t)) from rest: the closed form.

    With tau = m / G and C = -(F / m) / (1 / tau - wc):
    y = (F / G)(t - tau (1 - e^(-t/tau))) + C ((1 - e^(-wc t)) / wc - tau (1 - e^(-t/tau))).
    """
    tau = mass / damping
    c = -(force / mass) / (1.0 / tau - wc)
    rigid = force / damping * (t - tau * (1.0 - np.exp(-t / tau)))
    return rigid + c * ((1.0 - np.exp(-wc * t)) / wc - tau * (1.0 - np.exp(-t / tau)))


@pytest.mark.parametrize('axis', [0, 1, 2])
def test_a_current_step_through_the_amplifier_is_the_closed_form(axis):
    """
    The response to a unit current step matches the closed form of the lagged current.

    RK4 itself is far below the tolerance here (decay rates times h are below 0.04); what
    remains is holding the substep's mean current, whose ramp within the substep shifts
    the position by at most Kf h^2 / (12 m) per unit current: the bound allows twice that.
    """
    bandwidth = 50.0
    params = dataclasses.replace(LINEAR, amplifier_bandwidth=bandwidth)
    unit = np.zeros(3)
    unit[axis] = 1.0
    currents = np.tile(unit, (SHORT.samples_per_trial, 1))
    got = run(params, SHORT, currents)['state'][:, axis]
    mass = (params.mass_x1, params.mass_x2, params.m_e)[axis]
    damping = (params.gamma_1, params.gamma_2, params.gamma_e)[axis]
    wc = 2.0 * math.pi * bandwidth
    t = TS * np.arange(1, SHORT.samples_per_trial + 1)
    want = step_response(params.k_f, mass, damping, wc, t)
    h = TS / params.substeps
    bound = params.k_f * h * h / (6.0 * mass)
    assert np.max(np.abs(got - want)) <= bound
    ideal = run(LINEAR, SHORT, currents)['state'][:, axis]
    assert np.max(np.abs(ideal - want)) > 1e4 * bound  # the lag is really there


def test_the_amplifier_state_and_the_applied_force_are_the_actual_current():
    """i(t) = 1 - exp(-wc t) at every sample; the applied force is Kf times its mean."""
    bandwidth = 300.0
    params = dataclasses.replace(LINEAR, amplifier_bandwidth=bandwidth)
    plant = GantryPlant(params, SHORT)
    plant.reset(1)
    wc = 2.0 * math.pi * bandwidth
    for k in range(50):
        plant.step((1.0, 0.5, -1.0))
        lag = math.exp(-wc * (k + 1) * TS)
        assert plant.full_state[kernels.X_CURRENT] == pytest.approx(1.0 - lag, rel=1e-12)
        mean = 1.0 - (math.exp(-wc * k * TS) - lag) / (wc * TS)
        assert plant.applied_force[0] == pytest.approx(params.k_f * mean, rel=1e-12)
        assert plant.applied_force[2] == pytest.approx(-params.k_f * mean, rel=1e-12)


def test_a_fast_amplifier_approaches_the_ideal_current_source():
    """The position lag behind the ideal plant tends to Kf u / (G wc): 0 as wc grows."""
    currents = np.tile((1.0, 1.0, 1.0), (SHORT.samples_per_trial, 1))
    ideal = run(LINEAR, SHORT, currents)['state'][-1, 0]
    for bandwidth in (100.0, 1e3, 1e6):
        wc = 2.0 * math.pi * bandwidth
        params = dataclasses.replace(LINEAR, amplifier_bandwidth=bandwidth)
        lag = ideal - run(params, SHORT, currents)['state'][-1, 0]
        assert lag == pytest.approx(LINEAR.k_f / (LINEAR.gamma_1 * wc), rel=0.01)
    assert abs(lag) < 1e-6 * abs(ideal)


# --- encoder noise ----------------------------------------------------------------------

NOISE = dataclasses.replace(PLANT, encoder_noise=2e-9, random_seed=11)


def test_encoder_noise_is_seeded_per_trial_and_has_its_std():
    """Same (seed, trial): same draws; another trial or seed: others; std and mean hold."""
    a = encoder_noise_draws(NOISE, SCENARIO.timing, 2)
    assert a.shape == (SCENARIO.timing.samples_per_trial, 3)
    assert same_bits(a, encoder_noise_draws(NOISE, SCENARIO.timing, 2))
    assert not np.allclose(a, encoder_noise_draws(NOISE, SCENARIO.timing, 3))
    other = dataclasses.replace(NOISE, random_seed=12)
    assert not np.allclose(a, encoder_noise_draws(other, SCENARIO.timing, 2))
    # 4500 draws: the sample std's own std is 1.05 %, 5 % is beyond 4.7 sigma; the mean's
    # std is 2e-9 / sqrt(4500) = 3e-11.
    assert np.std(a) == pytest.approx(2e-9, rel=0.05)
    assert abs(np.mean(a)) < 1.5e-10
    assert encoder_noise_draws(PLANT, SCENARIO.timing, 1) is None
    with pytest.raises(ConfigError, match='trial'):
        encoder_noise_draws(NOISE, SCENARIO.timing, 0)


def test_encoder_noise_is_a_stream_apart_from_the_non_repeating_force():
    """Turning the force on leaves the noise alone; the two streams are uncorrelated."""
    both = dataclasses.replace(NOISE, random_force_std=0.5)
    noise = encoder_noise_draws(NOISE, SCENARIO.timing, 4)
    assert same_bits(encoder_noise_draws(both, SCENARIO.timing, 4), noise)
    force = non_repeating_force(both, SCENARIO.timing, 4)
    correlation = np.corrcoef(noise.ravel(), force.ravel())[0, 1]
    assert abs(correlation) < 4.0 / math.sqrt(noise.size)  # 4 sigma of independent draws


def test_the_noisy_encoder_reads_position_plus_noise_and_differences_it():
    """Measured = true + the trial's draw (then quantised); velocity = backward difference."""
    for quantum in (0.0, 1e-9):
        params = dataclasses.replace(NOISE, encoder_resolution=quantum)
        noise = encoder_noise_draws(params, SHORT, 1)
        plant = GantryPlant(params, SHORT)
        plant.reset(1)
        previous = np.zeros(3)
        for k in range(SHORT.samples_per_trial):
            meas = plant.measure()
            want = np.array(plant.state[:3]) + noise[k]
            if quantum:
                want = np.array([round(p / quantum) * quantum for p in want])
            assert np.array_equal(meas.position, want)
            assert np.array_equal(meas.velocity, (want - previous) / TS)
            previous = want
            plant.step((0.2, 0.25, -0.3))


# --- structural modes -------------------------------------------------------------------

def two_mass_system(params: PlantParams, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (A, B) of the linear two-mass axis, state (y_motor, y_meas, v_motor, v_meas).

    ``(1 - mu) M y_m'' = F - G y_m' + k (y_b - y_m) + c (y_b' - y_m')`` and
    ``mu M y_b'' = -k (y_b - y_m) - c (y_b' - y_m')``, k = w^2 mu (1 - mu) M and
    c = 2 zeta w mu (1 - mu) M; B is the input of F (N).
    """
    mass = (params.mass_x1, params.mass_x2, params.m_e)[axis]
    damping = (params.gamma_1, params.gamma_2, params.gamma_e)[axis]
    w = 2.0 * math.pi * params.mode_frequency[axis]
    zeta, mu = params.mode_damping[axis], params.mode_mass_fraction[axis]
    motor, measured = (1.0 - mu) * mass, mu * mass
    k = w * w * mu * (1.0 - mu) * mass
    c = 2.0 * zeta * w * mu * (1.0 - mu) * mass
    a = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0],
                  [-k / motor, k / motor, -(damping + c) / motor, c / motor],
                  [k / measured, -k / measured, c / measured, -c / measured]])
    return a, np.array([0.0, 0.0, 1.0 / motor, 0.0])


def exact_response(a: np.ndarray, b: np.ndarray, z0: np.ndarray, force: float,
                   ts: float, n: int) -> np.ndarray:
    """Return z(k Ts), k = 0..n-1, under a constant force: expm of the augmented system."""
    augmented = np.zeros((5, 5))
    augmented[:4, :4] = a
    augmented[:4, 4] = b * force
    step = expm(augmented * ts)
    z = np.append(z0, 1.0)
    out = []
    for _ in range(n):
        out.append(z[:4])
        z = step @ z
    return np.array(out)


def mode_run(params: PlantParams, axis: int, current: float, deflection: float, n: int):
    """Return the (motor, measured) positions of ``axis`` at k = 0..n-1 from a deflection."""
    plant = GantryPlant(params, Timing(sample_time=TS, samples_per_trial=n))
    plant.reset(1)
    state = plant.full_state
    state[kernels.X_Q + axis] = deflection
    plant.full_state = state
    drive = np.zeros(3)
    drive[axis] = current
    rows = []
    for _ in range(n):
        rows.append((plant.state[axis], plant.measure().position[axis]))
        plant.step(drive)
    return np.array(rows)


@pytest.mark.parametrize('axis', [0, 1, 2])
@pytest.mark.parametrize('current, deflection', [(0.0, 1e-6), (0.5, 0.0)],
                         ids=['free', 'forced'])
def test_a_mode_is_the_two_mass_system(axis, current, deflection):
    """
    Free and forced responses match expm of the two-mass system; the error is RK4's.

    RK4's global error goes as h^4: halving h (twice the substeps) must cut it by about
    16. Its phase error is (w h)^5 / 120 a substep, and the mode rings for about
    1 / (zeta w), i.e. 1 / (zeta w h) substeps: relative to the mode's motion the error
    stays below (w h)^4 / (120 zeta) (1.7e-3 at 400 Hz, zeta 0.02, 10 substeps).
    """
    n = 300
    errors = []
    for substeps in (10, 20):
        params = dataclasses.replace(LINEAR, substeps=substeps, **MODES)
        got = mode_run(params, axis, current, deflection, n)
        a, b = two_mass_system(params, axis)
        z0 = np.array([0.0, deflection, 0.0, 0.0])
        want = exact_response(a, b, z0, params.k_f * current, TS, n)[:, :2]
        deflection_swing = np.max(np.abs(want[:, 1] - want[:, 0]))
        errors.append(np.max(np.abs(got - want)) / deflection_swing)
    wh = 2.0 * math.pi * MODES['mode_frequency'][axis] * TS / 10
    assert errors[0] < wh ** 4 / (120.0 * MODES['mode_damping'][axis])
    assert 10.0 < errors[0] / errors[1] < 22.0


def test_the_measured_part_rings_at_the_mode_frequency():
    """The free response's spectrum peaks at f, within the resolution of the record."""
    n = 2000
    params = dataclasses.replace(LINEAR, mode_frequency=(0.0, 0.0, 330.0),
                                 mode_damping=(0.0, 0.0, 0.005),
                                 mode_mass_fraction=(0.0, 0.0, 0.25))
    measured = mode_run(params, 2, 0.0, 1e-6, n)[:, 1]
    spectrum = np.abs(np.fft.rfft(measured - measured.mean()))
    frequency = np.fft.rfftfreq(n, TS)
    peak = frequency[np.argmax(spectrum)]
    assert abs(peak - 330.0) <= 1.0 / (n * TS)  # one bin, 0.5 Hz


def test_a_light_or_stiff_mode_approaches_the_rigid_plant():
    """
    Off: the rigid plant's bits. mu -> 0: the motor side is the rigid plant (its gap goes
    as mu); w -> infinity: the measured part is too (its deflection falls as 1 / w^2 or
    faster).
    """
    currents = commands(SHORT.samples_per_trial)
    rigid = run(LINEAR, SHORT, currents)
    off = dataclasses.replace(LINEAR, mode_damping=(0.02, 0.02, 0.02),
                              mode_mass_fraction=(0.5, 0.5, 0.5))
    assert same_bits(run(off, SHORT, currents)['position'], rigid['position'])

    def gap(frequency: float, mu: float, key: str) -> float:
        light = dataclasses.replace(LINEAR, mode_frequency=(frequency,) * 3,
                                    mode_damping=(0.02,) * 3, mode_mass_fraction=(mu,) * 3)
        return float(np.max(np.abs(run(light, SHORT, currents)[key] - rigid[key])))

    assert gap(300.0, 1e-4, 'state') < 0.02 * gap(300.0, 1e-2, 'state')
    assert gap(1000.0, 0.3, 'position') < 0.02 * gap(100.0, 0.3, 'position')


# --- validation -------------------------------------------------------------------------

@pytest.mark.parametrize('changes, name', [
    ({'command_delay': -1}, 'plant.command_delay'),
    ({'command_delay': 101}, 'plant.command_delay'),
    ({'command_delay': 1.5}, 'plant.command_delay'),
    ({'amplifier_bandwidth': -1.0}, 'plant.amplifier_bandwidth'),
    ({'amplifier_bandwidth': math.inf}, 'plant.amplifier_bandwidth'),
    ({'encoder_noise': -1e-9}, 'plant.encoder_noise'),
    ({'mode_frequency': (300.0, 0.0)}, 'plant.mode_frequency'),
    ({'mode_frequency': (-1.0, 0.0, 0.0)}, r'plant.mode_frequency\[0\]'),
    ({'mode_damping': (0.0, 0.0, 2.0)}, r'plant.mode_damping\[2\]'),
    ({'mode_mass_fraction': (0.0, 1.5, 0.0)}, r'plant.mode_mass_fraction\[1\]'),
    ({'mode_frequency': (0.0, 300.0, 0.0)}, r'plant.mode_mass_fraction\[1\] = 0.0'),
    ({'mode_frequency': (300.0, 0.0, 0.0), 'mode_mass_fraction': (1.0, 0.0, 0.0)},
     r'plant.mode_mass_fraction\[0\] = 1.0'),
])
def test_bad_limits_name_their_parameter(changes, name):
    """A value out of range, of the wrong type or length is a ConfigError naming it."""
    with pytest.raises(ConfigError, match=name):
        dataclasses.replace(PLANT, **changes)


def test_a_mode_the_substeps_do_not_resolve_is_refused_with_the_fix():
    """2 pi f h > 1 is refused, by the scenario and by the plant, naming plant.substeps."""
    fast = ['plant.mode_frequency:=[0.0, 0.0, 1600.0]', 'plant.mode_mass_fraction:=[0, 0, 0.5]']
    with pytest.raises(ConfigError, match=r'plant.mode_frequency\[2\] = 1600.0 Hz.*'
                                          r'raise plant.substeps to at least 11'):
        load_scenario(overrides=fast)
    params = dataclasses.replace(PLANT, mode_frequency=(0.0, 0.0, 1600.0),
                                 mode_mass_fraction=(0.0, 0.0, 0.5))
    with pytest.raises(ConfigError, match='plant.substeps'):
        GantryPlant(params, SHORT)
    assert load_scenario(overrides=fast + ['plant.substeps:=11']).plant.substeps == 11
    assert load_scenario(overrides=['plant.mode_frequency:=[0.0, 0.0, 1591.0]',
                                    'plant.mode_mass_fraction:=[0, 0, 0.5]'])
