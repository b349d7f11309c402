"""
The design model with a structural mode, and its limits fitted to a measured response.

The mode of :func:`gist_controller.laws.loop_model.axis_matrices` is checked against
:mod:`ilc_core.frf_model` (the plant's linearised equations, composed over its substeps: an
independent computation), the time-domain loop against the frequency form, and
:func:`ilc_core.model_fit.fit_axis` against the limits of the simulated plant it measured.
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy.linalg import toeplitz

from gantry_experiments.identify.run import IdentifyOptions, run_identification
from gantry_experiments.studies.gains import packaged_tuned_folder, read_gain_file
from gist_controller.laws.loop_model import (RIGID, axis_matrices, impulse_response,
                                             linearised_responses)
from gist_controller.laws.noilc import NormOptimalDesign, model_mode
from gantry_common.spec import ConfigError
from ilc_core.convergence import design_loop
from ilc_core.frf_model import scenario_response
from ilc_core.model_fit import fit_axis, model_plant
from ilc_core.scenario_file import load_scenario

LINEAR = ['plant.coulomb_friction:=[0.0,0.0,0.0]', 'plant.cogging_amplitude:=[0.0,0.0,0.0]']
MODE = (80.0, 0.03, 0.25)


def pid_scenario(*overrides):
    """Return the default scenario with ``overrides``, run by the packaged tuned PID."""
    scenario = load_scenario(None, list(LINEAR) + list(overrides))
    law, gains = read_gain_file(packaged_tuned_folder() / 'pid.yaml', scenario)
    return gains.apply(scenario, law)


def y_mode(*extra):
    """Return the overrides of a mode MODE on Y only, and ``extra``."""
    f, zeta, mu = MODE
    return ('plant.mode_frequency:=[0.0,0.0,%r]' % f, 'plant.mode_damping:=[0.0,0.0,%r]' % zeta,
            'plant.mode_mass_fraction:=[0.2,0.2,%r]' % mu) + extra


def test_a_rigid_axis_is_the_zero_order_hold_of_m_x_plus_gamma_v():
    """RIGID: (x, x') of m x'' + gamma x' = Kf u, held over Ts (closed form), outputs x, x'."""
    m, gamma, k_f, ts = 11.5, 172.7, 100.0, 1e-3
    ad, bd, c_y, c_v = axis_matrices(m, gamma, k_f, ts, 0.0, RIGID)
    a = gamma / m
    decay = math.exp(-a * ts)
    expected_a = np.array([[1.0, (1.0 - decay) / a], [0.0, decay]])
    expected_b = k_f / m * np.array([(ts - (1.0 - decay) / a) / a, (1.0 - decay) / a])
    assert np.allclose(ad, expected_a, rtol=1e-12, atol=0.0)
    assert np.allclose(bd, expected_b, rtol=1e-9, atol=0.0)
    assert list(c_y) == [1.0, 0.0] and list(c_v) == [0.0, 1.0]
    with_loop = axis_matrices(m, gamma, k_f, ts, 1000.0, RIGID)
    assert with_loop[0].shape == (3, 3) and list(with_loop[2]) == [1.0, 0.0, 0.0]


def test_the_mode_matches_the_plant_linearised():
    """Y with a mode and a delay: the design loop's PS equals frf_model's within 1e-9."""
    scenario = pid_scenario(*y_mode('plant.command_delay:=1'))
    plant = scenario.plant
    design = scenario.law_gains
    assert design.model_mass[2] == plant.m_e and design.model_damping[2] == plant.gamma_e
    freqs = np.linspace(1.0, 400.0, 57)
    ps, _, _ = scenario_response(scenario, freqs)
    mine, _ = design_loop(design, 2, scenario.timing.sample_time, freqs, 1, 0.0, MODE)
    assert np.max(np.abs(mine / ps[:, 2, 2] - 1.0)) < 1e-9
    rigid, _ = design_loop(design, 2, scenario.timing.sample_time, freqs, 1, 0.0)
    assert np.max(np.abs(rigid / ps[:, 2, 2] - 1.0)) > 0.5  # the mode is not negligible


def noilc_design(**fields) -> NormOptimalDesign:
    """Return the packaged noilc block (on the realistic-tuned PID) with ``fields``."""
    scenario = load_scenario([packaged_tuned_folder() / 'noilc.yaml'], [])
    return dataclasses.replace(scenario.gain_blocks['noilc'], **fields)


def test_the_time_domain_loop_with_a_mode_is_its_frequency_form():
    """The stepped impulse response, z-transformed, is design_loop's PS (and LTV = LTI)."""
    f, zeta, mu = MODE
    design = noilc_design(model_mode_frequency=(0.0, 0.0, f), model_mode_damping=(0.0, 0.0, zeta),
                          model_mode_mass_fraction=(0.2, 0.2, mu), model_delay=1,
                          model_amplifier_bandwidth=1000.0)
    ts, n = 1e-3, 4000
    markov = impulse_response(design, 2, ts, n, 1, 1000.0, mode=model_mode(design, 2))
    freqs = np.array([2.0, 10.0, 40.0, 79.0, 120.0, 300.0])
    z = np.exp(2j * math.pi * freqs * ts)
    transform = np.array([np.sum(markov * zk ** -np.arange(n)) for zk in z])
    ps, _ = design_loop(design, 2, ts, freqs, 1, 1000.0, model_mode(design, 2))
    assert np.max(np.abs(transform / ps - 1.0)) < 1e-6
    short = 200
    lti = linearised_responses(design, 2, ts, np.full(short, design.model_damping[2]), 1,
                               1000.0, model_mode(design, 2))
    expected = toeplitz(markov[:short], np.zeros(short))
    assert np.max(np.abs(lti - expected)) < 1e-12 * np.max(np.abs(expected))


def test_a_mode_needs_a_mass_fraction_inside_the_unit_interval():
    """A mode with mass fraction 0 or 1 is refused by name."""
    with pytest.raises(ConfigError, match=r'noilc.model_mode_mass_fraction\[1\] = 1.0'):
        noilc_design(model_mode_frequency=(0.0, 50.0, 0.0),
                     model_mode_mass_fraction=(0.2, 1.0, 0.2))


def fitted(scenario):
    """Return each axis's fit to gantry-identify's offline measurement of ``scenario``."""
    frf, _ = run_identification(scenario, IdentifyOptions())
    plant, coherence, design = frf.axis_plant(), frf.axis_coherence(), scenario.law_gains
    return [fit_axis(frf.freqs_hz, plant[:, j], coherence[:, j], design.model_mass[j],
                     design.model_damping[j], design.model_k_f, scenario.timing.sample_time)
            for j in range(3)]


def test_the_fit_recovers_the_delay_and_the_mode_of_the_linear_plant():
    """Delay 1 and an 80 Hz mode on Y: the delay exactly, the mode within 1 % / 10 %."""
    fits = fitted(pid_scenario(*y_mode('plant.command_delay:=1')))
    assert [f.delay for f in fits] == [1, 1, 1]
    assert fits[2].mode[0] == pytest.approx(MODE[0], rel=0.01)
    assert fits[2].mode[1] == pytest.approx(MODE[1], rel=0.1)
    assert fits[2].mode[2] == pytest.approx(MODE[2], rel=0.1)
    assert fits[2].residual < 0.01
    assert fits[0].mode == RIGID and fits[1].mode == RIGID  # X1, X2 have none
    assert all(f.amplifier_bandwidth == 0.0 for f in fits)


def test_the_fit_finds_a_current_loop_and_two_samples_of_delay():
    """A 500 Hz current loop with 2 samples of delay on the rigid stage."""
    fits = fitted(pid_scenario('plant.command_delay:=2', 'plant.amplifier_bandwidth:=500.0'))
    for fit in fits:
        assert fit.delay == 2 and fit.mode == RIGID
        assert fit.amplifier_bandwidth == pytest.approx(500.0, rel=0.05)


def test_the_model_plant_is_the_plants_linearised_response():
    """model_plant of Y with the mode and a delay equals frf_model's P_yy within 1e-9."""
    scenario = pid_scenario(*y_mode('plant.command_delay:=2'))
    plant = scenario.plant
    freqs = np.linspace(2.0, 300.0, 31)
    _, _, expected = scenario_response(scenario, freqs)
    mine = model_plant(plant.m_e, plant.gamma_e, plant.k_f, scenario.timing.sample_time, freqs,
                       2, 0.0, MODE)
    assert np.max(np.abs(mine / expected[:, 2, 2] - 1.0)) < 1e-9
