"""The graph's nodes take a layered scenario as repeated --params-file, in the offline order."""

from pathlib import Path

from gantry_experiments.runner.graph import graph_nodes, params_file_args
from ilc_core.scenario_file import config_layers, default_scenario_path


def test_every_node_gets_the_packaged_file_then_each_config_in_order(tmp_path):
    """rcl lets a later --params-file win: the packaged file first, then each --config."""
    first, second = tmp_path / 'a.yaml', tmp_path / 'b.yaml'
    layers = config_layers([first, second])
    assert layers == [default_scenario_path(), first, second]
    assert params_file_args(layers) == ['--params-file', str(default_scenario_path()),
                                        '--params-file', str(first),
                                        '--params-file', str(second)]
    for node in graph_nodes(layers, ['plant.k_v:=4000.0'], 'events', []):
        args = node.ros_args
        files = [args[i + 1] for i, a in enumerate(args) if a == '--params-file']
        assert files == [str(p) for p in layers], node.node
        assert args.index('plant.k_v:=4000.0') > args.index(str(second))  # --set: last


def test_one_file_is_one_params_file():
    """A single path (the packaged file, as the benches pass it) is one --params-file."""
    path = Path('/x/experiment.yaml')
    assert params_file_args(path) == ['--params-file', str(path)]
    assert config_layers(None) == [default_scenario_path()]
