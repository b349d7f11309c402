"""
End-to-end test of the offline experiment through the gantry-experiment entry point.

Six trials of the packaged scenario are run once per module into a temporary folder;
the paper's claims and the consistency of the results folder are checked on it.
"""

import csv
import math

import numpy as np
import pytest

from gantry_common.interface import AXES
from gantry_sim.reference import reference_profile
from gantry_experiments.cli.experiment import main
from ilc_core.scenario_file import load_scenario
from ilc_core.memory import load_memory, memory_file_name
from ilc_core.metrics import METRIC_KEYS
from ilc_core.results import (MEMORY_DIR, METRICS, SERIES_DIR, SUMMARY, load_summary,
                              read_series, series_file_name)

TRIALS = 6


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    """
    Run six trials into a fresh folder; return (folder, exit code).
    """
    out = tmp_path_factory.mktemp('offline') / 'run1'
    code = main(['--backend', 'offline', '--trials', str(TRIALS), '--out', str(out),
                 '--quiet'])
    return out, code


@pytest.fixture(scope='module')
def summary(run):
    """
    Return the summary.json of the run.
    """
    out, code = run
    assert code == 0
    return load_summary(out)


def test_run_completes(run, summary):
    """
    The run exits 0 and the summary holds one entry per iteration, 1..6.
    """
    assert run[1] == 0
    assert summary['status'] == 'complete'
    assert summary['backend'] == 'offline'
    assert summary['trials_requested'] == TRIALS
    assert [e['iteration'] for e in summary['iterations']] == list(range(1, TRIALS + 1))
    assert summary['config'] == load_scenario().to_dict()


def test_paper_claims(summary):
    """
    Learning cuts the trajectory RMSE >= 10x by iteration 4 and MaxAE <= 50 um at 6.

    The paper reports convergence within 4 iterations and a trajectory error within
    +-2e-5 m in the 6th; 5e-5 m leaves room for the unpublished friction and epsilon.
    """
    it = summary['iterations']
    assert it[0]['rmse'] / it[3]['rmse'] >= 10.0
    assert it[5]['maxae'] <= 5e-5
    # The per-axis tracking errors also fall by an order of magnitude.
    assert it[0]['maxae_ex'] / it[5]['maxae_ex'] >= 10.0
    assert it[0]['maxae_ey'] / it[5]['maxae_ey'] >= 10.0


def test_metrics_csv_matches_summary(run, summary):
    """
    metrics.csv holds exactly the numbers of summary.json (both are exact reprs).
    """
    out, _ = run
    with open(out / METRICS, newline='') as handle:
        rows = list(csv.reader(handle))
    assert tuple(rows[0]) == ('iteration',) + METRIC_KEYS
    assert len(rows) == TRIALS + 1
    for row, entry in zip(rows[1:], summary['iterations']):
        assert int(row[0]) == entry['iteration']
        for key, text in zip(METRIC_KEYS, row[1:]):
            assert float(text) == entry[key], key


def test_series_files(run, summary):
    """
    One series file per trial with N rows, the clock, the reference and the metrics.

    The trajectory error recomputed from the positions in the file with the paper's
    e_d = |(y1 + y2)/2 - yy| / sqrt(2) gives the summary's RMSE and MaxAE (to round-off:
    the same sum in another order).
    """
    out, _ = run
    scenario = load_scenario()
    timing = scenario.timing
    n = timing.samples_per_trial
    r, r_dot = reference_profile(scenario.reference, timing)
    files = sorted(p.name for p in (out / SERIES_DIR).iterdir())
    assert files == [series_file_name(i) for i in range(1, TRIALS + 1)]
    for entry in summary['iterations']:
        series = read_series(out / SERIES_DIR / series_file_name(entry['iteration']))
        assert all(column.shape == (n,) for column in series.values())
        assert np.array_equal(series['k'], np.arange(n))
        assert np.array_equal(series['t'], np.arange(n) * timing.sample_time)
        assert np.array_equal(series['r'], r)
        assert np.array_equal(series['r_dot'], r_dot)
        e_d = np.abs(0.5 * (series['pos_x1'] + series['pos_x2']) - series['pos_y'])
        e_d = e_d / math.sqrt(2.0)
        assert np.sqrt(np.mean(e_d ** 2)) == pytest.approx(entry['rmse'], rel=1e-12)
        assert np.max(e_d) == pytest.approx(entry['maxae'], rel=1e-12)
        # The trials start from rest at the origin.
        assert series['pos_x1'][0] == 0.0 and series['vel_y'][0] == 0.0


def test_memory_is_the_applied_feedforward(run):
    """
    memory_for_trial_(i+1) holds the u_ilc profile trial i applied, for every trial.
    """
    out, _ = run
    names = sorted(p.name for p in (out / MEMORY_DIR).iterdir())
    assert names == [memory_file_name(i) for i in range(2, TRIALS + 2)]
    for trial in (1, TRIALS):
        series = read_series(out / SERIES_DIR / series_file_name(trial))
        memory = load_memory(out / MEMORY_DIR / memory_file_name(trial + 1))
        assert memory.trial == trial + 1
        for axis in AXES:
            assert np.array_equal(memory.axis(axis), series[f'{axis}_u_ilc'])
        assert np.any(memory.profile != 0.0)


def test_second_run_is_identical(run, summary, tmp_path):
    """
    A second run into another folder gives the same iterations, bit for bit.
    """
    out = tmp_path / 'run2'
    assert main(['--backend', 'offline', '--trials', str(TRIALS), '--out', str(out),
                 '--quiet']) == 0
    assert load_summary(out)['iterations'] == summary['iterations']
    assert out != run[0]


def test_non_empty_folder_is_refused(run, summary, capsys):
    """
    Running into the folder of the first run returns 2, names it and changes nothing.
    """
    out, _ = run
    before = (out / SUMMARY).read_bytes()
    capsys.readouterr()
    assert main(['--backend', 'offline', '--trials', '1', '--out', str(out), '--quiet']) == 2
    err = capsys.readouterr().err
    assert str(out) in err
    assert 'not empty' in err
    assert (out / SUMMARY).read_bytes() == before


@pytest.mark.parametrize('override, name', [
    ('controller.bogus:=1', 'controller.bogus'),
    ('controller.lam:=-1', 'controller.lam'),
])
def test_bad_override_is_refused(tmp_path, capsys, override, name):
    """
    A bad --set returns 2 naming the parameter, before any output folder is made.
    """
    out = tmp_path / 'never'
    assert main(['--backend', 'offline', '--trials', '1', '--out', str(out),
                 '--set', override, '--quiet']) == 2
    assert name in capsys.readouterr().err
    assert not out.exists()


def test_zero_trials_is_refused(tmp_path, capsys):
    """
    --trials 0 returns 2 with a message naming --trials.
    """
    assert main(['--backend', 'offline', '--trials', '0', '--out', str(tmp_path / 'never')]) == 2
    assert '--trials' in capsys.readouterr().err


@pytest.mark.parametrize('backend', ['offline', 'graph'])
def test_resume_without_a_results_folder_is_refused_before_anything_starts(
        tmp_path, capsys, backend):
    """--resume of an absent or empty folder: one message, exit 2, nothing created."""
    for out in (tmp_path / 'absent', tmp_path / 'empty'):
        if out.name == 'empty':
            out.mkdir()
        assert main(['--backend', backend, '--trials', '1', '--out', str(out), '--resume',
                     '--quiet']) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and str(out) in lines[0], lines
        assert 'no results to resume' in lines[0]
        assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize('backend', ['offline', 'graph'])
def test_out_creates_only_its_last_folder(tmp_path, capsys, backend):
    """A missing parent of --out is named, and no folder is made."""
    out = tmp_path / 'a' / 'b' / 'run'
    assert main(['--backend', backend, '--trials', '1', '--out', str(out), '--quiet']) == 2
    err = capsys.readouterr().err
    assert f'the folder {tmp_path / "a" / "b"} does not exist' in err
    assert not (tmp_path / 'a').exists()
