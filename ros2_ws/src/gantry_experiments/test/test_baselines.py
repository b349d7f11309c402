"""
Tests of the baselines, the zero-phase Q-filter, the learning options, compare and sweep.

Offline only (no ROS). Expected values are computed independently here.
"""

import csv
import dataclasses
import math

import numpy as np
import pytest

from gantry_common.filters import butterworth2, zero_phase_lowpass
from gist_controller.kernels import LAW_PID, PS_Z
from gist_controller.laws import KernelAxisController
from gist_controller.laws.pid import kernel_params as pid_kernel_params, pole_placement_pid
from gist_controller.laws.pid_ilc import lead, pd_ilc_update
from gantry_experiments.cli import compare, sweep as sweep_cli
from gantry_experiments.studies import methods, scenarios, scores
from ilc_core.scenario_file import load_scenario
from ilc_core.learning import LearningOptions, PAPER_LEARNING
from ilc_core.memory import LearningMemory
from ilc_core.offline import run_offline

TS = 1e-3
TINY = ['samples_per_trial:=300', 'timing.allow_short_trial:=true']


def test_pole_placement_gives_a_triple_pole():
    """
    The closed-loop polynomial M s^3 + (G + Kf kd) s^2 + Kf kp s + Kf ki is M (s + w)^3.
    """
    mass, damping, k_f, w = 9.67, 172.7, 100.0, 2 * math.pi * 30
    g = pole_placement_pid(mass, damping, k_f, w)
    coeffs = np.array([mass, damping + k_f * g.kd, k_f * g.kp, k_f * g.ki]) / mass
    assert np.allclose(coeffs, np.poly([-w, -w, -w]), rtol=1e-12)
    with pytest.raises(ValueError):
        pole_placement_pid(mass, damping, k_f, 1.0)


def test_pid_closed_loop_matches_the_continuous_design():
    """
    The discrete PID on M y'' + G y' = Kf u follows the continuous triple-pole loop.

    The reference is a step of 1 mm; the continuous loop (ideal PID) is integrated here
    with fine RK4. At w Ts = 0.03 the two responses agree within 3 % of the step, and the
    integrator removes the steady-state error.
    """
    mass, damping, k_f, w = 10.0, 150.0, 100.0, 2 * math.pi * 5
    gains = dataclasses.replace(pole_placement_pid(mass, damping, k_f, w), tau_d=1e-6)
    pid = KernelAxisController(LAW_PID, pid_kernel_params(gains, TS, u_max=1e9, lam=5.0))
    step = 1e-3
    n = 1000

    def plant(x, u):
        return np.array([x[1], (k_f * u - damping * x[1]) / mass])

    x = np.zeros(2)
    discrete = []
    for _ in range(n):
        discrete.append(x[0])
        u = pid.step(x[0], x[1], step, 0.0, 0.0).u
        h = TS / 20
        for _ in range(20):
            a = plant(x, u)
            b = plant(x + h / 2 * a, u)
            c = plant(x + h / 2 * b, u)
            d = plant(x + h * c, u)
            x = x + h / 6 * (a + 2 * b + 2 * c + d)

    def loop(z):
        y, v, integral = z
        e = y - step
        u = -(gains.kp * e + gains.ki * integral + gains.kd * v)
        return np.array([v, (k_f * u - damping * v) / mass, e])

    z = np.zeros(3)
    continuous = []
    h = TS / 20
    for _ in range(n):
        continuous.append(z[0])
        for _ in range(20):
            a = loop(z)
            b = loop(z + h / 2 * a)
            c = loop(z + h / 2 * b)
            d = loop(z + h * c)
            z = z + h / 6 * (a + 2 * b + 2 * c + d)
    assert np.max(np.abs(np.array(discrete) - np.array(continuous))) < 0.03 * step
    assert abs(discrete[-1] - step) < 1e-3 * step


def test_pid_output_fields_and_saturation():
    """The diagnostics carry the documented meanings; the command saturates."""
    g = pole_placement_pid(10.0, 100.0, 100.0, 100.0)
    pid = KernelAxisController(LAW_PID, pid_kernel_params(g, TS, u_max=2.0, lam=5.0))
    out = pid.step(0.01, 0.02, 0.0, 0.0, 0.25)
    assert out.s == 5.0 * 0.01 + 0.02 and out.phi == 0.0 and out.rho == 0.0
    assert out.v == 0.0 and out.u_ilc == 0.25
    assert out.u == -2.0 and out.u_st < -2.0
    assert pid.state[PS_Z] == 0.0  # e > 0 with u saturated low: integrating would wind up, so no
    out = pid.step(-1e-4, 0.0, 0.0, 0.0, -5.0)  # saturated low again, but e < 0 unwinds
    assert out.u == -2.0 and pid.state[PS_Z] == -TS * 1e-4


def test_butterworth_dc_gain_is_one():
    """b0 + b1 + b2 = 1 + a1 + a2 (unit DC gain)."""
    (b0, b1, b2), (a1, a2) = butterworth2(40.0, TS)
    assert math.isclose(b0 + b1 + b2, 1.0 + a1 + a2, rel_tol=1e-12)
    with pytest.raises(ValueError):
        butterworth2(600.0, TS)


def test_zero_phase_impulse_response_is_symmetric():
    """The forward-backward impulse response is symmetric about the impulse."""
    x = np.zeros(801)
    x[400] = 1.0
    y = zero_phase_lowpass(x, 30.0, TS)
    assert np.argmax(y) == 400
    assert np.allclose(y[400 - 150:400], y[401:401 + 150][::-1], atol=1e-12)
    assert y[400] < 0.5  # it really filters


def test_zero_phase_sine_is_not_delayed():
    """A 5 Hz sine through the 40 Hz Q keeps its phase (no delay) and its amplitude."""
    t = np.arange(3000) * TS
    x = np.sin(2 * math.pi * 5 * t)
    y = zero_phase_lowpass(x, 40.0, TS)
    inner = slice(500, 2500)
    in_phase = np.dot(y[inner], x[inner]) / np.dot(x[inner], x[inner])
    quad = np.cos(2 * math.pi * 5 * t)[inner]
    quadrature = np.dot(y[inner], quad) / np.dot(quad, quad)
    assert abs(in_phase - 1.0) < 0.01
    assert abs(quadrature) < 1e-6
    one_way = zero_phase_lowpass(np.column_stack([x, x]), 40.0, TS)
    assert np.array_equal(one_way[:, 0], y) and np.array_equal(one_way[:, 1], y)
    assert np.allclose(zero_phase_lowpass(np.full(100, 0.3), 10.0, TS), 0.3, rtol=1e-12)


def test_pd_ilc_update_formula():
    """f_{i+1} = Q[f_i - (lp e(k+1) + ld e'(k+1))]; Q = 1 at cutoff 0."""
    rng = np.random.default_rng(1)
    f, e, ed = rng.normal(size=(3, 50, 3))
    lp, ld = np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.2, 0.3])
    got = pd_ilc_update(f, e, ed, lp, ld, 1, 0.0, TS)
    for k in range(50):
        j = min(k + 1, 49)
        assert np.allclose(got[k], f[k] - (lp * e[j] + ld * ed[j]), rtol=0, atol=1e-15)
    filtered = pd_ilc_update(f, e, ed, lp, ld, 1, 40.0, TS)
    assert np.array_equal(filtered, zero_phase_lowpass(got, 40.0, TS))
    assert np.array_equal(lead(e, 0), e)


def _metrics(records):
    return [r.metrics() for r in records]


def test_learning_off_is_bit_identical_to_the_paper_update():
    """Options off (default, explicit, or not yet started) give the paper's floats."""
    scenario = load_scenario()
    assert scenario.learning == PAPER_LEARNING
    fingerprint = scenario.learning_fingerprint()
    memories = []
    paper = run_offline(scenario, 4, on_trial=lambda r, m: memories.append(m.profile),
                        update=lambda record, memory: record.next_memory(fingerprint))
    default_memories = []
    default = run_offline(scenario, 4, on_trial=lambda r, m: default_memories.append(m.profile))
    assert _metrics(paper) == _metrics(default)
    assert all(np.array_equal(a, b) for a, b in zip(memories, default_memories))
    explicit = load_scenario(None, ['learning.memory_filter_cutoff:=0.0',
                                    'learning.gain_decay:=1.0'])
    assert _metrics(run_offline(explicit, 4)) == _metrics(paper)
    later = load_scenario(None, ['learning.memory_filter_cutoff:=10.0',
                                 'learning.start_trial:=4'])
    assert _metrics(run_offline(later, 4)) == _metrics(paper)  # shapes m_5 onwards only
    assert 'learning' in scenario.to_dict()


def test_convergence_rule():
    """First iteration from which RMSE stays within 2x the best, held >= 3 iterations."""
    rule = methods.iterations_to_converge
    assert rule([1.0, 0.11, 0.05, 0.06, 0.09, 0.08]) == 3
    assert rule([1.0, 0.1, 0.05, 0.06, 0.2]) is None
    assert rule([1.0, 0.5, 0.05, 0.06]) is None  # held only 2 iterations
    assert rule([0.3, 0.3]) == 1
    assert rule([1.0, float('nan')]) is None


def _read_csv(path):
    with open(path, newline='') as handle:
        return list(csv.DictReader(handle))


def test_compare_writes_tables_and_figures(tmp_path):
    """gantry-compare on tiny settings: every method, one table and figure per metric."""
    out = tmp_path / 'cmp'
    # --jobs 0: serially, as before the Dask runner (test_dask_sweep runs compare on Dask).
    assert compare.main(['--out', str(out), '--trials', '2', '--set', TINY[0], '--set', TINY[1],
                         '--jobs', '0', '--quiet']) == 0
    for name in ('accuracy_rmse', 'accuracy_maxae', 'accuracy_maxae_ex', 'accuracy_maxae_ey',
                 'chattering', 'chattering_x1', 'chattering_x2', 'chattering_y', 'peak_current',
                 'convergence'):
        assert (out / f'{name}.md').is_file() and (out / f'{name}.csv').is_file()
    for name in ('accuracy', 'chattering', 'peak_current', 'convergence'):
        assert (out / f'{name}.png').stat().st_size > 1000
    rows = _read_csv(out / 'convergence.csv')
    assert [r['method'] for r in rows] == list(methods.METHODS)
    assert all(r['status'] == 'complete' for r in rows)
    accuracy = _read_csv(out / 'accuracy_rmse.csv')
    assert len(accuracy) == 2
    assert float(accuracy[1]['gist_ilc']) < float(accuracy[0]['gist_ilc'])  # it learns
    assert accuracy[0]['st'] == accuracy[1]['st']  # no learning: the same trial twice
    assert 'Convergence rule' in (out / 'convergence.md').read_text()
    for r in rows:  # the score: the worst of e_d, e_x and e_y over the run, tv_u per axis
        worst = {e: float(r[k]) for e, k in scores.SCORE_KEYS.items()}
        assert float(r['worst_error']) == max(worst.values()) == worst[r['judged_by']]
        assert all(float(r[f'final_tv_u_{a}']) > 0.0 for a in ('x1', 'x2', 'y'))
    assert compare.main(['--out', str(out), '--trials', '2']) == 2  # not empty: refused


def test_sweep_runs_in_parallel_and_writes_its_table(tmp_path):
    """gantry-sweep on tiny settings with 2 jobs: one row per scenario."""
    out = tmp_path / 'sweep'
    assert sweep_cli.main(['--out', str(out), '--trials', '2', '--jobs', '2',
                           '--set', TINY[0], '--set', TINY[1], '--quiet']) == 0
    rows = _read_csv(out / 'sweep.csv')
    # The numbers themselves are checked in tests/test_readme_tables.py (the manual's sweep table, docs/tuning.md).
    assert [r['scenario'] for r in rows] == list(scenarios.PERTURBATIONS)
    swept = scenarios.sweep_scenarios(load_scenario())
    base = swept['nominal']
    assert all(s.gain_blocks == base.gain_blocks for s in swept.values())
    assert swept['mass_x1.3'].plant.m_e == pytest.approx(1.3 * base.plant.m_e)
    assert swept['encoder_1um'].plant.encoder_resolution == 1e-6


def test_baseline_memory_shapes():
    """The PID law keeps m = 0; the PD-ILC law learns a non-zero feedforward."""
    scenario = load_scenario(None, TINY).with_law('pid_ilc')
    fp = scenario.learning_fingerprint()
    memories = []
    run_offline(scenario, 2, lambda r, m: memories.append(m))
    assert isinstance(memories[0], LearningMemory) and memories[0].fingerprint == fp
    assert np.any(memories[0].profile != 0.0)
    pid = scenario.with_law('pid')
    memories = []
    run_offline(pid, 2, lambda r, m: memories.append(m))
    assert not np.any(memories[0].profile) and not np.any(memories[1].profile)


def test_learning_options_are_validated():
    """gain_decay must be in (0, 1]; start_trial >= 1."""
    from gantry_common.spec import ConfigError
    with pytest.raises(ConfigError):
        LearningOptions(memory_filter_cutoff=0.0, gain_decay=1.5, start_trial=1)
    with pytest.raises(ConfigError):
        load_scenario(None, ['learning.start_trial:=0'])
