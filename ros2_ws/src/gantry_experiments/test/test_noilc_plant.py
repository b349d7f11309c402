"""Norm-optimal ILC on the real (nonlinear) plant offline: nominal and under model mismatch."""

from __future__ import annotations

import pytest

from gantry_experiments.studies.scenarios import sweep_scenarios, with_plant
from ilc_core.offline import run_offline
from ilc_core.scenario_file import load_scenario

TRIALS = 10
BASE = load_scenario().with_law('noilc')
SWEPT = sweep_scenarios(BASE)


def both_mismatches():
    """Return the plant with masses x1.3 and the flexure Kv x2 at once (the model unchanged)."""
    plant = SWEPT['mass_x1.3'].plant
    return with_plant(SWEPT['mass_x1.3'], {'k_v': 2.0 * plant.k_v})


# Measured with the default weights (r = 0, s = 1, q_s = 0), MaxAE in um, trial 1 -> 10:
# nominal 0.993 -> 0.0021, masses x1.3 1.02 -> 0.0026, Kv x2 0.993 -> 0.0020, both 1.02 ->
# 0.0026; a factor of about 400. The bound leaves a factor 8 of margin.
@pytest.mark.parametrize('name', ['nominal', 'mass_x1.3', 'k_v_x2', 'both'])
def test_noilc_learns_on_the_plant(name):
    """MaxAE falls every trial and by more than 50x from trial 1 to trial 10."""
    scenario = both_mismatches() if name == 'both' else SWEPT[name]
    maxae = [r.metrics()['maxae'] for r in run_offline(scenario, TRIALS)]
    assert all(later < earlier for earlier, later in zip(maxae, maxae[1:])), maxae
    assert maxae[-1] < maxae[0] / 50.0, maxae
    assert maxae[0] < 2e-6  # the PID's own first trial: the same loop as pid
