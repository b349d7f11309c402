"""
The plant's limits on the node graph give the offline loop's numbers, bit for bit.

Command delay, amplifier, encoder noise and a structural mode on every axis, all at once:
the plant node steps the same kernels with the same seeded draws as the offline trial
kernel, so the summary's metrics and the learned memories are identical.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gantry_experiments.cli import experiment as cli
from gantry_experiments.runner.supervisor import run_graph
from ilc_core import results
from ilc_core.scenario_file import default_scenario_path

pytestmark = pytest.mark.graph

TRIALS = 2
LIMITS = ['samples_per_trial:=300', 'timing.allow_short_trial:=true', 'plant.command_delay:=2',
          'plant.amplifier_bandwidth:=2000.0', 'plant.encoder_noise:=1.6e-09',
          'plant.encoder_resolution:=2.5e-09', 'plant.mode_frequency:=[400.0, 350.0, 300.0]',
          'plant.mode_damping:=[0.02, 0.03, 0.05]', 'plant.mode_mass_fraction:=[0.3, 0.2, 0.4]']


def summary(folder: Path) -> dict:
    """Return a complete run's summary.json."""
    data = results.load_summary(folder)
    assert data['status'] == 'complete', data.get('reason')
    return data


def test_every_limit_on_the_graph_equals_offline(tmp_path, domain_id):
    """Summary metrics and every memory file are identical offline and on the graph."""
    offline = tmp_path / 'offline'
    assert cli.main(['--backend', 'offline', '--trials', str(TRIALS), '--out', str(offline),
                     '--quiet'] + [x for o in LIMITS for x in ('--set', o)]) == 0
    graph = tmp_path / 'graph'
    assert run_graph(default_scenario_path(), LIMITS, TRIALS, graph, 'one_process',
                     domain_id=domain_id, bag_storage='none') == 0
    on_graph, off = summary(graph), summary(offline)
    plant = on_graph['config']['plant']
    assert plant['command_delay'] == 2 and plant['mode_frequency'] == [400.0, 350.0, 300.0]
    assert plant['encoder_noise'] == 1.6e-9 and plant['amplifier_bandwidth'] == 2000.0
    assert on_graph['iterations'] == off['iterations']
    memories = sorted(p.name for p in (offline / results.MEMORY_DIR).iterdir())
    assert len(memories) >= TRIALS
    assert memories == sorted(p.name for p in (graph / results.MEMORY_DIR).iterdir())
    for name in memories:
        assert (graph / results.MEMORY_DIR / name).read_bytes() == \
            (offline / results.MEMORY_DIR / name).read_bytes()
    default = tmp_path / 'default'
    assert cli.main(['--backend', 'offline', '--trials', '1', '--out', str(default), '--quiet',
                     '--set', 'samples_per_trial:=300', '--set',
                     'timing.allow_short_trial:=true']) == 0
    assert summary(default)['iterations'][0]['rmse'] != off['iterations'][0]['rmse']
