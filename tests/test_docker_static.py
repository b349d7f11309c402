"""
Static checks of the Docker route (docker/), the package manifests and the launch file.

There is no Docker engine (nor rosdep) where the suite runs, so the image is never built
here. Instead: the compose file runs only executables that colcon installs, with the node
names and parameters of ``gantry_experiments.runner.supervisor``; every package.xml dependency is a
rosdep key of Jazzy, a workspace package, or installed by the Dockerfile's pip line; each
package.xml
covers what its modules import; the launch file names only existing executables, nodes and
parameters; and the Dockerfile starts from ros:jazzy-ros-base, runs rosdep and colcon, and
pins every pip package to requirements/lock-py312.txt (Jazzy's Python is 3.12).
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import os
import re
import shlex
import sys
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml

from gantry_common import interface as api
from gantry_experiments.runner.supervisor import graph_nodes
from ilc_manager.bag_writer import BAG_STORAGES

ROOT = Path(__file__).resolve().parents[1]
WS = ROOT / 'ros2_ws'
SRC = WS / 'src'
DOCKER = ROOT / 'docker'
COMPOSE = DOCKER / 'compose.yaml'
DOCKERFILE = DOCKER / 'Dockerfile'
ENTRYPOINT = DOCKER / 'entrypoint.sh'
LAUNCH = SRC / 'gantry_experiments' / 'launch' / 'experiment.launch.py'
LOCK = ROOT / 'requirements' / 'lock-py312.txt'
PACKAGES = ('gantry_common', 'gantry_sim', 'gist_controller', 'ilc_core', 'ilc_manager',
            'gantry_experiments')
"""The Python packages of the workspace, whose manifests and imports are checked."""
WORKSPACE = (*PACKAGES, 'gantry_interfaces')
"""Every package colcon builds: a dependency on one is met by the workspace itself."""

CONTAINER_WS = '/ws'
"""The workspace in the image (WORKDIR of the Dockerfile); its install is /ws/install."""
SERVICES = {
    'plant': api.PLANT_NODE,
    'controller_x1': api.controller_node('x1'),
    'controller_x2': api.controller_node('x2'),
    'controller_y': api.controller_node('y'),
    'manager': api.MANAGER_NODE,
}
"""Compose service -> the graph node it runs."""
DEFAULT_NODE_NAMES = {('gantry_sim', 'plant'): api.PLANT_NODE,
                      ('ilc_manager', 'manager'): api.MANAGER_NODE}
"""Node name of an executable started without a ``__node`` remap."""

ROSDEP_KEYS = frozenset({
    # ROS 2 Jazzy packages (rosdistro jazzy/distribution.yaml).
    'rclpy', 'sensor_msgs', 'std_msgs', 'std_srvs', 'rosgraph_msgs', 'diagnostic_msgs',
    'rcl_interfaces', 'builtin_interfaces', 'geometry_msgs', 'trajectory_msgs', 'launch',
    'launch_ros', 'visualization_msgs',
    'ament_index_python', 'ament_copyright', 'ament_flake8', 'ament_pep257',
    'rosbag2_storage_mcap', 'ament_cmake', 'rosidl_default_generators',
    'rosidl_default_runtime',
    # System keys (rosdistro rosdep/python.yaml) for Ubuntu 24.04.
    'python3-numpy', 'python3-yaml', 'python3-pytest', 'python3-matplotlib',
    'python3-setuptools', 'python3-hypothesis', 'python3-scipy',
})
"""Keys that ``rosdep install`` resolves for Jazzy on Ubuntu 24.04 (rosdep is not here)."""
PIP = 'pip'
"""Marker: the module has no rosdep key and comes from the Dockerfile's pip line."""
MODULE_KEYS = {
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
    'pytest': 'python3-pytest',
    'hypothesis': 'python3-hypothesis',
    'rosbags': PIP,
    'matplotlib': PIP,
    'numba': PIP,  # no rosdep key on Ubuntu 24.04; its llvmlite comes with it (the lock)
    'dask': PIP,
    'distributed': PIP,
    'optuna': PIP,
    'foxglove': PIP,  # the foxglove-sdk distribution
    'websockets': PIP,
}
"""Third-party module -> rosdep key (or PIP). A ROS package's module is its own key."""
PIP_DISTRIBUTIONS = {'rosbags': 'rosbags', 'matplotlib': 'matplotlib', 'numba': 'numba',
                     'dask': 'dask', 'distributed': 'distributed', 'optuna': 'optuna',
                     'foxglove': 'foxglove-sdk', 'websockets': 'websockets'}
"""Module installed by pip -> its distribution name on PyPI."""
DEPEND_TAGS = ('depend', 'build_depend', 'build_export_depend', 'buildtool_depend',
               'exec_depend', 'test_depend')
PIP_VALUE_OPTIONS = frozenset({
    '-c', '--constraint', '-r', '--requirement', '-i', '--index-url', '--extra-index-url',
    '-f', '--find-links', '-t', '--target', '--prefix', '--root', '--platform',
    '--python-version', '--implementation', '--abi', '--no-binary', '--only-binary',
    '--progress-bar', '--log', '--cache-dir', '--src', '-e', '--editable', '--upgrade-strategy',
})
"""pip install options that take a value (the value is not a requirement)."""
SHELL_OPERATORS = frozenset({'&&', '||', ';', '|', '(', ')', '&'})
INTERPOLATION = re.compile(r'\$\{(?P<name>\w+)(?::?-(?P<default>[^}]*))?\}')


def canonical(name: str) -> str:
    """Return a distribution name normalised as in PEP 503."""
    return re.sub(r'[-_.]+', '-', name).lower()


# ---------------------------------------------------------------------------------------
# The install tree and setup.py


def install_prefix(package: str) -> Path:
    """
    Return the colcon install prefix of a workspace package: ``install/<package>``.

    Found next to the imported package, as ``gantry_experiments.runner.graph.executable_path``
    does:
    <prefix>/lib/pythonX.Y/site-packages/<package>/__init__.py.
    """
    module = importlib.import_module(package)
    return Path(module.__file__).resolve().parents[4]


def installed_executable(package: str, name: str) -> Path | None:
    """Return ``<prefix>/lib/<package>/<name>`` if colcon installed it (executable), else None."""
    path = install_prefix(package) / 'lib' / package / name
    return path if path.is_file() and os.access(path, os.X_OK) else None


def console_scripts(package: str) -> set[str]:
    """Return the console_scripts names that ``setup.py`` of a workspace package declares."""
    tree = ast.parse((SRC / package / 'setup.py').read_text())
    names = set()
    for node in ast.walk(tree):
        if not isinstance(node, ast.Dict):
            continue
        for key, value in zip(node.keys, node.values):
            if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                for item in ast.literal_eval(value):
                    names.add(item.split('=', 1)[0].strip())
    return names


def check_executable(package: str, name: str) -> None:
    """Fail unless a workspace package declares the executable and the install has it."""
    assert package in PACKAGES, f'{package} is not a workspace package ({", ".join(PACKAGES)})'
    declared = console_scripts(package)
    assert name in declared, (f'{package}/{name}: not a console_scripts entry of '
                              f'{package}/setup.py (it has: {", ".join(sorted(declared))})')
    assert installed_executable(package, name) is not None, (
        f'{package}/{name} is declared but not installed under {install_prefix(package)}; '
        'run make build')


def installed_share(relative: str) -> Path:
    """Map a path under the image's /ws/install to the same path in the local install."""
    prefix = CONTAINER_WS + '/install/'
    assert relative.startswith(prefix), f'{relative}: not under {prefix}'
    return WS / 'install' / relative[len(prefix):]


# ---------------------------------------------------------------------------------------
# Parameters the nodes declare


def _declared_in(tree: ast.AST) -> set[str]:
    """Return the parameter names that ``declare_parameter`` calls in a syntax tree declare."""
    names = set()
    dicts = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Dict):
            for target in node.targets:
                if isinstance(target, ast.Name):
                    dicts[target.id] = node.value
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                and node.func.attr == 'declare_parameter' and node.args):
            first = node.args[0]
            if isinstance(first, ast.Constant) and isinstance(first.value, str):
                names.add(first.value)
        # for name, (...) in options.items(): self.declare_parameter(name, ...)
        if (isinstance(node, ast.For) and isinstance(node.iter, ast.Call)
                and isinstance(node.iter.func, ast.Attribute)
                and isinstance(node.iter.func.value, ast.Name)
                and node.iter.func.value.id in dicts
                and any(isinstance(n, ast.Attribute) and n.attr == 'declare_parameter'
                        for n in ast.walk(node))):
            for key in dicts[node.iter.func.value.id].keys:
                if isinstance(key, ast.Constant) and isinstance(key.value, str):
                    names.add(key.value)
    return names


def records_declared_unprefixed(tree: ast.AST) -> set[str]:
    """
    Return the fields of the records a node declares without a prefix
    (``declare_record(self, Record, '')``), each record found through the module's imports.
    """
    imported = {alias.asname or alias.name: node.module for node in ast.walk(tree)
                if isinstance(node, ast.ImportFrom) for alias in node.names}
    names = set()
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id == 'declare_record' and len(node.args) == 3
                and isinstance(node.args[1], ast.Name) and isinstance(node.args[2], ast.Constant)
                and node.args[2].value == ''):
            record = getattr(importlib.import_module(imported[node.args[1].id]),
                             node.args[1].id)
            names |= {f.name for f in dataclasses.fields(record)}
    return names


def common_parameters() -> set[str]:
    """Return the options every graph node declares (``declare_node_options``)."""
    tree = ast.parse((SRC / 'gantry_common' / 'gantry_common' / 'node_main.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and node.name == 'declare_node_options':
            return _declared_in(node)
    raise AssertionError('gantry_common.node_main.declare_node_options not found')


RCLPY_PARAMETERS = {'use_sim_time'}
"""What rclpy's Node declares itself, on every node."""


def node_parameters(package: str) -> set[str]:
    """Return the node options (not the scenario) that a package's node declares."""
    module = {'gantry_sim': 'plant_node', 'gist_controller': 'controller_node',
              'ilc_manager': 'manager_node'}[package]
    tree = ast.parse((SRC / package / package / f'{module}.py').read_text())
    names = (_declared_in(tree) | records_declared_unprefixed(tree) | common_parameters()
             | RCLPY_PARAMETERS)
    assert names, f'no parameters found in {package}/{module}.py'
    return names


# ---------------------------------------------------------------------------------------
# The compose file


@dataclass
class RosRun:
    """One ``ros2 run <package> <executable> [args]`` of a service's command."""

    package: str
    executable: str
    args: list[str]
    optional: bool = False
    """Guarded by ``|| true``: may be absent from the image."""

    def ros_args(self) -> list[str]:
        """Return the arguments after ``--ros-args``."""
        assert '--ros-args' in self.args, f'{self.package}/{self.executable}: no --ros-args'
        return self.args[self.args.index('--ros-args') + 1:]

    def options(self, flag: str) -> list[str]:
        """Return the values of one ROS argument flag (``-p``, ``-r``, ``--params-file``)."""
        args = self.ros_args()
        return [args[i + 1] for i, arg in enumerate(args[:-1]) if arg == flag]

    def parameters(self) -> dict[str, object]:
        """Return the ``-p name:=value`` overrides, values YAML-typed like ``ros2 run``."""
        result = {}
        for text in self.options('-p'):
            name, sep, value = text.partition(':=')
            assert sep, f'-p {text}: expected name:=value'
            result[name] = yaml.safe_load(value)
        return result

    def node_name(self) -> str:
        """Return the node name: the ``__node`` remap, else the executable's default."""
        for rule in self.options('-r'):
            if rule.startswith('__node:='):
                return rule.split(':=', 1)[1]
        key = (self.package, self.executable)
        assert key in DEFAULT_NODE_NAMES, f'{key}: needs -r __node:=<name>'
        return DEFAULT_NODE_NAMES[key]


@dataclass
class Service:
    """A compose service: its definition and the ``ros2 run`` steps of its command."""

    name: str
    spec: dict
    runs: list[RosRun] = field(default_factory=list)


def interpolate(text: str) -> str:
    """Resolve compose's ``${VAR:-default}`` with the defaults (never the host's environment)."""
    def default(match: re.Match) -> str:
        assert match['default'] is not None, f'{match[0]}: give a default (${{VAR:-value}})'
        return match['default']
    return INTERPOLATION.sub(default, text).replace('$$', '$')


def shell_commands(line: str) -> list[tuple[list[str], str | None]]:
    """Split a shell line into simple commands, each with the operator that follows it."""
    lexer = shlex.shlex(line, posix=True, punctuation_chars=True)
    lexer.whitespace_split = True
    commands, current = [], []
    for token in lexer:
        if token in SHELL_OPERATORS:
            commands.append((current, token))
            current = []
        elif token not in ('{', '}'):
            current.append(token)
    commands.append((current, None))
    return [(words, op) for words, op in commands if words]


def ros_runs(argv: list[str]) -> list[RosRun]:
    """Return the ``ros2 run`` steps of a command (an argv, or ``bash -c LINE``)."""
    if len(argv) >= 3 and Path(argv[0]).name in ('bash', 'sh') and argv[1] == '-c':
        commands = shell_commands(argv[2])
    else:
        commands = [(argv, None)]
    runs = []
    for index, (words, operator) in enumerate(commands):
        if words[:2] != ['ros2', 'run']:
            continue
        assert len(words) >= 4, f'{" ".join(words)}: ros2 run needs a package and executable'
        following = commands[index + 1][0] if index + 1 < len(commands) else []
        runs.append(RosRun(words[2], words[3], words[4:],
                           optional=operator == '||' and following == ['true']))
    return runs


def load_compose() -> dict:
    """Return the compose file, parsed (YAML merge keys resolved) and interpolated."""
    data = yaml.safe_load(interpolate(COMPOSE.read_text()))
    assert isinstance(data, dict) and isinstance(data.get('services'), dict), \
        f'{COMPOSE}: no services mapping'
    return data


def services() -> dict[str, Service]:
    """Return every compose service with its parsed ``ros2 run`` steps."""
    result = {}
    for name, spec in load_compose()['services'].items():
        command = spec.get('command')
        assert command is not None, f'service {name}: no command'
        argv = shlex.split(command) if isinstance(command, str) else [str(a) for a in command]
        result[name] = Service(name, spec, ros_runs(argv))
    return result


def environment(spec: dict) -> dict[str, str]:
    """Return a service's environment as a mapping (compose allows a list or a mapping)."""
    env = spec.get('environment', {})
    if isinstance(env, list):
        env = dict(item.split('=', 1) for item in env)
    return {key: str(value) for key, value in env.items()}


def main_run(service: Service) -> RosRun:
    """Return the node a service runs: its first, not optional, ``ros2 run``."""
    runs = [run for run in service.runs if not run.optional]
    assert runs, f'service {service.name}: no ros2 run in its command'
    return runs[0]


def graph_specs():
    """Return gantry_experiments.runner.supervisor's five nodes, keyed by node name."""
    params = installed_share(CONTAINER_WS + '/install/ilc_core/share/ilc_core/config/'
                             'experiment.yaml')
    return {spec.node: spec for spec in graph_nodes(params, [], 'events', [])}


def test_compose_parses_and_has_the_five_services():
    """The compose file parses and has one service per node of the graph, no more."""
    assert set(load_compose()['services']) == set(SERVICES)


@pytest.mark.parametrize('service', sorted(SERVICES))
def test_compose_service_runs_installed_executables(service):
    """Every ``ros2 run`` of a service names an executable that colcon installs."""
    svc = services()[service]
    assert svc.runs, f'service {service}: its command runs no ros2 run'
    pending = []
    for run in svc.runs:
        if not run.optional:
            check_executable(run.package, run.executable)
        elif run.executable not in console_scripts(run.package):
            # An optional step (`|| true`) for a tool not declared yet: allowed, but said.
            pending.append(f'{run.package}/{run.executable}')
        # An optional tool declared in setup.py is enough: the image's colcon build installs
        # it, even while the local install predates it.
    if pending:
        pytest.skip(f'{", ".join(pending)}: not in setup.py yet (optional step, || true); '
                    'the rest of the command is checked')


def test_compose_nodes_match_the_graph():
    """The services run the graph's nodes: same executables, node names and axis parameters."""
    expected = graph_specs()
    found = {}
    for name, svc in services().items():
        run = main_run(svc)
        node = run.node_name()
        assert node == SERVICES[name], f'service {name} runs node {node}, not {SERVICES[name]}'
        found[node] = run
    assert set(found) == set(expected)
    for node, spec in expected.items():
        run = found[node]
        assert (run.package, run.executable) == (spec.package, spec.executable), node
        graph_params = RosRun(spec.package, spec.executable,
                              ['--ros-args', *spec.ros_args]).parameters()
        if 'axis' in graph_params:
            assert run.parameters().get('axis') == graph_params['axis'], node
            assert node == api.controller_node(graph_params['axis'])


def test_compose_parameters_are_declared_by_the_nodes():
    """Every ``-p`` override names a parameter its node declares, with a valid value."""
    for name, svc in services().items():
        run = main_run(svc)
        declared = node_parameters(run.package)
        unknown = set(run.parameters()) - declared
        assert not unknown, f'service {name}: {sorted(unknown)} not declared by {run.package}'
        params = run.parameters()
        if 'executor' in params:
            assert params['executor'] in api.EXECUTORS


def test_compose_params_file_is_the_installed_scenario():
    """Every node gets the packaged scenario, at the path the image installs it to."""
    for name, svc in services().items():
        files = main_run(svc).options('--params-file')
        assert len(files) == 1, f'service {name}: expected one --params-file, got {files}'
        local = installed_share(files[0])
        assert local.is_file(), f'service {name}: {files[0]} -> {local} does not exist'
        assert local.read_bytes() == (SRC / 'ilc_core' / 'config' /
                                      'experiment.yaml').read_bytes()
    assert re.search(rf'^WORKDIR\s+{CONTAINER_WS}\s*$', DOCKERFILE.read_text(), re.M), \
        f'the Dockerfile must build the workspace in {CONTAINER_WS}'


def test_compose_manager_writes_results_and_report_to_the_volume():
    """The manager's folder is in the shared volume; its status is the service's."""
    data = load_compose()
    svc = services()['manager']
    run = main_run(svc)
    params = run.parameters()
    assert isinstance(params.get('trials'), int) and params['trials'] >= 1
    assert params.get('bag_storage', 'mcap') in BAG_STORAGES
    out = params.get('output_dir')
    assert isinstance(out, str) and out.startswith('/results/'), out
    assert svc.runs[0] is run, 'the manager must be the first step of the command'
    reports = [r for r in svc.runs if r.executable == 'gantry-report']
    assert len(reports) == 1 and reports[0].package == 'gantry_experiments'
    assert reports[0].optional, 'the report step must not fail the run: add || true'
    assert reports[0].args == [out], "the report must read the manager's output_dir"
    # `manager && { report || true; }`: the manager's failure is the service's status.
    line = svc.spec['command'][-1]
    first = shell_commands(line)[0]
    assert first[1] == '&&', 'run the report only after the manager, joined with &&'
    assert 'results' in data.get('volumes', {}), 'declare the results volume'
    assert set(svc.spec.get('depends_on', [])) == set(SERVICES) - {'manager'}


def test_compose_shares_domain_discovery_and_volume():
    """Every service: one image, one ROS_DOMAIN_ID, SUBNET discovery, the results volume."""
    specs = {name: svc.spec for name, svc in services().items()}
    domains = {environment(spec).get('ROS_DOMAIN_ID') for spec in specs.values()}
    assert len(domains) == 1 and None not in domains, f'ROS_DOMAIN_ID differs: {domains}'
    assert 0 <= int(domains.pop()) <= 101
    images = {spec.get('image') for spec in specs.values()}
    assert len(images) == 1 and None not in images, images
    for name, spec in specs.items():
        env = environment(spec)
        # Containers are separate hosts: LOCALHOST would keep every node alone.
        assert env.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'SUBNET', name
        assert 'ROS_LOCALHOST_ONLY' not in env, name
        assert 'results:/results' in spec.get('volumes', []), name
        assert spec.get('build', {}).get('dockerfile') == 'docker/Dockerfile', name


# ---------------------------------------------------------------------------------------
# The Dockerfile


def dockerfile_instructions() -> list[tuple[str, str]]:
    """Return the Dockerfile's instructions as (KEYWORD, arguments), continuations joined."""
    instructions, buffer = [], ''
    for raw in DOCKERFILE.read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith('#'):
            continue
        if line.endswith('\\'):
            buffer += line[:-1] + ' '
            continue
        text = buffer + line
        buffer = ''
        keyword, _, args = text.partition(' ')
        instructions.append((keyword.upper(), args.strip()))
    assert not buffer, 'the Dockerfile ends inside a continuation'
    return instructions


def run_commands() -> list[list[str]]:
    """Return every simple command of every RUN instruction."""
    commands = []
    for keyword, args in dockerfile_instructions():
        if keyword == 'RUN':
            commands += [words for words, _ in shell_commands(args)]
    return commands


def pip_requirements() -> dict[str, str]:
    """Return the Dockerfile's ``pip install`` requirements: canonical name -> requirement."""
    found = {}
    for words in run_commands():
        if 'pip' not in [Path(w).name for w in words] and not any(
                Path(w).name.startswith('pip') for w in words[:1]):
            continue
        names = [Path(w).name for w in words]
        if 'install' not in names:
            continue
        args = words[names.index('install') + 1:]
        skip = False
        for arg in args:
            if skip:
                skip = False
            elif arg in PIP_VALUE_OPTIONS:
                assert arg not in ('-r', '--requirement', '-e', '--editable'), \
                    f'pip install {arg}: name every package on the pip line, pinned'
                skip = True
            elif not arg.startswith('-'):
                name = re.split(r'[<>=!~\[; ]', arg, maxsplit=1)[0]
                found[canonical(name)] = arg
    return found


def lock_pins() -> dict[str, str]:
    """Return requirements/lock-py312.txt as canonical name -> version."""
    pins = {}
    for line in LOCK.read_text().splitlines():
        line = line.split('#', 1)[0].strip()
        if line:
            name, sep, version = line.partition('==')
            assert sep, f'{LOCK.name}: {line!r} is not pinned'
            pins[canonical(name)] = version.strip()
    return pins


def rosdep_skip_keys() -> set[str]:
    """Return the keys that the Dockerfile's ``rosdep install`` skips."""
    keys = set()
    for words in run_commands():
        if words[:2] == ['rosdep', 'install']:
            for i, word in enumerate(words):
                if word == '--skip-keys' and i + 1 < len(words):
                    keys.update(words[i + 1].split())
                elif word.startswith('--skip-keys='):
                    keys.update(word.split('=', 1)[1].split())
    return keys


def test_dockerfile_starts_from_jazzy_ros_base():
    """The image is the official ROS 2 Jazzy ros-base, and nothing before it but ARGs."""
    instructions = [i for i in dockerfile_instructions() if i[0] != 'ARG']
    assert instructions[0][0] == 'FROM'
    assert instructions[0][1].split()[0] == 'ros:jazzy-ros-base'


def test_dockerfile_runs_rosdep_and_colcon():
    """rosdep installs the manifests' dependencies; colcon builds; the entrypoint sources."""
    commands = run_commands()
    rosdep = [w for w in commands if w[:2] == ['rosdep', 'install']]
    assert rosdep and '--from-paths' in rosdep[0] and '-y' in rosdep[0], rosdep
    assert any(w[:1] == ['apt-get'] and 'update' in w for w in commands), \
        'rosdep install needs apt-get update first (the base image drops the lists)'
    colcon = [w for w in commands if 'colcon' in w and 'build' in w[w.index('colcon'):]]
    assert colcon, 'no colcon build'
    venvs = [w for w in commands if 'venv' in w and '--system-site-packages' in w]
    if venvs:
        # The executables' shebang is colcon's interpreter: the venv's, or pip's packages
        # would be invisible to `ros2 run`.
        venv = venvs[0][-1]
        assert Path(colcon[0][0]).parent == Path(venv) / 'bin', colcon[0]
    else:
        assert any('--break-system-packages' in w for w in commands), \
            'PEP 668: use a venv with --system-site-packages or --break-system-packages'
    apt = {word for w in commands if w[:2] == ['apt-get', 'install'] for word in w}
    assert {'ros-jazzy-rosbag2-storage-mcap', 'ros-jazzy-launch-ros'} <= apt
    keywords = dict(dockerfile_instructions())
    assert 'ENTRYPOINT' in keywords
    entry = ENTRYPOINT.read_text()
    assert re.search(r'^source "/opt/ros/\$\{ROS_DISTRO[^}]*\}/setup\.bash"$', entry, re.M)
    assert re.search(rf'^source {CONTAINER_WS}/install/setup\.bash$', entry, re.M)
    assert re.search(r'^exec "\$@"$', entry, re.M)
    assert any(k == 'COPY' and 'docker/entrypoint.sh' in a for k, a in dockerfile_instructions())


def test_dockerfile_pins_every_pip_package_to_the_lock():
    """Every pip package is pinned with ==, to the version of requirements/lock-py312.txt."""
    requirements = pip_requirements()
    assert requirements, 'the Dockerfile has no pip install'
    pins = lock_pins()
    for name, requirement in requirements.items():
        match = re.fullmatch(r'[A-Za-z0-9._-]+==([A-Za-z0-9.+!_-]+)', requirement)
        assert match, f'pip: {requirement!r} is not pinned with =='
        assert name in pins, f'pip: {name} is not in {LOCK.name}'
        assert match[1] == pins[name], f'pip: {requirement}, but {LOCK.name} has {pins[name]}'
    for module, distribution in PIP_DISTRIBUTIONS.items():
        assert canonical(distribution) in requirements, f'pip: {distribution} ({module}) missing'
    assert 'numpy' not in requirements, 'numpy comes from apt (rosdep), the ROS ABI needs it'


# ---------------------------------------------------------------------------------------
# package.xml


def manifest_dependencies(package: str) -> dict[str, set[str]]:
    """Return a package.xml's dependencies: key -> the tags that name it."""
    root = ElementTree.parse(SRC / package / 'package.xml').getroot()
    assert root.findtext('name') == package
    deps: dict[str, set[str]] = {}
    for tag in DEPEND_TAGS:
        for element in root.iter(tag):
            deps.setdefault(element.text.strip(), set()).add(tag)
    return deps


def imported_modules(package: str) -> dict[str, set[str]]:
    """Return the top-level modules a package's code imports: module -> files importing it."""
    files = sorted((SRC / package / package).glob('*.py'))
    files += sorted((SRC / package / 'launch').glob('*.py'))
    modules: dict[str, set[str]] = {}
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.', 1)[0]
                if top not in sys.stdlib_module_names:
                    modules.setdefault(top, set()).add(path.name)
    return modules


def module_key(module: str) -> str:
    """Return the rosdep key (or PIP) that provides an imported module."""
    if module in MODULE_KEYS:
        return MODULE_KEYS[module]
    if module in ROSDEP_KEYS or module in WORKSPACE:
        return module
    raise AssertionError(f'import {module}: unknown module; map it to a rosdep key or to pip '
                         'in MODULE_KEYS of this test')


@pytest.mark.parametrize('package', WORKSPACE)
def test_manifest_dependencies_are_installable(package):
    """Every package.xml key is a Jazzy rosdep key, a workspace package, or pip-installed."""
    pip = pip_requirements()
    skipped = rosdep_skip_keys()
    for key in manifest_dependencies(package):
        if key in ROSDEP_KEYS or key in WORKSPACE:
            continue
        assert canonical(key) in pip, (
            f'{package}/package.xml: {key} is not a rosdep key of Jazzy (allowlist in this '
            "test) nor on the Dockerfile's pip line")
        assert key in skipped, (f'{package}/package.xml: {key} has no rosdep key; skip it in '
                                'rosdep install (--skip-keys) since pip installs it')


@pytest.mark.parametrize('package', PACKAGES)
def test_manifest_covers_imports(package):
    """Each package.xml declares what its modules and launch files import (pip: Dockerfile)."""
    deps = manifest_dependencies(package)
    runtime = {key for key, tags in deps.items()
               if tags & {'depend', 'exec_depend', 'build_export_depend'}}
    pip = pip_requirements()
    missing = []
    for module, files in sorted(imported_modules(package).items()):
        if module == package:
            continue
        key = module_key(module)
        if key == PIP:
            assert canonical(PIP_DISTRIBUTIONS[module]) in pip, (
                f'{package}: {", ".join(sorted(files))} import {module}, which has no rosdep '
                "key and is not on the Dockerfile's pip line")
        elif key not in runtime:
            missing.append(f'  <exec_depend>{key}</exec_depend>'
                           f'    <!-- {", ".join(sorted(files))} -->')
    assert not missing, (f'{package}/package.xml lacks dependencies its code imports; add:\n'
                         + '\n'.join(missing))


# ---------------------------------------------------------------------------------------
# The launch file


class Opaque:
    """A call of a launch or launch_ros class, recorded by the stub modules."""

    def __init__(self, called: str, *args, **kwargs) -> None:
        """Keep the called name and its positional and keyword arguments."""
        self.name = called
        self.args = list(args) + list(kwargs.items())
        self.kwargs = kwargs

    def __repr__(self) -> str:
        """Return the call as it was made."""
        return f'{self.name}({", ".join(map(repr, self.args))})'


LAUNCH_NAMES = {
    'launch': ['LaunchDescription'],
    'launch.actions': ['DeclareLaunchArgument', 'EmitEvent', 'RegisterEventHandler',
                       'SetEnvironmentVariable'],
    'launch.event_handlers': ['OnProcessExit'],
    'launch.events': ['Shutdown'],
    'launch.substitutions': ['LaunchConfiguration', 'PathJoinSubstitution'],
    'launch_ros.actions': ['Node'],
    'launch_ros.parameter_descriptions': ['ParameterValue'],
    'launch_ros.substitutions': ['FindPackageShare'],
}
"""What the launch file imports from launch and launch_ros (absent on the pip route)."""


class LaunchFile:
    """The launch file, run against stub launch modules that record every call."""

    def __init__(self, path: Path) -> None:
        """Import the file with stubs in place and call generate_launch_description()."""
        import importlib.util
        import types
        stubs = {}
        for module, names in LAUNCH_NAMES.items():
            stub = types.ModuleType(module)
            for name in names:
                setattr(stub, name, lambda *a, _name=name, **k: Opaque(_name, *a, **k))
            stubs[module] = stub
        stubs['launch_ros'] = types.ModuleType('launch_ros')
        saved = {name: sys.modules.get(name) for name in stubs}
        sys.modules.update(stubs)
        try:
            spec = importlib.util.spec_from_file_location('experiment_launch', path)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            self.description = module.generate_launch_description()
        finally:
            for name, old in saved.items():
                if old is None:
                    sys.modules.pop(name, None)
                else:
                    sys.modules[name] = old
        assert self.description.name == 'LaunchDescription'
        self.actions = self.description.args[0]

    def calls(self, name: str) -> list[Opaque]:
        """Return every top-level action made by ``name``."""
        return [a for a in self.actions if isinstance(a, Opaque) and a.name == name]

    def nodes(self) -> list[dict]:
        """Return the keyword arguments of every launch_ros Node(...)."""
        return [call.kwargs for call in self.calls('Node')]


def opaque_calls(value, name: str) -> list[Opaque]:
    """Return every :class:`Opaque` call of ``name`` inside a recorded value."""
    found = []
    if isinstance(value, Opaque):
        if value.name == name:
            found.append(value)
        for item in value.args:
            found += opaque_calls(item[1] if isinstance(item, tuple) else item, name)
    elif isinstance(value, dict):
        for item in value.values():
            found += opaque_calls(item, name)
    elif isinstance(value, list):
        for item in value:
            found += opaque_calls(item, name)
    return found


def test_launch_file_starts_the_graph_nodes():
    """The launch file starts the five graph nodes, by package, executable and node name."""
    launch = LaunchFile(LAUNCH)
    nodes = launch.nodes()
    found = {(n['package'], n['executable'], n['name']) for n in nodes}
    assert len(found) == len(nodes), 'a node is launched twice'
    expected = {(s.package, s.executable, s.node) for s in graph_specs().values()}
    assert found == expected
    for package, executable, _ in found:
        check_executable(package, executable)


def test_launch_file_sets_the_graphs_fast_dds_profile(monkeypatch):
    """The launch file points Fast DDS at the packaged profile, unless one is set."""
    from gantry_common.dds import PROFILE_VARIABLE, profile_path
    monkeypatch.delenv(PROFILE_VARIABLE, raising=False)
    calls = LaunchFile(LAUNCH).calls('SetEnvironmentVariable')
    assert [c.args for c in calls] == [[PROFILE_VARIABLE, str(profile_path())]]
    assert 'leaseDuration' in profile_path().read_text()
    monkeypatch.setenv(PROFILE_VARIABLE, '/users/own.xml')
    calls = LaunchFile(LAUNCH).calls('SetEnvironmentVariable')
    assert [c.args for c in calls] == [[PROFILE_VARIABLE, '/users/own.xml']]


def test_launch_file_parameters_match_the_nodes():
    """Node parameters are declared by the node; each LaunchConfiguration is an argument."""
    launch = LaunchFile(LAUNCH)
    arguments = {call.args[0]: call.kwargs.get('default_value')
                 for call in launch.calls('DeclareLaunchArgument')}
    used = set()
    for node in launch.nodes():
        declared = node_parameters(node['package'])
        for item in node.get('parameters', []):
            if isinstance(item, dict):
                unknown = set(item) - declared
                assert not unknown, f'{node["name"]}: {sorted(unknown)} not declared'
                if 'axis' in item:
                    assert node['name'] == api.controller_node(item['axis'])
            else:
                # The scenario file: FindPackageShare('ilc_core')/config/...yaml.
                assert isinstance(item, Opaque) and item.name == 'PathJoinSubstitution', item
                share, *parts = item.args[0]
                assert isinstance(share, Opaque) and share.name == 'FindPackageShare'
                path = install_prefix(share.args[0]) / 'share' / share.args[0] / Path(*parts)
                assert path.is_file(), f'{item}: {path} is not installed'
        used |= {c.args[0] for c in opaque_calls(node.get('parameters', []),
                                                 'LaunchConfiguration')}
    assert used == set(arguments), f'arguments {sorted(arguments)}, used {sorted(used)}'
    assert arguments['executor'] in api.EXECUTORS
    assert arguments['bag_storage'] in BAG_STORAGES
    assert int(arguments['trials']) >= 1
    manager = next(n for n in launch.nodes() if n['name'] == api.MANAGER_NODE)
    trials = [p['trials'] for p in manager['parameters'] if isinstance(p, dict)
              and 'trials' in p]
    assert trials and isinstance(trials[0], Opaque) and trials[0].name == 'ParameterValue'
    assert trials[0].kwargs.get('value_type') is int, 'trials is an integer parameter'
