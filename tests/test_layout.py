"""
The layout holds: no import cycle, no module over 400 lines, thin nodes, packages in layers.

The layers, each importing only from those before it:
gantry_common -> gantry_sim, gist_controller -> ilc_core -> ilc_manager -> gantry_experiments.
gist_controller (the model-free law) imports nothing of the simulator. No module imports the
module of a tool (a console script of gantry_experiments/setup.py): a command sits on the
library, never in it. (A node's module is the node class with its main: the one-process
layout runs the five node classes, so those are imported by the supervisor.)
"""

import ast
import re
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src'
LAYERS = {'gantry_common': set(), 'gantry_sim': {'gantry_common'},
          'gist_controller': {'gantry_common'},
          'ilc_core': {'gantry_common', 'gantry_sim', 'gist_controller'},
          'ilc_manager': {'gantry_common', 'gantry_sim', 'gist_controller', 'ilc_core'},
          'gantry_experiments': {'gantry_common', 'gantry_sim', 'gist_controller', 'ilc_core',
                                 'ilc_manager'}}
MAX_LINES = 400
NODE_FILES = {'gantry_sim/plant_node.py': 235, 'gist_controller/controller_node.py': 205,
              'ilc_manager/manager_node.py': 250}
"""Each node file and its ceiling: they only translate messages, parameters and services
(the plant's also starts and stops the wall clock's pacer thread; both hand their loop thread
the real-time request, gantry_common.realtime)."""


def modules() -> dict[str, Path]:
    """Return every module of the workspace packages by dotted name."""
    found = {}
    for package in LAYERS:
        root = SRC / package / package
        for path in root.rglob('*.py'):
            parts = path.relative_to(SRC / package).with_suffix('').parts
            name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
            found[name] = path
    return found


def imports_of(path: Path, known: set[str]) -> set[str]:
    """Return the workspace modules a file imports at module level or in functions."""
    tree = ast.parse(path.read_text(), str(path))
    out = set()
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f'{node.module}.{a.name}' for a in node.names]
        out |= {n for n in names if n in known}
    return out


def test_no_module_is_over_400_lines():
    """Every module of every package is at most MAX_LINES long."""
    long = {name: n for name, path in modules().items()
            if (n := len(path.read_text().splitlines())) > MAX_LINES}
    assert not long, long


@pytest.mark.parametrize('node_file, ceiling', sorted(NODE_FILES.items()))
def test_node_files_are_thin(node_file, ceiling):
    """The node files stay within their ceilings."""
    package, name = node_file.split('/')
    assert len((SRC / package / package / name).read_text().splitlines()) <= ceiling


def test_packages_import_only_from_earlier_layers():
    """gist_controller needs nothing of gantry_sim; the tools are imported by no package."""
    known = set(modules())
    wrong = []
    for name, path in modules().items():
        package = name.split('.')[0]
        for target in imports_of(path, known):
            other = target.split('.')[0]
            if other != package and other not in LAYERS[package]:
                wrong.append(f'{name} imports {target}')
    assert not wrong, wrong


def test_there_is_no_import_cycle():
    """The module import graph is acyclic (imports under TYPE_CHECKING included)."""
    known = set(modules())
    graph = {name: {t for t in imports_of(path, known) if t != name}
             for name, path in modules().items()}
    # A package's __init__ re-exporting its own modules is not a cycle of substance.
    for name in graph:
        graph[name] = {t for t in graph[name] if not name.startswith(t + '.')}
    state: dict[str, int] = {}
    cycle: list[str] = []

    def visit(name: str, stack: list[str]) -> bool:
        state[name] = 1
        for target in sorted(graph.get(name, ())):
            if state.get(target) == 1:
                cycle.extend(stack[stack.index(target):] + [name, target]
                             if target in stack else [name, target])
                return True
            if state.get(target) is None and visit(target, stack + [name]):
                return True
        state[name] = 2
        return False

    for name in sorted(graph):
        if state.get(name) is None and visit(name, [name]):
            break
    assert not cycle, ' -> '.join(cycle)


TOOLS = ('gantry-experiment', 'gantry-bag', 'gantry-report', 'gantry-compare', 'gantry-sweep',
         'gantry-tune', 'gantry-params', 'gantry-identify', 'live')
"""The executables of gantry_experiments (``ros2 run gantry_experiments <tool>``)."""


def tool_modules() -> dict[str, str]:
    """Return the module of every console script of gantry_experiments, by script name."""
    text = (SRC / 'gantry_experiments' / 'setup.py').read_text()
    return dict(re.findall(r"'([\w-]+) = ([\w.]+):\w+'", text))


def test_every_tool_is_an_entry_point_of_the_cli_room():
    """The tools keep their names, each the main of a module of gantry_experiments.cli."""
    tools = tool_modules()
    assert sorted(tools) == sorted(TOOLS)
    assert all(m.startswith('gantry_experiments.cli.') for m in tools.values()), tools
    assert set(tools.values()) <= set(modules())


def test_no_module_imports_a_tool_module():
    """Library code never imports a command's module (a command parses and calls the library)."""
    entry = set(tool_modules().values())
    known = set(modules())
    wrong = [f'{name} imports {target}' for name, path in modules().items()
             for target in imports_of(path, known) if target in entry and target != name]
    assert not wrong, wrong
