"""
The plant's kernels compiled and as plain Python (GANTRY_JIT=0) give the same bits.

:func:`sample_all` drives the per-sample API (right-hand side, RK4 period, sensor with and
without encoder, a trajectory with every plant limit on, envelope, reference) over random
and edge-case inputs; it runs here (compiled) and in a subprocess with ``GANTRY_JIT=0``,
and every array must match bit for bit. The quantiser is also checked against Python's
``round(y / q) * q``.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from gantry_common import jit
from gantry_common.timing import Timing
from ilc_core.scenario_file import load_scenario
from gantry_sim import kernels
from gantry_sim.plant import derivatives, GantryPlant
from gantry_sim.reference import reference_sample

SCENARIO = load_scenario()
TIMING = Timing(sample_time=SCENARIO.timing.sample_time, samples_per_trial=300)
ALL_LIMITS = {'command_delay': 2, 'amplifier_bandwidth': 2000.0, 'encoder_noise': 1.6e-9,
              'encoder_resolution': 2.5e-9, 'random_force_std': 0.5,
              'mode_frequency': (400.0, 350.0, 300.0), 'mode_damping': (0.02, 0.03, 0.05),
              'mode_mass_fraction': (0.3, 0.2, 0.4)}
QUANTA = (1e-6, 1e-3, 0.5, 2.0 ** -20, 0.1, 3e-7)
ENVELOPE_CASES = [
    ((0.0,) * 6, (0.0, 0.0, 0.0)), ((0.0,) * 6, (10.0, -10.0, 10.0)),
    ((0.0,) * 6, (10.000000001, 0.0, 0.0)), ((0.0,) * 6, (0.0, math.nan, 0.0)),
    ((0.0,) * 6, (0.0, 0.0, -11.0)), ((0.2, -0.2, 0.2, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((0.0, 0.2000001, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((0.0, 0.0, math.nan, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((0.3, 0.0, 0.0, 0.0, 0.0, 0.0), (11.0, 0.0, 0.0)),
]


def quantise_inputs(q: float) -> list[float]:
    """Return random positions and exact ties (half a quantum, both signs), zeros."""
    rng = np.random.default_rng(7)
    ties = [s * k * q for s in (1.0, -1.0) for k in (0.5, 1.5, 2.5, 1e6 + 0.5)]
    return rng.standard_normal(200).tolist() + ties + [0.0, -0.0, 1e-12, -1e-12]


def sample_all() -> dict[str, np.ndarray]:
    """Drive every plant kernel through the public API; return the results as arrays."""
    rng = np.random.default_rng(20240611)
    out: dict[str, np.ndarray] = {}
    scale = np.array([0.1, 0.1, 0.1, 0.5, 0.5, 0.5, 1000.0, 1000.0, 1000.0])
    inputs = rng.standard_normal((300, 9)) * scale
    inputs[:20] = 0.0
    inputs[20:40] *= 1e-5  # inside the tanh's linear band
    inputs[40:45] = -0.0
    for sign in ('restoring', 'literal'):
        params = dataclasses.replace(SCENARIO.plant, flexure_sign=sign)
        out[f'rhs {sign}'] = np.array([derivatives(tuple(row[:6]), tuple(row[6:]), params)
                                       for row in inputs.tolist()])
        plant = GantryPlant(params, TIMING)
        states = []
        for row in inputs[:100].tolist():
            plant.state = row[:6]
            plant.step([force / params.k_f for force in row[6:]])
            states.append(plant.state)
        out[f'rk4 {sign}'] = np.array(states)
    out['quantise'] = np.array([kernels.quantise(y, q) for q in QUANTA
                                for y in quantise_inputs(q)])
    for quantum in (0.0, 1e-6, 1e-5):
        params = dataclasses.replace(SCENARIO.plant, encoder_resolution=quantum,
                                     random_force_std=0.5)
        plant = GantryPlant(params, TIMING)
        plant.reset(2)
        rows = []
        for _ in range(TIMING.samples_per_trial):
            meas = plant.measure()
            rows.append(meas.position + meas.velocity + plant.applied_force)
            plant.step((0.2, 0.25, -0.3))
        out[f'trajectory q={quantum}'] = np.array(rows)
    params = dataclasses.replace(SCENARIO.plant, **ALL_LIMITS)
    plant = GantryPlant(params, TIMING)
    plant.reset(2)
    rows = []
    currents = np.random.default_rng(5).uniform(-1.0, 1.0, size=(TIMING.samples_per_trial, 3))
    for current in currents.tolist():
        meas = plant.measure()
        plant.step(current)
        rows.append([*meas.position, *meas.velocity, *plant.applied_force, *plant.full_state])
    out['trajectory, every limit on'] = np.array(rows)
    times = [k * TIMING.sample_time for k in range(-5, 1600, 7)] + [0.5, 1.0, 1e-300]
    out['reference'] = np.array([reference_sample(t, SCENARIO.reference) for t in times])
    plant = GantryPlant(SCENARIO.plant, TIMING)
    messages = []
    for state, current in ENVELOPE_CASES:
        plant.state = state
        messages += [str(plant.envelope_violation(current)), str(plant.envelope_violation())]
    out['envelope'] = np.array(messages)
    return out


@pytest.fixture(scope='module')
def compiled() -> dict[str, np.ndarray]:
    """Return :func:`sample_all` of this interpreter (compiled kernels)."""
    assert jit.ENABLED, 'run the suite with the kernels compiled (GANTRY_JIT unset or 1)'
    return sample_all()


def test_plain_python_gives_the_same_bits(compiled, plain_python):
    """GANTRY_JIT=0 runs the same source as plain Python: every array is equal, bitwise."""
    plain = plain_python(__file__, compiled)
    for key, want in compiled.items():
        got = plain[key]
        if want.dtype.kind == 'U':
            assert got.tolist() == want.tolist(), key
            continue
        assert np.array_equal(got, want, equal_nan=True), key
        number = ~np.isnan(want)  # a NaN's sign and payload are not compared
        assert np.array_equal(got[number].view(np.uint64),
                              want[number].view(np.uint64)), key


def test_quantise_is_pythons_round(compiled):
    """The quantiser is ``round(y / q) * q``: half to even, +0.0 for a rounded-off zero."""
    want = np.array([round(y / q) * q for q in QUANTA for y in quantise_inputs(q)])
    assert np.array_equal(compiled['quantise'].view(np.uint64), want.view(np.uint64))


def test_envelope_messages(compiled):
    """A NaN trips, a value at the limit does not; the text names axis, value and sample."""
    messages = compiled['envelope'].tolist()
    assert messages[:2] == ['None', 'None']
    assert messages[2:4] == ['None', 'None']  # exactly at the current limit
    assert messages[4] == ('current limit: x1 commanded 10.000000001 A, beyond +-10.0 A at '
                           'sample 0')
    assert messages[6] == 'current limit: x2 commanded nan A, beyond +-10.0 A at sample 0'
    assert messages[10:12] == ['None', 'None']  # exactly at the travel limit
    assert messages[13] == 'travel limit: x2 at 0.2000001 m, beyond +-0.2 m at sample 0'
    assert messages[15] == 'travel limit: y at nan m, beyond +-0.2 m at sample 0'
    assert messages[16].startswith('current limit: x1')  # the commands are checked first
    assert messages[17].startswith('travel limit: x1')


if __name__ == '__main__':
    # The GANTRY_JIT=0 side of test_plain_python_gives_the_same_bits.
    np.savez(Path(sys.argv[1]), **sample_all(), **{'jit enabled': np.array(jit.ENABLED)})
