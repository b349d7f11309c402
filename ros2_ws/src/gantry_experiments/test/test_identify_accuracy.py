"""
gantry-identify against the analytic response of the model (docs/tools.md, gantry-identify).

The simulated trials (RK4 of the nonlinear equations, the delay line, the current loop's
substeps, the mode) and :mod:`ilc_core.frf_model` (matrix exponentials of the linearised
equations) are independent computations of the same loop; the estimate from the trials
must match the analytic PS, S and P on the lines whose coherence is above 0.99.
"""

import csv
import re
import stat

import numpy as np
import pytest

from gantry_common.files import DIR_MODE, FILE_MODE
from gantry_experiments.cli.identify import main
from gantry_experiments.identify.run import (IdentifyOptions, model_deviations,
                                             run_identification)
from gantry_experiments.studies.gains import packaged_tuned_folder, read_gain_file
from ilc_core.frf_model import deviation, scenario_response
from ilc_core.identify import measured_process_sensitivity
from ilc_core.scenario_file import load_scenario

LINEAR = ('plant.coulomb_friction:=[0.0,0.0,0.0]', 'plant.cogging_amplitude:=[0.0,0.0,0.0]')
LIMITS = ('plant.command_delay:=1', 'plant.amplifier_bandwidth:=1000.0',
          'plant.mode_frequency:=[80.0,100.0,120.0]', 'plant.mode_damping:=[0.02,0.02,0.02]',
          'plant.mode_mass_fraction:=[0.3,0.3,0.3]')
BOUND_DB = 0.001
BOUND_DEG = 0.01
"""The accuracy docs/tools.md states, from 3 to 199 Hz (the default lines)."""


def tuned_pid(*overrides: str):
    """Return the packaged scenario with ``overrides``, run by the packaged tuned PID."""
    scenario = load_scenario(None, overrides)
    law, gains = read_gain_file(packaged_tuned_folder() / 'pid.yaml', scenario)
    return gains.apply(scenario, law)


@pytest.mark.parametrize('overrides', [LINEAR, LINEAR + LIMITS],
                         ids=['ideal', 'delay_current_loop_mode'])
def test_estimate_matches_the_analytic_loop(overrides):
    """PS, S and P of every axis within 0.001 dB and 0.01 deg of the model, 3 to 199 Hz."""
    scenario = tuned_pid(*overrides)
    frf, _ = run_identification(scenario, IdentifyOptions())
    assert frf.freqs_hz[0] == 3.0 and frf.freqs_hz[-1] == 199.0
    assert np.min(frf.axis_coherence()) > 0.99
    ps, s, plant = scenario_response(scenario, frf.freqs_hz)
    for measured, model in ((frf.ps, ps), (frf.s, s), (frf.plant, plant)):
        for j in range(3):
            db, deg = deviation(measured[:, j, j], model[:, j, j])
            assert db < BOUND_DB and deg < BOUND_DEG, (j, db, deg)
    # The flexure couples X1 and X2: the off-diagonal PS is measured too, Y stays apart.
    assert np.max(np.abs(frf.ps[:, 0, 1] / ps[:, 0, 1] - 1.0)) < 1e-3
    assert np.max(np.abs(frf.ps[:, 2, :2])) < 1e-6 * np.max(np.abs(frf.ps[:, 2, 2]))


def test_encoder_noise_keeps_the_estimate_within_half_a_decibel():
    """0.3 um of encoder noise: coherence > 0.99 on every line, PS and P within 0.5 dB, 3 deg."""
    scenario = tuned_pid(*LINEAR, 'plant.encoder_noise:=3e-7')
    frf, _ = run_identification(scenario, IdentifyOptions())
    assert np.min(frf.axis_coherence()) > 0.99
    found = model_deviations(frf, scenario)
    assert max(d[0] for d in found) < 0.5 and max(d[2] for d in found) < 0.5, found
    assert max(d[1] for d in found) < 3.0 and max(d[3] for d in found) < 3.0, found
    assert max(d[0] for d in found) > BOUND_DB  # the noise is seen


def test_a_delay_the_model_leaves_out_is_measured():
    """The comparison can fail: a sample of delay left out of the model is 360 f Ts deg."""
    scenario = tuned_pid(*LINEAR, 'plant.command_delay:=1')
    frf, _ = run_identification(scenario, IdentifyOptions(f_max=20.0))
    _, _, plant = scenario_response(tuned_pid(*LINEAR), frf.freqs_hz)
    lag = -np.degrees(np.angle(frf.plant[:, 0, 0] / plant[:, 0, 0]))
    assert np.max(np.abs(lag - 360.0 * frf.freqs_hz * 1e-3)) < 0.01
    assert deviation(frf.plant[:, 0, 0], plant[:, 0, 0])[1] > 6.8


def test_friction_at_rest_biases_the_estimate_less_at_a_larger_excitation():
    """
    The nominal Coulomb friction, at rest: coherence stays above 0.99 (the response is
    periodic), yet PS departs from the linear model by up to 1.5 dB and 10 deg at 0.5 A RMS,
    and by 0.4 dB and 2.5 deg at 2 A (docs/tools.md); the smaller the excitation, the more.
    """
    scenario = tuned_pid('plant.cogging_amplitude:=[0.0,0.0,0.0]')
    worst = {}
    for rms in (0.5, 2.0):
        frf, _ = run_identification(scenario, IdentifyOptions(rms=rms))
        assert np.min(frf.axis_coherence()) > 0.99
        found = model_deviations(frf, scenario)
        worst[rms] = (max(d[0] for d in found), max(d[1] for d in found))
    assert 0.5 < worst[0.5][0] < 1.5 and 3.0 < worst[0.5][1] < 10.0
    assert worst[2.0][0] < 0.4 and worst[2.0][1] < 2.5


def test_the_tool_writes_the_responses_and_prints_the_summary(tmp_path, capsys):
    """frf.npz, frf.csv and bode.png; the measured PS reads back; the summary names the axes."""
    out = tmp_path / 'frf'
    assert main(['--out', str(out), '--set', LINEAR[0], '--set', LINEAR[1], '--periods', '3',
                 '--f-max', '50', '--model']) == 0
    printed = capsys.readouterr().out
    assert 'law pid, at rest, learning off' in printed
    for name in ('X1', 'X2', 'Y'):
        assert f'{name}: coherence > 0.99 on 24/24 lines (3-49 Hz)' in printed
        found = re.search(rf'^{name} against the model at rest: PS within (\S+) dB, (\S+) deg;',
                          printed, re.MULTILINE)
        assert found and float(found[1]) < BOUND_DB and float(found[2]) < BOUND_DEG, printed
    assert (out / 'bode.png').stat().st_size > 0
    assert stat.S_IMODE(out.stat().st_mode) == DIR_MODE
    assert {stat.S_IMODE(p.stat().st_mode) for p in out.iterdir()} == {FILE_MODE}
    freqs, ps = measured_process_sensitivity(out / 'frf.npz')
    assert ps.shape == (24, 3) and freqs[0] == 3.0
    with open(out / 'frf.csv', newline='') as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 24
    assert complex(float(rows[4]['ps_y_re']), float(rows[4]['ps_y_im'])) == pytest.approx(
        ps[4, 2], rel=1e-8)


def test_the_gist_hold_band_is_named_and_without_it_the_law_is_identified(tmp_path, capsys):
    """GIST with epsilon > 0 holds the feedforward: a warning; with epsilon = 0 it is coherent."""
    short = ['--periods', '2', '--f-max', '50', '--no-figure', '--scenario-law']
    assert main(['--out', str(tmp_path / 'held'), *short]) == 0
    captured = capsys.readouterr()
    assert 'warning' in captured.err and 'controller.epsilon:=0.0' in captured.err
    assert 'on 0/24 lines' in captured.out
    assert main(['--out', str(tmp_path / 'open'), *short, '--set',
                 'controller.epsilon:=0.0']) == 0
    captured = capsys.readouterr()
    assert 'warning' not in captured.err
    assert captured.out.count('on 24/24 lines') == 3


@pytest.mark.parametrize('args, words', [
    (['--periods', '1'], 'at least 2'),
    (['--f-min', '600', '--f-max', '700'], 'no line'),
    (['--scenario-law', '--model'], "law 'gist'"),
    (['--scenario-law', '--gains', 'x.yaml'], 'exclude'),
    (['--rms', '0'], 'rms'),
])
def test_bad_requests_are_refused(tmp_path, capsys, args, words):
    """Each unusable request exits 2 with a message that names it; nothing is written."""
    out = tmp_path / 'frf'
    assert main(['--out', str(out), *args]) == 2
    assert words in capsys.readouterr().err
    assert not out.exists()


def test_fit_prints_each_axis_s_limits_and_the_design_model(tmp_path, capsys):
    """--fit on the linear plant with a delay and a mode on Y: the lines and the --set line."""
    out = tmp_path / 'frf'
    mode = ['--set', 'plant.mode_frequency:=[0.0,0.0,80.0]', '--set',
            'plant.mode_damping:=[0.0,0.0,0.03]', '--set',
            'plant.mode_mass_fraction:=[0.2,0.2,0.25]']
    assert main(['--out', str(out), '--set', LINEAR[0], '--set', LINEAR[1], '--set',
                 'plant.command_delay:=1', *mode, '--fit', '--no-figure']) == 0
    printed = capsys.readouterr().out
    assert re.search(r'^X1 fitted: 1 samples of delay, no current loop, no mode;', printed,
                     re.MULTILINE), printed
    found = re.search(r'^Y fitted: 1 samples of delay, no current loop, a mode at (\S+) Hz '
                      r'\(damping ratio (\S+), mass fraction (\S+)\)', printed, re.MULTILINE)
    assert found, printed
    assert float(found[1]) == pytest.approx(80.0, rel=0.01)
    assert float(found[3]) == pytest.approx(0.25, rel=0.1)
    assert ('NO-ILC design model: --set noilc.model_delay:=1 --set '
            'noilc.model_amplifier_bandwidth:=0 --set noilc.model_mode_frequency:=[0.0,0.0,'
            in printed)
