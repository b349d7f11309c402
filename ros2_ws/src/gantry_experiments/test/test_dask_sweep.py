"""
Tests of the Dask runner (gantry_experiments.studies.parallel) and the Monte Carlo sweep.

One LocalCluster of two workers is shared by the module (a start costs 1-3 s); the runs
are short (300 samples, 2 trials). Offline only (no ROS).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import signal
import time
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import psutil
import pytest

from gantry_experiments.cli import sweep as sweep_cli
from gantry_experiments.studies import methods, montecarlo, outputs, parallel, scenarios, sweep
from ilc_core.scenario_file import load_scenario

TINY = ['samples_per_trial:=300', 'timing.allow_short_trial:=true']


@pytest.fixture(scope='module')
def runner() -> Iterator[parallel.Runner]:
    """Yield a runner on a two-worker LocalCluster, closed after the module."""
    with parallel.connect(parallel.Plan(jobs=2, quiet=True)) as shared:
        yield shared


def _numbers(results: list[dict[str, Any]]) -> str:
    """Return the results without their wall times, as exact text (repr floats, NaN too)."""
    return json.dumps([{k: v for k, v in r.items() if k != 'seconds'} for r in results],
                      sort_keys=True)


def test_batches_cover_every_job_once():
    """Batches are consecutive and cover range(n); the default size is capped."""
    assert [list(b) for b in parallel.batches(5, 2)] == [[0, 1], [2, 3], [4]]
    assert parallel.batches(0, 3) == []
    assert parallel.batch_size_for(12, 2) == 1
    assert parallel.batch_size_for(1000, 2) == parallel.MAX_BATCH
    assert parallel.batch_size_for(100, 2) == 7
    assert parallel.batch_size_for(100, 2, 30) == 30


def test_progress_bar_in_a_log_prints_one_line_per_tenth():
    """Off a terminal the tqdm bar prints its start and each tenth; disabled, nothing."""
    stream = io.StringIO()
    bar = parallel.Progress(20, 40, 'plants', True, stream)
    for n in range(1, 21):
        bar.update(n, 2 * n)
    bar.close()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 11 and lines[0].startswith('plants |' + ' ' * 30 + '| 0/20 tasks')
    assert lines[-1].startswith('plants |' + '#' * 30 + '| 20/20 tasks, 40/40 runs, elapsed ')
    assert all(line.endswith(' s') for line in lines)  # the elapsed time, labelled
    quiet = io.StringIO()
    parallel.Progress(5, 5, 'x', False, quiet).update(5, 5)
    assert quiet.getvalue() == ''


def test_dask_sweep_equals_the_serial_sweep(runner):
    """The sweep on 2 workers, 1 or 5 scenarios per task, gives the serial numbers exactly."""
    base = load_scenario(None, TINY)
    serial, _ = sweep.run_sweep(base, 2)
    assert [r['scenario'] for r in serial] == list(scenarios.PERTURBATIONS)
    for size in (1, 5):
        batched = parallel.Runner(runner.client, batch_size=size)
        results, _ = sweep.run_sweep(base, 2, batched)
        assert _numbers(results) == _numbers(serial)


def test_dask_compare_equals_the_serial_compare(runner):
    """Every compare method on the cluster gives the serial numbers exactly."""
    scenario = load_scenario(None, TINY)
    serial = methods.run_all(scenario, 2)
    assert _numbers(methods.run_all(scenario, 2, runner=runner)) == _numbers(serial)


def test_monte_carlo_is_reproducible_from_the_seed(runner):
    """Same seed: the same plants and numbers, serial or batched; another seed differs."""
    base = load_scenario(None, TINY)
    first, _ = sweep.run_monte_carlo(base, 6, 5, 2, parallel.Runner(runner.client, 4))
    again, _ = sweep.run_monte_carlo(base, 6, 5, 2, parallel.Runner(runner.client, 1))
    serial, _ = sweep.run_monte_carlo(base, 6, 5, 2)
    assert _numbers(first) == _numbers(again) == _numbers(serial)
    assert [p['plant'] for p in first] == list(range(6))
    other, _ = sweep.run_monte_carlo(base, 6, 6, 2, runner)
    assert [p['draw'] for p in other] != [p['draw'] for p in first]
    assert [p['final_rmse'] for p in other] != [p['final_rmse'] for p in first]


def test_drawn_parameters_stay_in_their_ranges():
    """Every factor is inside its range, the draw is prefix-stable, the gains are kept."""
    draws = scenarios.draw_plants(2000, 3)
    values = {name: np.array([d[name] for d in draws]) for name in scenarios.DRAWN}
    for name in scenarios.UNIFORM:
        assert 0.7 <= values[name].min() and values[name].max() <= 1.3
        assert values[name].min() < 0.72 and values[name].max() > 1.28  # it spans the range
    for name in scenarios.LOG_UNIFORM:
        logs = np.log2(values[name])
        assert -1.0 <= logs.min() and logs.max() <= 1.0
        assert abs(np.median(logs)) < 0.1  # log-uniform: the median factor is about 1
    sigma = values['random_force_std']
    assert 0.0 <= sigma.min() and sigma.max() <= 1.0 and abs(sigma.mean() - 0.5) < 0.05
    assert scenarios.draw_plants(5, 3) == draws[:5]
    assert scenarios.draw_plants(5, 4) != draws[:5]
    base = load_scenario()
    d = draws[0]
    s = scenarios.monte_carlo_scenario(base, d)
    assert s.gain_blocks == base.gain_blocks and s.learning == base.learning
    assert s.plant.m_c == base.plant.m_c * d['m_c']
    assert s.plant.gamma_e == base.plant.gamma_e * d['gamma_e']
    assert s.plant.k_v == base.plant.k_v * d['k_v']
    assert s.plant.coulomb_friction == tuple(
        f * d[a] for f, a in zip(base.plant.coulomb_friction, scenarios.FRICTION_AXES))
    assert s.plant.random_force_std == d['random_force_std']
    assert s.plant.random_seed == base.plant.random_seed


def test_drawn_limits_keep_the_factors_and_stay_in_their_ranges():
    """A realistic draw is draw_plants' plant plus limits in their ranges, each spanned."""
    draws = scenarios.draw_limits(2000, 3)
    assert [{k: d[k] for k in scenarios.DRAWN} for d in draws] == scenarios.draw_plants(2000, 3)
    values = {name: np.array([d[name] for d in draws]) for name in scenarios.LIMITS_DRAWN}
    delays, counts = np.unique(values['command_delay'], return_counts=True)
    assert delays.tolist() == list(scenarios.DELAYS)
    assert counts.min() > 0.9 * 2000 / len(delays)  # equally likely
    for name, (low, high) in (('amplifier_bandwidth', scenarios.BANDWIDTH_RANGE),
                              ('mode_frequency', scenarios.MODE_RANGE),
                              ('mode_damping', scenarios.MODE_DAMPING_RANGE),
                              ('mode_mass_fraction', scenarios.MODE_FRACTION_RANGE),
                              ('encoder_noise', (0.0, scenarios.NOISE_MAX))):
        span = high - low
        assert low <= values[name].min() < low + 0.01 * span, name
        assert high - 0.01 * span < values[name].max() <= high, name
    logs = np.log(values['mode_frequency'])
    assert abs(np.median(logs) - np.log(np.sqrt(np.prod(scenarios.MODE_RANGE)))) < 0.1
    assert scenarios.draw_limits(5, 3) == draws[:5]
    base = load_scenario()
    d = draws[0]
    s = scenarios.monte_carlo_scenario(base, d)
    assert s.plant.command_delay == int(d['command_delay'])
    assert s.plant.amplifier_bandwidth == d['amplifier_bandwidth']
    assert s.plant.encoder_noise == d['encoder_noise']
    assert s.plant.mode_frequency == (d['mode_frequency'],) * 3
    assert s.plant.mode_damping == (d['mode_damping'],) * 3
    assert s.plant.mode_mass_fraction == (d['mode_mass_fraction'],) * 3
    assert s.plant.k_v == base.plant.k_v * d['k_v']
    plain = scenarios.monte_carlo_scenario(base, scenarios.draw_plants(1, 3)[0])
    assert plain.plant.command_delay == 0 and plain.plant.mode_frequency == (0.0,) * 3


def _csv(path: Path) -> list[dict[str, str]]:
    """Return the rows of a CSV file."""
    return list(csv.DictReader(io.StringIO(path.read_text())))


def test_monte_carlo_outputs_parse_back(runner, tmp_path):
    """gantry-sweep --monte-carlo on the shared cluster: the percentiles read back."""
    out = tmp_path / 'mc'
    address = runner.client.scheduler.address
    assert sweep_cli.main(['--out', str(out), '--monte-carlo', '6', '--seed', '2', '--trials', '2',
                           '--set', TINY[0], '--set', TINY[1], '--scheduler', address,
                           '--quiet']) == 0
    rows = _csv(out / 'montecarlo.csv')
    assert [r['statistic'] for r in rows] == list(montecarlo.STATISTICS)
    plants = _csv(out / 'montecarlo_plants.csv')
    assert [int(p['plant']) for p in plants] == list(range(6))
    record = json.loads((out / 'montecarlo.json').read_text())
    assert record['seed'] == 2 and len(record['plants']) == 6
    assert 'final_tv_u_sum' in rows[0] and 'final_tv_u' not in rows[0]  # labelled as a sum
    for metric in ('final_rmse', 'final_maxae', 'final_tv_u'):
        column = [float(r[outputs.column(metric)]) for r in rows]
        assert column == sorted(column)
        values = [float(p[outputs.column(metric)]) for p in plants if p['status'] == 'complete']
        assert column[0] == min(values) and column[-1] == max(values)
        assert math.isclose(column[3], float(np.median(values)), rel_tol=1e-12)
        assert record['summary']['percentiles'][metric]['p50'] == column[3]
    assert all(r['iterations_to_converge'] == montecarlo.NEVER
               or int(r['iterations_to_converge']) >= 1 for r in rows)
    assert record['summary']['complete'] + record['summary']['diverged'] == 6
    assert (out / 'montecarlo.png').stat().st_size > 1000
    assert 'Monte Carlo: 6 random plants (seed 2)' in (out / 'montecarlo.md').read_text()
    assert sweep_cli.main(['--out', str(tmp_path / 'x'), '--seed', '2']) == 2  # needs -monte-carlo


def test_diverging_plants_are_counted_and_listed(runner, tmp_path):
    """The paper's literal flexure sign trips every plant: listed, no percentiles, no crash."""
    out = tmp_path / 'mc'
    assert sweep_cli.main(['--out', str(out), '--monte-carlo', '3', '--trials', '1',
                           '--set', 'samples_per_trial:=600', '--set',
                           'timing.allow_short_trial:=true', '--set',
                           'plant.flexure_sign:=literal', '--scheduler',
                           runner.client.scheduler.address, '--quiet', '--no-figures']) == 0
    summary = json.loads((out / 'montecarlo.json').read_text())['summary']
    assert summary['diverged'] == 3 and summary['complete'] == 0
    assert [d['plant'] for d in summary['diverged_plants']] == [0, 1, 2]
    assert all(d['status'].startswith('diverged') for d in summary['diverged_plants'])
    assert all(r['final_rmse'] == '' for r in _csv(out / 'montecarlo.csv'))
    assert 'plant 2 after 0 trial(s): diverged' in (out / 'montecarlo.md').read_text()


def test_percentiles_rank_never_above_every_iteration():
    """Iterations to converge: order statistics, 'never' above all; diverged left out."""
    def plant(i, its, status='complete'):
        return {'plant': i, 'status': status, 'trials_run': 5, 'final_rmse': 1e-5 * (i + 1),
                'final_maxae': 2e-5, 'final_tv_u': 10.0, 'iterations_to_converge': its}

    plants = [plant(0, 1), plant(1, 2), plant(2, None), plant(3, None), plant(4, 3),
              plant(5, None, 'diverged: trial 2 aborted')]
    summary = montecarlo.summarize(plants)
    its = summary['percentiles']['iterations_to_converge']
    assert its['min'] == 1 and its['p25'] == 2 and its['p50'] == 3
    assert its['p75'] == its['max'] == montecarlo.NEVER
    assert summary['never_converged'] == 2 and summary['diverged'] == 1
    assert summary['percentiles']['final_rmse']['max'] == 5e-5  # plant 5 is left out


def test_a_ctrl_c_during_the_start_is_raised_after_it():
    """A SIGINT inside the deferral is held back, then raised as KeyboardInterrupt."""
    reached = []
    before = signal.getsignal(signal.SIGINT)  # SIG_IGN when the suite runs in the background
    with pytest.raises(KeyboardInterrupt):
        with parallel._sigint_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # the Python handler runs here: it must only record
            reached.append(True)
    assert reached
    assert signal.getsignal(signal.SIGINT) is before


def test_the_local_cluster_closes_on_ctrl_c():
    """A KeyboardInterrupt inside connect() stops every worker process of the cluster."""
    before = {p.pid for p in psutil.Process().children(recursive=True)}
    with pytest.raises(KeyboardInterrupt):
        with parallel.connect(parallel.Plan(jobs=1, quiet=True)) as local:
            workers = set(local.client.run(lambda: psutil.Process().pid).values())
            assert workers and not workers & before
            raise KeyboardInterrupt
    gone, alive = psutil.wait_procs([psutil.Process(p) for p in workers if
                                     psutil.pid_exists(p)], timeout=5)
    assert not alive
