"""
Bit-identity of the offline trial paths: one compiled call, per sample, and plain Python.

Every variant runs several trials with learning between them, three ways: the whole trial
in one call of the compiled kernel (``OfflineLoop``'s default for the built-in laws), the
per-sample loop (``per_sample=True``, the layout the node graph mirrors) and, in a
subprocess with ``GANTRY_JIT=0``, the same kernels as plain Python. Every record array,
metric and next memory must be equal (``np.array_equal``, and bit for bit, so -0.0 and
0.0 differ too), and a trip must give the same TrialAborted message.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gantry_common import jit
from ilc_core import trial_kernel
from ilc_core.offline import OfflineLoop, TrialAborted
from ilc_core.scenario_file import load_scenario
from gist_controller.laws.gist import LAW as GIST
from ilc_core.experiment import scenario_update
from ilc_core.memory import LearningMemory
from ilc_core.metrics import METRIC_KEYS

ALL_LIMITS = {'command_delay': 2, 'amplifier_bandwidth': 2000.0, 'encoder_noise': 1.6e-9,
              'encoder_resolution': 2.5e-9, 'random_force_std': 0.5, 'random_seed': 5,
              'mode_frequency': (400.0, 350.0, 300.0), 'mode_damping': (0.02, 0.03, 0.05),
              'mode_mass_fraction': (0.3, 0.2, 0.4)}
"""Every plant limit on at once, with the non-repeating force and a quantum beside them."""
FIELDS = ('time', 'reference', 'reference_rate', 'position', 'velocity', 'diagnostics')
VARIANTS = {
    # name: (plant changes, learning changes, laws, trials)
    'default': ({}, {}, 'gist', 4),
    'encoder 1e-6': ({'encoder_resolution': 1e-6}, {}, 'gist', 3),
    'random force': ({'random_force_std': 0.5, 'random_seed': 3}, {}, 'gist', 3),
    'literal flexure (trips)': ({'flexure_sign': 'literal'}, {}, 'gist', 2),
    'current limit 0.3 A (trips)': ({'current_limit': 0.3}, {}, 'gist', 3),
    'learning shaped': ({}, {'memory_filter_cutoff': 10.0, 'gain_decay': 0.7,
                             'start_trial': 3}, 'gist', 5),
    'pid': ({}, {}, 'pid', 2),
    'pid_ilc + encoder': ({'encoder_resolution': 1e-6}, {}, 'pid_ilc', 3),
    'gist, pid, gist': ({}, {}, 'mixed', 2),
    'all limits': (ALL_LIMITS, {}, 'gist', 3),
}
PER_SAMPLE_UNDER_JIT0 = ('default', 'pid', 'all limits')
"""Variants whose per-sample loop also runs as plain Python (slower: a few only)."""


def variant(name: str) -> tuple:
    """Return (scenario, controllers or None, memory update, trials) of a variant."""
    plant, learning, laws, trials = VARIANTS[name]
    base = load_scenario()
    scenario = dataclasses.replace(
        base, plant=dataclasses.replace(base.plant, **plant),
        learning=dataclasses.replace(base.learning, **learning))
    ts = scenario.timing.sample_time
    controllers = None
    if laws in ('pid', 'pid_ilc'):
        scenario = scenario.with_law(laws)
    elif laws == 'mixed':
        pid = scenario.with_law('pid')
        controllers = [GIST.axis_controller(scenario.law_gains, 0, ts),
                       pid.law_definition.axis_controller(pid.law_gains, 1, ts),
                       GIST.axis_controller(scenario.law_gains, 0, ts)]
    update = scenario_update(scenario)
    return scenario, controllers, update, trials


def run_variant(name: str, per_sample: bool) -> dict[str, np.ndarray]:
    """Run a variant's trials through one path; return every array (and any abort text)."""
    scenario, controllers, update, trials = variant(name)
    loop = OfflineLoop(scenario, controllers, per_sample=per_sample)
    memory = LearningMemory.zeros(scenario.timing.samples_per_trial,
                                  scenario.learning_fingerprint())
    out: dict[str, np.ndarray] = {}
    with np.errstate(all='ignore'):
        for i in range(trials):
            try:
                record = loop.run_trial(memory)
            except TrialAborted as exc:
                out['aborted'] = np.array(str(exc))
                break
            for field in FIELDS:
                out[f'{i}.{field}'] = getattr(record, field)
            metrics = record.metrics()
            out[f'{i}.metrics'] = np.array([metrics[key] for key in METRIC_KEYS])
            memory = update(record, memory)
            out[f'{i}.next_memory'] = memory.profile
    return out


def run_all(jit0: bool) -> dict[str, np.ndarray]:
    """Run every variant through both paths (per sample: a few only under GANTRY_JIT=0)."""
    out = {}
    for name in VARIANTS:
        for per_sample in (False, True):
            if jit0 and per_sample and name not in PER_SAMPLE_UNDER_JIT0:
                continue
            for key, value in run_variant(name, per_sample).items():
                out[f'{name}|{"per sample" if per_sample else "one call"}|{key}'] = value
    return out


def assert_same(got: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> None:
    """Assert the two runs have the same keys and equal arrays, bit for bit (but NaNs)."""
    assert sorted(got) == sorted(want)
    for key, a in want.items():
        b = got[key]
        if a.dtype.kind in 'US':
            assert str(a) == str(b), key
            continue
        assert a.shape == b.shape and a.dtype == b.dtype, key
        assert np.array_equal(a, b, equal_nan=True), key
        number = ~np.isnan(a)  # a NaN's sign and payload are not compared
        assert np.array_equal(a[number].view(np.uint64), b[number].view(np.uint64)), key


@pytest.fixture(scope='module')
def compiled() -> dict[str, np.ndarray]:
    """Return every variant run in this interpreter (compiled kernels)."""
    assert jit.ENABLED, 'run the suite with the kernels compiled (GANTRY_JIT unset or 1)'
    return run_all(jit0=False)


@pytest.fixture(scope='module')
def plain(tmp_path_factory) -> dict[str, np.ndarray]:
    """Return every variant run by this file in a subprocess with GANTRY_JIT=0."""
    path = tmp_path_factory.mktemp('jit0') / 'runs.npz'
    env = dict(os.environ, GANTRY_JIT='0')
    done = subprocess.run([sys.executable, __file__, str(path)], env=env, capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    with np.load(path) as data:
        return {key: data[key] for key in data.files}


@pytest.mark.parametrize('name', sorted(VARIANTS))
def test_one_call_equals_per_sample(compiled, name):
    """The compiled whole trial gives the per-sample loop's records, metrics and memories."""
    one = {k.split('|', 2)[2]: v for k, v in compiled.items()
           if k.startswith(f'{name}|one call|')}
    per = {k.split('|', 2)[2]: v for k, v in compiled.items()
           if k.startswith(f'{name}|per sample|')}
    assert one and sorted(one) == sorted(per)
    assert_same(one, per)


def test_plain_python_equals_compiled(compiled, plain):
    """GANTRY_JIT=0 runs the same source as plain Python and gives the same bits."""
    assert not plain.pop('jit enabled') and not plain.pop('numba imported')
    expected = {k: v for k, v in compiled.items()
                if '|one call|' in k or k.split('|')[0] in PER_SAMPLE_UNDER_JIT0}
    assert_same(plain, expected)


def test_variants_cover_what_they_claim(compiled):
    """The trips trip (and with the per-sample loop's message), the rest run every trial."""
    for name, (_, _, _, trials) in VARIANTS.items():
        aborted = compiled.get(f'{name}|one call|aborted')
        if 'trips' in name:
            assert aborted is not None and 'aborted: ' in str(aborted), name
        else:
            assert aborted is None, name
            assert f'{name}|one call|{trials - 1}.metrics' in compiled
    assert 'travel limit: x1' in str(compiled['literal flexure (trips)|one call|aborted'])
    assert 'current limit' in str(compiled['current limit 0.3 A (trips)|one call|aborted'])
    # The encoder quantises, the force differs from trial to trial, the PID's s is not 0.
    assert not np.array_equal(compiled['default|one call|0.position'],
                              compiled['encoder 1e-6|one call|0.position'])
    assert not np.array_equal(compiled['random force|one call|0.position'],
                              compiled['default|one call|0.position'])
    assert not np.array_equal(compiled['all limits|one call|0.position'],
                              compiled['random force|one call|0.position'])


def test_run_trial_cache_key_follows_the_kernels_it_calls():
    """run_trial closes over the digest of the kernel files it compiles in (numba's key)."""
    from gantry_sim import kernels as sim_kernels
    from gantry_sim import reference
    from gist_controller import kernels as law_kernels
    cells = [cell.cell_contents for cell in trial_kernel.run_trial.py_func.__closure__]
    assert cells == [jit.source_digest(sim_kernels, reference, law_kernels)]


if __name__ == '__main__':
    # The GANTRY_JIT=0 side of test_plain_python_equals_compiled.
    results = run_all(jit0=True)
    results['jit enabled'] = np.array(jit.ENABLED)
    results['numba imported'] = np.array('numba' in sys.modules)
    np.savez(Path(sys.argv[1]), **results)
