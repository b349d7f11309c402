"""
The manual's statements on the packaged NO-ILC design on the fixed realistic-tuned PID
(docs/tuning.md, "Learning designed on the fixed PID"), checked on the runs of
bench/learning_goal.py: on every realistic scenario of the matrix, on held-out realistic
draws, and against the same design without its friction term or with a higher Q.
Every run is offline and deterministic.
"""

import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))
import learning_goal  # noqa: E402

from gantry_experiments.studies import scenarios  # noqa: E402
from ilc_core.scenario_file import load_scenario  # noqa: E402

TRIALS, FIRST = 100, 10
DRAWS, DRAW_TRIALS, SEED = 12, 50, 11
ERRORS = ('e_d', 'e_x', 'e_y')
PACKAGED_FILE = learning_goal.gain_file('noilc', 'packaged')
TIME_INVARIANT = ['noilc.model_coulomb_friction:=[0.0, 0.0, 0.0]']
"""The packaged design without friction in its model."""
MATRIX_CHOSEN = ['noilc.model_coulomb_friction:=[5.0, 6.0, 4.0]', 'noilc.q_cutoff:=25',
                 'noilc.input_weight:=10', 'noilc.change_weight:=300']
"""The design chosen on the matrix's scenarios alone (the page's --set arguments)."""
FLOOR_DESIGN = ['noilc.q_cutoff:=80', 'noilc.q_passes:=1', 'noilc.input_weight:=0',
                'noilc.change_weight:=100', 'noilc.model_coulomb_friction:=[5.0, 6.0, 4.0]']
"""A design for a plant without the 50 Hz mode (the page's --set arguments)."""
PAGE = ROOT / 'docs' / 'tuning.md'
PID_RUNS: dict[str, dict] = {}


def design_base(overrides=()):
    """Return the default scenario with the packaged NO-ILC file, then ``overrides``."""
    return load_scenario([PACKAGED_FILE], list(overrides))


def compare(name: str, scenario, overrides=(), trials: int = TRIALS, block=None):
    """Return the bench's comparison of the design (the packaged file, then ``overrides``, or
    ``block``) with the PID alone on ``scenario``; the PID's runs are reused by name."""
    base = design_base(overrides)
    feedback, alone = learning_goal.fixed_feedback('noilc', base)
    law_block = base.gain_blocks['noilc'] if block is None else block
    return learning_goal.compare(scenario.with_law('noilc', law_block), 'noilc', feedback,
                                 alone, trials, FIRST, PID_RUNS, f'{name}/{trials}')


def factors(run) -> dict[str, float]:
    """Return the PID's worst error over the design's, per error."""
    return {e: run[0][e] / run[1][e] for e in ERRORS}


def held_out():
    """Return the page's held-out realistic draws, by name."""
    base = load_scenario()
    return {f'draw {i}': scenarios.monte_carlo_scenario(base, d)
            for i, d in enumerate(scenarios.draw_limits(DRAWS, SEED))}


@pytest.fixture(scope='module')
def matrix_runs():
    """Return {scenario: compare(...)} of the packaged design on every realistic scenario."""
    named = scenarios.named_scenarios(load_scenario())
    return {name: compare(name, named[name]) for name in scenarios.REALISTIC_SCENARIOS}


def um(value: float) -> str:
    """Return a worst MaxAE (m) in µm as the page's tables print it: 3 significant digits."""
    text = f'{value * 1e6:#.3g}'
    return text.rstrip('.')


def test_the_packaged_file_is_the_design_on_the_fixed_pid():
    """Its feedback is the packaged PID's exactly; its model has half the nominal friction."""
    base = design_base()
    feedback, _ = learning_goal.fixed_feedback('noilc', base)
    design = base.gain_blocks['noilc']
    for name, value in feedback.items():
        assert getattr(design, name) == value, name
    nominal = base.plant.coulomb_friction
    assert design.model_coulomb_friction == tuple(0.5 * f for f in nominal)
    assert design.model_friction_velocity == base.plant.friction_velocity
    assert (design.q_cutoff, design.q_passes, design.input_weight, design.change_weight) == (
        20.0, 2, 30.0, 1000.0)


def test_the_page_shows_the_commands():
    """The page gives the bench commands that reproduce its NO-ILC figures."""
    text = ' '.join(PAGE.read_text().split())
    floor = ('python bench/learning_goal.py --law noilc --gains packaged '
             + ' '.join(f'--set {o}' for o in FLOOR_DESIGN).replace(', ', ',')
             + ' --scenarios realistic,encoder_noise_10nm')
    for command in (floor, 'python bench/learning_goal.py --law noilc --gains packaged',
                    'python bench/learning_goal.py --law noilc --gains packaged --draws 12 '
                    '--seed 11 --trials 50',
                    'python bench/learning_goal.py --law noilc --gains packaged '
                    + ' '.join(f'--set {o}' for o in MATRIX_CHOSEN).replace(', ', ',')):
        assert command in text, command


def test_the_page_table_is_what_the_runs_give(matrix_runs):
    """Each row of the page's NO-ILC table: the PID's errors, the design's, the factors."""
    text = PAGE.read_text()
    for name in ('realistic', 'realistic_delay_2', 'realistic_mode_50Hz', 'mode_50Hz'):
        baseline, design, status, _ = matrix_runs[name]
        assert status == 'complete', name
        ratio = factors(matrix_runs[name])
        row = (' | ' + ' / '.join(um(baseline[e]) for e in ERRORS) + ' | '
               + ' / '.join(um(design[e]) for e in ERRORS) + ' | '
               + ' / '.join(f'{ratio[e]:.1f}' for e in ERRORS) + ' |')
        assert row in text, (name, row)


def test_it_completes_every_realistic_scenario_and_wins_by_the_page_s_ranges(matrix_runs):
    """All 11 complete; 18-20x in e_d, 22-32x in e_x and e_y on the seven others; 10x or more
    in every error on the nine without the 50 Hz mode; 3.3-4.3 um of e_d with it."""
    assert all(run[2] == 'complete' for run in matrix_runs.values())
    others = [n for n in matrix_runs if 'mode_50Hz' not in n and n not in (
        'realistic', 'realistic_delay_2')]
    assert len(others) == 7
    for name in others:
        ratio = factors(matrix_runs[name])
        assert 18.0 < ratio['e_d'] < 20.0, name
        assert all(22.0 < ratio[e] < 32.0 for e in ('e_x', 'e_y')), name
    for name, run in matrix_runs.items():
        below_ten = [e for e, r in factors(run).items() if r < 10.0]
        assert (below_ten != []) == ('mode_50Hz' in name), name
        if 'mode_50Hz' in name:
            assert 3.3e-6 < run[1]['e_d'] < 4.3e-6, name


def test_friction_in_the_model_converges_in_5_trials_instead_of_20(matrix_runs):
    """With it e_d at trial 5 is within 10 % of trial 100's; without, trial 10's is more than
    3x and trial 20's within 10 %; the worst over 10-100 is 3.2x higher without."""
    scenario = scenarios.named_scenarios(load_scenario())['realistic']
    with_friction = [row['maxae'] for row in matrix_runs['realistic'][3]]
    lti = compare('realistic', scenario, TIME_INVARIANT)
    without = [row['maxae'] for row in lti[3]]
    assert lti[2] == 'complete'
    assert with_friction[4] < 1.1 * with_friction[-1] and with_friction[3] > 1.1 * with_friction[-1]
    assert without[9] > 3.0 * without[-1] and without[19] < 1.1 * without[-1]
    assert 3.15 < lti[1]['e_d'] / matrix_runs['realistic'][1]['e_d'] < 3.25


def test_on_held_out_draws_it_completes_11_of_12():
    """Draw 4 diverges, draw 9 drifts and loses in e_d and e_y; the others win 5.8-24x in e_x,
    as does draw 9; the design chosen on the matrix diverges on 6 of them."""
    runs = {name: compare(name, s, trials=DRAW_TRIALS) for name, s in held_out().items()}
    assert [n for n, r in runs.items() if r[2] != 'complete'] == ['draw 4']
    assert [n for n, r in runs.items() if r[2] == 'complete' and factors(r)['e_d'] < 1.0] == [
        'draw 9']
    assert factors(runs['draw 9'])['e_y'] < 1.0
    e_x = [factors(r)['e_x'] for n, r in runs.items() if n != 'draw 4']
    assert 5.8 < min(e_x) and max(e_x) < 24.5
    chosen = {name: compare(name, s, MATRIX_CHOSEN, DRAW_TRIALS)[2]
              for name, s in held_out().items()}
    assert sum(status != 'complete' for status in chosen.values()) == 6


def test_the_design_chosen_on_the_matrix_wins_12x_on_all_11(matrix_runs):
    """With the nominal friction and a 25 Hz Q it beats the PID by 12x or more everywhere."""
    named = scenarios.named_scenarios(load_scenario())
    for name in scenarios.REALISTIC_SCENARIOS:
        run = compare(name, named[name], MATRIX_CHOSEN)
        assert run[2] == 'complete', name
        assert min(factors(run).values()) > 12.0, name


def test_the_noise_floor_of_one_sample_is_the_mean_absolute_noise():
    """One sample: E|e| = sqrt(2 / pi) times e's RMS: sigma / sqrt(2), sigma, sigma sqrt(3) / 2."""
    sigma = 1e-8
    floor = learning_goal.noise_floor(sigma, 1, 1, draws=40000, seed=3)
    rms = {'e_x': sigma / 2 ** 0.5, 'e_y': sigma, 'e_d': sigma * 3 ** 0.5 / 2}
    for error, value in rms.items():
        assert floor[error] == pytest.approx((2 / math.pi) ** 0.5 * value, rel=0.02), error


def test_without_the_50_hz_mode_a_design_comes_within_2_6x_of_the_noise_floor(matrix_runs):
    """Q at 80 Hz, the nominal friction: 1.3-2.6x the floor of 10 nm on both noisy scenarios,
    where the packaged design is 27-145x above it; with the 50 Hz mode it diverges."""
    named = scenarios.named_scenarios(load_scenario())
    floor = learning_goal.noise_floor(1e-8, load_scenario().timing.samples_per_trial,
                                      TRIALS - FIRST + 1)
    assert floor == pytest.approx({'e_d': 40.0e-9, 'e_x': 32.3e-9, 'e_y': 46.3e-9}, rel=0.01)
    for name in ('realistic', 'encoder_noise_10nm'):
        _, design, status, _ = compare(name, named[name], FLOOR_DESIGN)
        assert status == 'complete', name
        ratios = [design[e] / floor[e] for e in ERRORS]
        assert 1.25 < min(ratios) and max(ratios) < 2.6, (name, ratios)
        packaged = [matrix_runs[name][1][e] / floor[e] for e in ERRORS]
        assert 26.5 < min(packaged) and max(packaged) < 146.0, (name, packaged)
    assert compare('mode_50Hz', named['mode_50Hz'], FLOOR_DESIGN)[2].startswith('diverged')


MACHINE_Q = ['noilc.q_cutoff:=80.0']
"""The page's design on a model of each machine (with --model plant)."""


@pytest.fixture(scope='module')
def machine_runs():
    """Return {scenario: compare(...)} of the design with each scenario's plant limits."""
    named = scenarios.named_scenarios(load_scenario())
    base = design_base(MACHINE_Q)
    alone = learning_goal.fixed_feedback('noilc', base)[1]
    runs = {}
    for name in scenarios.REALISTIC_SCENARIOS:
        with_law = named[name].with_law('noilc', base.gain_blocks['noilc'])
        matched, _ = learning_goal.matched(with_law, alone)
        runs[name] = compare(name, named[name], MACHINE_Q, block=matched.gain_blocks['noilc'])
    return runs


def test_a_model_of_the_machine_wins_by_the_page_s_factors(machine_runs):
    """All 11 complete; 24.8x or more in every error, 187x or more without the 50 Hz mode
    alone; e_d within 2.1x of the floor on those ten, e_x and e_y 0.14-0.49 um, 3.1x above."""
    floor = learning_goal.noise_floor(scenarios.ENCODER_NOISE,
                                      load_scenario().timing.samples_per_trial,
                                      TRIALS - FIRST + 1)
    for name, run in machine_runs.items():
        assert run[2] == 'complete', name
        ratio = factors(run)
        assert min(ratio.values()) >= (24.8 if name == 'mode_50Hz' else 187.0), (name, ratio)
        if name == 'mode_50Hz':
            assert f"{run[1]['e_d'] * 1e6:.2f}" == '0.84' and um(run[0]['e_d']) == '20.9'
            continue
        assert run[1]['e_d'] < 2.1 * floor['e_d'], name
        for error in ('e_x', 'e_y'):
            assert 0.14e-6 <= run[1][error] < 0.495e-6, (name, error)
            assert run[1][error] > 3.1 * floor[error], (name, error)
    text = ' '.join(PAGE.read_text().split())
    assert ('python bench/learning_goal.py --law noilc --gains packaged --model plant '
            '--set noilc.q_cutoff:=80.0') in text


IDENTIFIED = ('mode_50Hz', 'realistic_mode_50Hz', 'realistic_delay_2')
"""The hardest matrix scenarios for a design on a fitted model: the mode, two samples."""


def test_a_model_fitted_to_each_machine_wins_by_10x_on_the_hardest_scenarios():
    """--model identified: measured under the PID, fitted, designed on the fit; 10x or more in
    every error on the two 50 Hz mode scenarios and on two samples of delay (the page has all
    11 from the bench)."""
    named = scenarios.named_scenarios(load_scenario())
    base = design_base(MACHINE_Q)
    alone = learning_goal.fixed_feedback('noilc', base)[1]
    for name in IDENTIFIED:
        with_law = named[name].with_law('noilc', base.gain_blocks['noilc'])
        fitted, text = learning_goal.identified(with_law, alone)
        block = fitted.gain_blocks['noilc']
        assert block.model_delay == named[name].plant.command_delay, (name, text)
        assert all(f == pytest.approx(50.0, rel=0.01) for f in block.model_mode_frequency) == (
            'mode_50Hz' in name), (name, text)
        run = compare(name, named[name], MACHINE_Q, block=block)
        assert run[2] == 'complete', (name, text)
        assert min(factors(run).values()) >= 10.0, (name, factors(run), text)
    text = ' '.join(PAGE.read_text().split())
    assert ('python bench/learning_goal.py --law noilc --gains packaged --model identified '
            '--set noilc.q_cutoff:=80.0') in text
