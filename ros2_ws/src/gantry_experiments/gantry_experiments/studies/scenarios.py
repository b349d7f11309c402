"""
The scenarios of the studies: perturbed plants, the matrix's set, the Monte Carlo draws.

Every scenario keeps the controller gains (and the learning options) of its base and
changes only the plant: :data:`PERTURBATIONS` (the robustness sweep's named changes),
:data:`LIMIT_SCENARIOS` (the limits of a real stage: delay, current loop, encoder noise,
structural modes), :data:`MATRIX_SCENARIOS` (those of the comparison matrix), and
:func:`draw_plants`, the Monte Carlo's random factors (see
:mod:`gantry_experiments.studies.montecarlo`), with :func:`draw_limits` for the limits,
applied by :func:`monte_carlo_scenario`.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from gantry_sim.plant import PlantParams
from ilc_core.scenario import Scenario


def _scale(names: Sequence[str], factor: float) -> Callable[[PlantParams], dict[str, Any]]:
    def change(p: PlantParams) -> dict[str, Any]:
        return {n: getattr(p, n) * factor for n in names}
    return change


MASSES = ('m_e', 'm_c', 'm_1', 'm_2')
DAMPING = ('gamma_1', 'gamma_2', 'gamma_e')

PERTURBATIONS: dict[str, Callable[[PlantParams], dict[str, Any]]] = {
    'nominal': lambda p: {},
    'mass_x0.7': _scale(MASSES, 0.7),
    'mass_x1.3': _scale(MASSES, 1.3),
    'damping_x0.7': _scale(DAMPING, 0.7),
    'damping_x1.3': _scale(DAMPING, 1.3),
    'k_v_x0.5': _scale(('k_v',), 0.5),
    'k_v_x2': _scale(('k_v',), 2.0),
    'friction_x0.5': lambda p: {'coulomb_friction': tuple(0.5 * f for f in p.coulomb_friction)},
    'friction_x2': lambda p: {'coulomb_friction': tuple(2.0 * f for f in p.coulomb_friction)},
    'random_force_1N': lambda p: {'random_force_std': 1.0},
    'encoder_1um': lambda p: {'encoder_resolution': 1e-6},
    'flexure_literal': lambda p: {'flexure_sign': 'literal'},
}
"""Scenario name -> the plant fields it changes (gains untouched)."""

MODE_DAMPING = 0.02
"""Damping ratio of the structural modes of the matrix (first modes: 0.01-0.05)."""
MODE_MASS_FRACTION = 0.2
"""Fraction of each axis's mass on the measured side of its structural mode."""
MODE_NEAR_PID = 50.0
"""Hz: a mode near the bandwidth of the PID (30 Hz as designed, 44 Hz as tuned before)."""
MODE_ABOVE_PID = 300.0
"""Hz: a mode a decade above the designed PID's 30 Hz bandwidth."""
ENCODER_NOISE = 1e-8
"""m RMS: white encoder noise of the matrix (a VIONiC-class reading has about 1.6 nm)."""


def mode_change(frequency: float) -> dict[str, Any]:
    """Return the plant fields of one structural mode at ``frequency`` Hz on every axis."""
    return {'mode_frequency': (frequency,) * 3, 'mode_damping': (MODE_DAMPING,) * 3,
            'mode_mass_fraction': (MODE_MASS_FRACTION,) * 3}


REALISTIC = {'command_delay': 1, 'amplifier_bandwidth': 2000.0,
             'encoder_noise': ENCODER_NOISE, **mode_change(MODE_ABOVE_PID)}
"""One sample of delay, a 2 kHz current loop, 10 nm of noise and a mode at 300 Hz."""

LIMIT_SCENARIOS: dict[str, dict[str, Any]] = {
    'delay_1': {'command_delay': 1},
    'delay_2': {'command_delay': 2},
    'current_loop_1kHz': {'amplifier_bandwidth': 1000.0},
    'current_loop_2kHz': {'amplifier_bandwidth': 2000.0},
    'encoder_noise_10nm': {'encoder_noise': ENCODER_NOISE},
    'mode_300Hz': mode_change(MODE_ABOVE_PID),
    'mode_50Hz': mode_change(MODE_NEAR_PID),
    'delay_1_loop_2kHz': {'command_delay': 1, 'amplifier_bandwidth': 2000.0},
    'realistic': REALISTIC,
    'realistic_mode_50Hz': {**REALISTIC, **mode_change(MODE_NEAR_PID)},
    'realistic_delay_2': {**REALISTIC, 'command_delay': 2, 'amplifier_bandwidth': 1000.0},
}
"""Scenario name -> the plant limits it switches on (every one is off in the nominal plant)."""

FRICTION_AXES = ('friction_x1', 'friction_x2', 'friction_y')
"""The Monte Carlo names of the factors of ``coulomb_friction`` (X1, X2, Y)."""


def with_plant(base: Scenario, change: Mapping[str, Any]) -> Scenario:
    """Return ``base`` with the plant fields of ``change`` replaced (gains untouched)."""
    return dataclasses.replace(base, plant=dataclasses.replace(base.plant, **change))


def sweep_scenarios(base: Scenario) -> dict[str, Scenario]:
    """Return every sweep scenario, built from ``base`` with only the plant changed."""
    return {name: with_plant(base, change(base.plant)) for name, change in PERTURBATIONS.items()}


def named_scenarios(base: Scenario) -> dict[str, Scenario]:
    """Return every named scenario: the sweep's, then those of :data:`LIMIT_SCENARIOS`."""
    return {**sweep_scenarios(base),
            **{name: with_plant(base, change) for name, change in LIMIT_SCENARIOS.items()}}


def monte_carlo_scenario(base: Scenario, draw: Mapping[str, float]) -> Scenario:
    """Return ``base`` with its plant scaled by one draw of :func:`draw_plants`."""
    p = base.plant
    change: dict[str, Any] = {}
    for name in MASSES + DAMPING + ('k_v',):
        change.update(_scale((name,), draw[name])(p))
    change['coulomb_friction'] = tuple(draw[a] * f
                                       for a, f in zip(FRICTION_AXES, p.coulomb_friction))
    change['random_force_std'] = draw['random_force_std']
    if 'command_delay' in draw:
        change['command_delay'] = int(draw['command_delay'])
        change['amplifier_bandwidth'] = draw['amplifier_bandwidth']
        change['encoder_noise'] = draw['encoder_noise']
        for name in ('mode_frequency', 'mode_damping', 'mode_mass_fraction'):
            change[name] = (draw[name],) * 3  # one mode, the same on every axis
    return with_plant(base, change)


MODEL_SCENARIOS = ('nominal', 'mass_x0.7', 'mass_x1.3', 'damping_x0.7', 'damping_x1.3',
                   'k_v_x0.5', 'k_v_x2', 'friction_x0.5', 'friction_x2', 'encoder_1um',
                   'random_force_1N')
"""The ideal-plant scenarios of the matrix (gantry-sweep's but the unstable literal flexure)."""
MISMATCH_SCENARIOS = MODEL_SCENARIOS[1:]
"""The matrix's ideal-plant scenarios whose plant differs from the nominal one."""
REALISTIC_SCENARIOS = tuple(LIMIT_SCENARIOS)
"""The matrix's scenarios with the limits of a real stage (the nominal plant otherwise)."""
MATRIX_SCENARIOS = MODEL_SCENARIOS + REALISTIC_SCENARIOS
"""Every scenario of the comparison matrix."""

SPREAD = 0.3
"""Masses and dampings are scaled by U(1 - SPREAD, 1 + SPREAD)."""
LOG_RANGE = (0.5, 2.0)
"""Kv and the friction forces are scaled by a log-uniform factor in this range."""
FORCE_STD_MAX = 1.0
"""The non-repeating force sigma is U(0, FORCE_STD_MAX) N."""
UNIFORM = ('m_e', 'm_c', 'm_1', 'm_2', 'gamma_1', 'gamma_2', 'gamma_e')
LOG_UNIFORM = ('k_v', 'friction_x1', 'friction_x2', 'friction_y')
DRAWN = UNIFORM + LOG_UNIFORM + ('random_force_std',)
"""The drawn quantities, in the column order of the draw: factors, then sigma in N."""


def draw_plants(count: int, seed: int) -> list[dict[str, float]]:
    """Return ``count`` draws ``{name in DRAWN: value}``, reproducible from ``seed``."""
    if count < 0:
        raise ValueError(f'count must be >= 0, not {count}')
    # One array filled row by row: plant i is the same for every count.
    u = np.random.default_rng(seed).random((count, len(DRAWN)))
    low, high = LOG_RANGE
    values = np.empty_like(u)
    nu, nl = len(UNIFORM), len(LOG_UNIFORM)
    values[:, :nu] = 1.0 - SPREAD + 2.0 * SPREAD * u[:, :nu]
    values[:, nu:nu + nl] = low * (high / low) ** u[:, nu:nu + nl]
    values[:, -1] = FORCE_STD_MAX * u[:, -1]
    return [dict(zip(DRAWN, map(float, row))) for row in values]


DELAYS = (0, 1, 2)
"""A drawn command delay is one of these (samples), with equal probability."""
BANDWIDTH_RANGE = (1000.0, 5000.0)
"""Hz: the drawn current-loop bandwidth is log-uniform in this range."""
NOISE_MAX = 2e-8
"""m: the drawn encoder noise is U(0, NOISE_MAX) RMS."""
MODE_RANGE = (40.0, 1000.0)
"""Hz: the drawn structural mode (every axis) is log-uniform in this range."""
MODE_DAMPING_RANGE = (0.01, 0.05)
MODE_FRACTION_RANGE = (0.1, 0.3)
LIMITS_DRAWN = ('command_delay', 'amplifier_bandwidth', 'encoder_noise', 'mode_frequency',
                'mode_damping', 'mode_mass_fraction')
"""The limits a realistic draw adds, in column order."""


def draw_limits(count: int, seed: int) -> list[dict[str, float]]:
    """
    Return ``count`` draws of :func:`draw_plants` with the plant limits added.

    The factors are exactly those of ``draw_plants(count, seed)``; the limits come from a
    stream of their own (``default_rng([seed, 1])``), so plant i is the same with and
    without them.
    """
    plants = draw_plants(count, seed)
    u = np.random.default_rng([seed, 1]).random((count, len(LIMITS_DRAWN)))
    low, high = BANDWIDTH_RANGE
    mode_low, mode_high = MODE_RANGE
    for plant, row in zip(plants, u):
        plant.update({
            'command_delay': float(DELAYS[min(int(row[0] * len(DELAYS)), len(DELAYS) - 1)]),
            'amplifier_bandwidth': float(low * (high / low) ** row[1]),
            'encoder_noise': float(NOISE_MAX * row[2]),
            'mode_frequency': float(mode_low * (mode_high / mode_low) ** row[3]),
            'mode_damping': float(MODE_DAMPING_RANGE[0]
                                  + (MODE_DAMPING_RANGE[1] - MODE_DAMPING_RANGE[0]) * row[4]),
            'mode_mass_fraction': float(MODE_FRACTION_RANGE[0] + (
                MODE_FRACTION_RANGE[1] - MODE_FRACTION_RANGE[0]) * row[5])})
    return plants
