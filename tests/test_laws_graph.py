"""
Every built-in law runs on the node graph and gives the offline loop's numbers, bit for bit.

The scenario's ``controller.law`` picks the law of every controller node and, for a
learning law, the manager's memory update; the offline loop takes the same law from the
same scenario (``gist_controller.laws``). GIST itself is covered by test_graph.py.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gantry_experiments.cli import experiment as cli
from ilc_core import results
from ilc_core.scenario_file import default_scenario_path
from gantry_experiments.runner.supervisor import run_graph

pytestmark = pytest.mark.graph

TRIALS = 3
SHORT = ['samples_per_trial:=300', 'timing.allow_short_trial:=true']


def summary(folder: Path) -> dict:
    """Return a complete run's summary.json."""
    data = results.load_summary(folder)
    assert data['status'] == 'complete', data.get('reason')
    return data


@pytest.mark.parametrize('law, layout', [('st', 'one_process'), ('gst', 'one_process'),
                                         ('pid', 'one_process'), ('pid_ilc', 'processes'),
                                         ('noilc', 'processes')])
def test_built_in_law_on_the_graph_equals_offline(law, layout, tmp_path, domain_id):
    """Summary metrics and every memory file are identical offline and on the graph."""
    overrides = SHORT + [f'controller.law:={law}']
    offline = tmp_path / 'offline'
    assert cli.main(['--backend', 'offline', '--trials', str(TRIALS), '--out', str(offline),
                     '--quiet'] + [x for o in overrides for x in ('--set', o)]) == 0
    graph = tmp_path / 'graph'
    assert run_graph(default_scenario_path(), overrides, TRIALS, graph, layout,
                     domain_id=domain_id, bag_storage='none') == 0
    on_graph, off = summary(graph), summary(offline)
    assert on_graph['config']['controller']['law'] == law
    assert on_graph['iterations'] == off['iterations']
    memories = sorted(p.name for p in (offline / results.MEMORY_DIR).iterdir())
    assert memories and memories == sorted(p.name for p in (graph / results.MEMORY_DIR).iterdir())
    for name in memories:
        assert (graph / results.MEMORY_DIR / name).read_bytes() == \
            (offline / results.MEMORY_DIR / name).read_bytes()
    rmse = [it['rmse'] for it in off['iterations']]
    if law == 'pid_ilc':  # the learning law learned: the error fell
        assert rmse[-1] < 0.9 * rmse[0]
    elif law == 'noilc':  # the manager's lifted update (its BLAS pinned) learned as offline
        assert rmse[-1] < 0.2 * rmse[0]
    else:  # no learning: every trial repeats the first
        assert rmse == [rmse[0]] * TRIALS
