"""
The manual's statements on learning designed on the fixed realistic-tuned PID (docs/tuning.md,
"Learning designed on the fixed PID"), checked on the runs of bench/learning_goal.py.

PD-ILC with the inverse learning filter, on the packaged 7.8 Hz PID kept as it is: over
iterations 10..100 it beats the PID alone by more than 6x in e_d and 19x in e_x and e_y on a
realistic scenario, and by more than 4.4x and 10x on one with two samples of delay for a design
model of one; with the 50 Hz mode it diverges. Every run is offline and deterministic.
"""

import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))
import learning_goal  # noqa: E402

from gantry_experiments.studies import scenarios  # noqa: E402
from gantry_experiments.tune import two_stage  # noqa: E402
from ilc_core import convergence  # noqa: E402
from ilc_core.scenario_file import load_scenario  # noqa: E402

INVERSE_DESIGN = ['pid_ilc.learning_filter:=inverse', 'pid_ilc.learning_gain:=1',
                  'pid_ilc.lead:=0', 'pid_ilc.q_cutoff:=25', 'pid_ilc.model_delay:=1',
                  'pid_ilc.model_amplifier_bandwidth:=2000',
                  'pid_ilc.inverse_regularization:=0.02']
"""The design the page shows, as the bench's --set arguments."""
TRIALS, FIRST = 100, 10


@pytest.fixture(scope='module')
def runs():
    """Return {scenario: the bench's comparison of the design with the PID alone}."""
    base = load_scenario(None, INVERSE_DESIGN)
    named = scenarios.named_scenarios(base)
    feedback, alone = learning_goal.fixed_feedback('pid_ilc', base)
    return {name: learning_goal.compare(named[name], 'pid_ilc', feedback, alone, TRIALS, FIRST)
            for name in scenarios.REALISTIC_SCENARIOS}


def test_the_page_shows_this_design_and_its_command():
    """The page's command is the bench's, with this design's parameters."""
    text = ' '.join((ROOT / 'docs' / 'tuning.md').read_text().split())
    command = ('python bench/learning_goal.py --law pid_ilc --trials 100 '
               + ' '.join(f'--set {o}' for o in INVERSE_DESIGN))
    assert command in text


def test_on_the_fixed_pid_learning_wins_by_the_factors_the_page_states(runs):
    """realistic: > 6.5x in e_d, > 20x in e_x and e_y; two samples of delay: > 4.4x, 19x, 10.5x."""
    factors = {'realistic': (6.5, 20.0, 20.0), 'realistic_delay_2': (4.4, 19.0, 10.5)}
    for name, least in factors.items():
        baseline, design, status, _ = runs[name]
        assert status == 'complete', name
        for error, factor in zip(('e_d', 'e_x', 'e_y'), least):
            assert factor < baseline[error] / design[error] < (7.4 if error == 'e_d' else 23.0)
        assert 115e-6 < baseline['e_x'] < 121e-6  # the PID alone: its common lag


def test_on_the_other_scenarios_it_wins_by_the_range_the_page_states(runs):
    """6.4-7.4x in e_d, 19-23x in e_x and e_y, where the mode is not at 50 Hz."""
    others = [n for n in runs if 'mode_50Hz' not in n and n not in (
        'realistic', 'realistic_delay_2')]
    assert len(others) == 7
    for name in others:
        baseline, design, status, _ = runs[name]
        assert status == 'complete', name
        assert 6.4 < baseline['e_d'] / design['e_d'] < 7.4, name
        for error in ('e_x', 'e_y'):
            assert 19.0 < baseline[error] / design[error] < 23.0, (name, error)


def test_with_the_50_hz_mode_the_same_design_diverges(runs):
    """Its error grows far past the PID's, alone or in the realistic combination."""
    for name in ('mode_50Hz', 'realistic_mode_50Hz'):
        baseline, design, _, _ = runs[name]
        worse = [e for e in ('e_d', 'e_x', 'e_y')
                 if not math.isfinite(design[e]) or design[e] > baseline[e]]
        assert worse == ['e_d', 'e_x'] or worse == ['e_d', 'e_x', 'e_y'], name
        assert design['e_x'] > 8 * baseline['e_x'], name


def test_the_convergence_condition_on_the_plant_flags_the_50_hz_mode_and_a_two_sample_delay():
    """It holds where the runs converge; fails with the mode, where they diverge; and fails,
    conservatively, with two samples of delay, where 100 trials still hold (it is sufficient
    for monotone convergence, not necessary)."""
    base = load_scenario(None, INVERSE_DESIGN)
    named = scenarios.named_scenarios(base)
    feedback, _ = learning_goal.fixed_feedback('pid_ilc', base)
    verdicts = {name: convergence.check(two_stage.with_feedback(named[name], 'pid_ilc', feedback)
                                        .with_law('pid_ilc'), 'plant')
                for name in scenarios.REALISTIC_SCENARIOS}
    assert [n for n, c in verdicts.items() if not c.converges] == [
        'mode_50Hz', 'realistic_mode_50Hz', 'realistic_delay_2']
    assert max(c.maximum for c in verdicts.values() if c.converges) < 0.6
    assert 1.2 < verdicts['realistic_delay_2'].maximum < 1.35
    assert verdicts['mode_50Hz'].maximum > 5.0
