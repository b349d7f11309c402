"""The norm-optimal ILC law: its lifted model, its closed form, its convergence, its checks."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.linalg import toeplitz
from scipy.signal import cont2discrete

from gantry_common.blas_threads import one_blas_thread
from gantry_common.spec import ConfigError
from gist_controller.laws import BUILT_IN_LAWS, TrialSignals, noilc
from gist_controller.laws.pid import design_pid_gains
from ilc_core.scenario_file import load_scenario

SCENARIO = load_scenario()
TS = SCENARIO.timing.sample_time
DESIGN = SCENARIO.gain_blocks['noilc']
UM = noilc.MICROMETRE
SHORT = 160


def design(**change) -> noilc.NormOptimalDesign:
    """Return the default noilc block with ``change``."""
    return dataclasses.replace(DESIGN, **change)


def closed_loop_state_space(block, axis: int, delay: int,
                            amplifier_bandwidth: float) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (A, B) of the nominal loop, memory -> state, built by hand; y = state[0].

    State (plant, z, d(k-1), the delay line oldest first); the plant is (x, v), or (x, v, i)
    with the current loop i' = 2 pi f (u - i), by scipy's zero-order hold; the PID's
    difference equations of the module docstring of laws/pid.py.
    """
    mass, damping = block.model_mass[axis], block.model_damping[axis]
    if amplifier_bandwidth == 0.0:
        a_c = np.array([[0.0, 1.0], [0.0, -damping / mass]])
        b_c = np.array([[0.0], [block.model_k_f / mass]])
    else:
        wc = 2.0 * np.pi * amplifier_bandwidth
        a_c = np.array([[0.0, 1.0, 0.0], [0.0, -damping / mass, block.model_k_f / mass],
                        [0.0, 0.0, -wc]])
        b_c = np.array([[0.0], [0.0], [wc]])
    plant = a_c.shape[0]
    ad, bd, *_ = cont2discrete((a_c, b_c, np.eye(plant), np.zeros((plant, 1))), TS,
                               method='zoh')
    g = design_pid_gains(block)[axis]
    alpha = TS / (TS + g.tau_d)
    z_at, d_at = plant, plant + 1
    size = plant + 2 + delay
    # u(k) = feedback + memory, with d(k) = (1 - alpha) d(k-1) + alpha v(k)
    feedback = np.zeros(size)
    feedback[[0, 1, z_at, d_at]] = [-g.kp, -g.kd * alpha, -g.ki, -g.kd * (1.0 - alpha)]
    a = np.zeros((size, size))
    b = np.zeros(size)
    applied = np.zeros(size)
    if delay == 0:
        applied, memory_to_applied = feedback, 1.0
    else:
        applied[plant + 2] = 1.0
        memory_to_applied = 0.0
    a[:plant, :] = ad @ np.eye(plant, size) + np.outer(bd[:, 0], applied)
    b[:plant] = bd[:, 0] * memory_to_applied
    a[z_at, 0], a[z_at, z_at] = TS, 1.0
    a[d_at, 1], a[d_at, d_at] = alpha, 1.0 - alpha
    for i in range(delay - 1):
        a[plant + 2 + i, plant + 3 + i] = 1.0
    if delay:
        a[size - 1, :] = feedback
        b[size - 1] = 1.0
    return a, b


def closed_loop_markov(block, axis: int, count: int, delay: int | None = None,
                       amplifier_bandwidth: float | None = None) -> np.ndarray:
    """Return h(0..count-1) of the nominal loop, memory -> y, as C A^(k-1) B by hand."""
    delay = block.model_delay if delay is None else delay
    bandwidth = (block.model_amplifier_bandwidth if amplifier_bandwidth is None
                 else amplifier_bandwidth)
    a, b = closed_loop_state_space(block, axis, delay, bandwidth)
    out = np.zeros(count)
    state = b.copy()
    for k in range(1, count):
        out[k] = state[0]
        state = a @ state
    return out


@pytest.mark.parametrize('delay, bandwidth, pid_bandwidth', [
    (0, 0.0, 30.0), (1, 0.0, 30.0), (1, 1000.0, 30.0), (2, 2000.0, 10.0), (2, 1000.0, 7.8)])
def test_lifted_model_is_the_closed_loop_markov_sequence(delay, bandwidth, pid_bandwidth):
    """G's first column is h(lead..) of the hand-built closed loop; G is Toeplitz, lower."""
    block = design(model_delay=delay, model_amplifier_bandwidth=bandwidth,
                   bandwidth=pid_bandwidth)
    lead = 1 + delay
    for axis in range(3):
        lifted = noilc.lifted_model(block, axis, TS, SHORT)
        markov = closed_loop_markov(block, axis, SHORT)
        assert np.all(markov[:lead] == 0.0) and markov[lead] != 0.0
        assert lifted.shape == (SHORT - lead, SHORT - lead)
        scale = np.max(np.abs(markov))
        assert np.allclose(lifted[:, 0], markov[lead:], rtol=0.0, atol=1e-9 * scale)
        assert np.array_equal(lifted[5:, 5], lifted[:-5, 0])
        assert not np.any(np.triu(lifted, 1))


def signals_of(error: np.ndarray, memory: np.ndarray) -> TrialSignals:
    """Return a trial's signals with this error (m) and memory (A), (N, 3)."""
    return TrialSignals(1, error, np.zeros_like(error), memory, memory, TS)


def random_trial(n: int, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Return an error (m, about 1 um) and a memory (A, about 0.1 A), (n, 3)."""
    rng = np.random.default_rng(seed)
    return rng.normal(0.0, 1e-6, (n, 3)), rng.normal(0.0, 0.1, (n, 3))


@pytest.mark.parametrize('n', [1, 2, 7, 300])
def test_toeplitz_gram_is_the_dense_product(n):
    """A'B by diagonal sums equals the dense product of the two Toeplitz matrices."""
    rng = np.random.default_rng(n)
    a, b = rng.normal(size=n), rng.normal(size=n)
    dense = toeplitz(a, np.zeros(n)).T @ toeplitz(b, np.zeros(n))
    gram = noilc.toeplitz_gram(a, b)
    assert np.allclose(gram, dense, rtol=0.0, atol=1e-12 * np.abs(dense).max())
    assert not np.allclose(gram, toeplitz(a, np.zeros(n)) @ toeplitz(b, np.zeros(n)).T) or n == 1



@pytest.mark.parametrize('sync', [0.0, 0.7])
def test_closed_form_is_the_least_squares_minimum(sync):
    """The update equals the direct least-squares minimiser of the stacked cost J."""
    block = design(input_weight=0.02, change_weight=0.3, sync_weight=sync, model_delay=1)
    lead = 2
    error, memory = random_trial(SHORT)
    got = noilc.update(block, signals_of(error, memory))
    n = SHORT - lead
    r, s = np.sqrt(block.input_weight), np.sqrt(block.change_weight)
    eye = np.eye(n)
    models = [noilc.lifted_model(block, a, TS, SHORT) / UM for a in range(3)]

    def solve(rows, targets):
        return np.linalg.lstsq(np.vstack(rows), np.concatenate(targets), rcond=None)[0]

    # rows of J: e_{j+1} = e_j + G (u - u_j) per axis, sqrt(q_s) (e1 - e2), sqrt(r) u, sqrt(s) du
    e = [error[lead:, a] / UM for a in range(3)]
    u = [memory[:n, a] for a in range(3)]
    zero = np.zeros((n, n))
    x_rows = [np.hstack([models[0], zero]), np.hstack([zero, models[1]]),
              np.sqrt(sync) * np.hstack([models[0], -models[1]]),
              r * np.eye(2 * n), s * np.eye(2 * n)]
    free = [models[i] @ u[i] - e[i] for i in (0, 1)]
    x_targets = [free[0], free[1], np.sqrt(sync) * (free[0] - free[1]), np.zeros(2 * n),
                 s * np.concatenate(u[:2])]
    x_best = solve(x_rows, x_targets)
    y_best = solve([models[2], r * eye, s * eye],
                   [models[2] @ u[2] - e[2], np.zeros(n), s * u[2]])
    expected = np.column_stack([x_best[:n], x_best[n:], y_best])
    assert np.allclose(got[:n], expected, rtol=0.0, atol=1e-9 * np.max(np.abs(expected)))
    assert np.array_equal(got[n:], np.repeat(got[n - 1:n], lead, axis=0))  # held


def learn_on_the_model(block: noilc.NormOptimalDesign, disturbance: np.ndarray,
                       trials: int) -> list[np.ndarray]:
    """Return e_0..e_trials (m, (N, 3)) of the lifted nominal model e = d + G u, u_0 = 0."""
    n_samples = disturbance.shape[0]
    lead = 1 + block.model_delay
    models = [noilc.lifted_model(block, a, TS, n_samples) for a in range(3)]
    memory = np.zeros_like(disturbance)
    errors = []
    for _ in range(trials + 1):
        error = disturbance.copy()
        for a in range(3):
            error[lead:, a] += models[a] @ memory[:n_samples - lead, a]
        errors.append(error)
        memory = noilc.update(block, signals_of(error, memory))
    return errors


def smooth_disturbance(n: int) -> np.ndarray:
    """Return an error shape like a PID trial's (m), different per axis."""
    t = np.arange(n) * TS
    return np.column_stack([1e-6 * np.sin(2 * np.pi * f * t) * np.exp(-t) + 2e-7 * t
                            for f in (2.0, 3.0, 5.0)])


def missing_feedforward_error(block: noilc.NormOptimalDesign, n: int) -> np.ndarray:
    """Return the error (m) of the nominal loop when a smooth current is missing (reachable)."""
    t = np.arange(n - 1 - block.model_delay) * TS
    lead = 1 + block.model_delay
    out = np.zeros((n, 3))
    for a, f in enumerate((1.0, 1.5, 2.0)):
        missing = 0.3 * np.sin(2 * np.pi * f * t) + 0.05
        out[lead:, a] = -noilc.lifted_model(block, a, TS, n) @ missing
    return out


def q_norms(errors: list[np.ndarray], lead: int) -> np.ndarray:
    """Return ||e_j(lead..)/1um|| per trial (Q = I, sync 0)."""
    return np.array([np.linalg.norm(e[lead:] / UM) for e in errors])


def test_without_input_weight_the_error_norm_falls_to_zero():
    """R = 0: ||e||_Q never grows (random error too); a reachable error tends to ~0."""
    block = design(input_weight=0.0, change_weight=1.0, sync_weight=0.0)
    norms = q_norms(learn_on_the_model(block, missing_feedforward_error(block, SHORT), 12), 1)
    assert np.all(np.diff(norms) <= 1e-12 * norms[0])
    assert norms[-1] < 5e-4 * norms[0]  # measured 1.7e-4: s slows the modes with small gain
    inverse = design(input_weight=0.0, change_weight=0.0, sync_weight=0.0)  # G^-1: one trial
    norms = q_norms(learn_on_the_model(inverse, missing_feedforward_error(block, SHORT), 2), 1)
    assert norms[1] < 1e-6 * norms[0] and norms[2] < 1e-6 * norms[0]
    noisy = q_norms(learn_on_the_model(block, random_trial(SHORT)[0], 12), 1)
    assert np.all(np.diff(noisy) <= 1e-12 * noisy[0]) and noisy[-1] < 0.5 * noisy[0]


def test_with_input_weight_the_error_goes_to_the_fixed_point():
    """R > 0: e_j -> [I - G (G'QG + R)^-1 G'Q] d, not to zero."""
    block = design(input_weight=0.5, change_weight=0.2, sync_weight=0.0)
    disturbance = smooth_disturbance(SHORT)
    last = learn_on_the_model(block, disturbance, 80)[-1]
    n = SHORT - 1
    for a in range(3):
        model = noilc.lifted_model(block, a, TS, SHORT) / UM
        d = disturbance[1:, a] / UM
        fixed = d - model @ np.linalg.solve(model.T @ model + 0.5 * np.eye(n), model.T @ d)
        assert np.linalg.norm(fixed) > 1e-3 * np.linalg.norm(d)  # not zero: R matters
        assert np.allclose(last[1:, a] / UM, fixed, rtol=0.0,
                           atol=1e-8 * np.linalg.norm(d))


def test_sync_weight_speeds_only_the_differential_mode():
    """Identical X axes: q_s leaves e1 + e2 alone; e1 - e2 learns as with Q = 1 + 2 q_s."""
    mass = DESIGN.model_mass[0]
    same = dict(model_mass=(mass, mass, DESIGN.model_mass[2]), input_weight=0.1,
                change_weight=2.0)
    q_s = 3.0
    coupled = design(**same, sync_weight=q_s)
    independent = design(**same, sync_weight=0.0)
    error, memory = random_trial(SHORT)
    common = error.copy()
    common[:, 1] = common[:, 0]
    start = memory.copy()
    start[:, 1] = start[:, 0]
    got = noilc.update(coupled, signals_of(common, start))
    alone = noilc.update(independent, signals_of(common, start))
    assert np.allclose(got, alone, rtol=0.0, atol=1e-10 * np.max(np.abs(alone)))
    differential = error.copy()
    differential[:, 1] = -differential[:, 0]
    zero = np.zeros_like(memory)
    got = noilc.update(coupled, signals_of(differential, zero))
    weight = 1.0 + 2.0 * q_s  # J / weight: the same minimiser with r, s over the weight
    scaled = design(model_mass=same['model_mass'], input_weight=0.1 / weight,
                    change_weight=2.0 / weight, sync_weight=0.0)
    expected = noilc.update(scaled, signals_of(differential, zero))
    scale = np.max(np.abs(expected[:, :2]))
    assert np.allclose(got[:, :2], expected[:, :2], rtol=0.0, atol=1e-10 * scale)
    assert np.allclose(got[:, 0], -got[:, 1], rtol=0.0, atol=1e-12 * scale)
    slower = noilc.update(independent, signals_of(differential, zero))
    assert np.linalg.norm(got[:, 0]) > 1.5 * np.linalg.norm(slower[:, 0])


@pytest.mark.parametrize('name, value', [('input_weight', -1.0), ('change_weight', -0.1),
                                         ('sync_weight', -2.0), ('change_weight', 1e12),
                                         ('input_weight', float('nan')),
                                         ('model_delay', -1), ('model_delay', 1.5),
                                         ('model_amplifier_bandwidth', -1.0)])
def test_bad_weights_are_refused_by_name(name, value):
    """Each weight and the model delay is checked, and the error names it."""
    with pytest.raises(ConfigError, match=rf'noilc\.{name}'):
        design(**{name: value})
    with pytest.raises(ConfigError, match=rf'noilc\.{name}'):
        load_scenario(None, [f'noilc.{name}:={value}'])


def test_a_model_delay_beyond_the_trial_is_refused():
    """The lead must leave samples to learn on."""
    error, memory = random_trial(20)
    with pytest.raises(ConfigError, match=r'noilc\.model_delay = 19'):
        noilc.update(design(model_delay=19), signals_of(error, memory))


def test_the_law_is_registered_and_its_factor_cached():
    """noilc is built in; one factorisation per (gains, N, Ts)."""
    assert BUILT_IN_LAWS['noilc'] is noilc.LAW and noilc.LAW.block == 'noilc'
    block = design(change_weight=0.123)
    error, memory = random_trial(SHORT)
    noilc.update(block, signals_of(error, memory))
    before = noilc._plans.cache_info()
    noilc.update(block, signals_of(error * 2, memory))
    after = noilc._plans.cache_info()
    assert after.hits == before.hits + 1 and after.misses == before.misses


BITS_SCRIPT = '''
import hashlib, sys
import numpy as np
from gist_controller.laws import TrialSignals, noilc
from ilc_core.scenario_file import load_scenario
scenario = load_scenario()
block = scenario.gain_blocks['noilc']
import dataclasses
block = dataclasses.replace(block, sync_weight=0.5, input_weight=1e-3)
n = scenario.timing.samples_per_trial
rng = np.random.default_rng(5)
error, memory = rng.normal(0, 1e-6, (n, 3)), rng.normal(0, 0.1, (n, 3))
out = noilc.update(block, TrialSignals(1, error, error, memory, memory, 0.001))
print(hashlib.sha256(out.tobytes()).hexdigest())
'''


def test_the_update_has_the_same_bits_on_any_blas_thread_count():
    """1 and 2 OpenBLAS threads (a Dask worker, a node) give the same bits at N = 1500."""
    with one_blas_thread() as pinned:
        assert pinned >= 1 if sys.platform.startswith('linux') else True
    digests = set()
    for threads in ('1', '2'):
        env = dict(os.environ, OPENBLAS_NUM_THREADS=threads, OMP_NUM_THREADS=threads)
        done = subprocess.run([sys.executable, '-c', BITS_SCRIPT], capture_output=True,
                              text=True, env=env, timeout=300)
        assert done.returncode == 0, done.stderr
        digests.add(done.stdout.strip())
    assert len(digests) == 1
