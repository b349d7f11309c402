"""
The graph a run starts: its nodes with their arguments, its environment, its executables.

:func:`graph_nodes` gives the five nodes of :func:`gantry_common.interface.expected_graph`
with the scenario file, the executor and the overrides as ROS arguments;
:func:`live_node_spec` the live view's; :func:`executable_path` finds what ``ros2 run``
would start in the colcon install; :func:`graph_environment` gives the run its own
ROS_DOMAIN_ID and localhost-only discovery. :mod:`gantry_experiments.runner.supervisor`
starts and watches them.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from gantry_common import interface as api
from gantry_common.dds import dds_environment
from gantry_common.domains import claim_domain

LAYOUTS = ('processes', 'composed', 'one_process')
COMPOSED_NODE = 'gist_controllers'
"""The process of the composed layout's three controllers (its log is named after it)."""
DEFAULT_EXECUTOR = 'events'
STOP_GRACE = 5.0
MAX_RESPAWNS = 3
LOG_DIR = 'logs'
"""Node logs of a multi-process run, inside the results folder."""


class GraphError(RuntimeError):
    """The graph could not be started or did not finish cleanly."""


def parse_stall(line: str) -> tuple[str, str, float] | None:
    """Return ``(node, instance, seconds)`` of an ``ilc_manager stalled:`` line."""
    if not line.startswith(api.MANAGER_STALL_PREFIX):
        return None
    try:
        node, instance, seconds = line[len(api.MANAGER_STALL_PREFIX):].split()
        return node, instance, float(seconds)
    except ValueError:
        return None


@functools.cache
def default_domain_id() -> int:
    """
    Return this process's domain ID: the first one free from ``1 + PID % 100`` on.

    It is claimed (:func:`gantry_common.domains.claim_domain`) until the process ends, so a
    test session or another run on the machine never picks it meanwhile.
    """
    domain, handle = claim_domain(1 + os.getpid() % 100)
    _CLAIMS.append(handle)
    return domain


_CLAIMS: list = []
"""The open claim handles: closing one would release its ID."""


def graph_environment(domain_id: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """
    Return the environment of the graph's processes: own domain, localhost discovery and
    the graph's Fast DDS profile, each unless the caller's environment sets its own.
    """
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    return dds_environment(env)


def executable_path(package: str, name: str) -> Path:
    """
    Return ``<prefix>/lib/<package>/<name>``, where ``ros2 run`` finds executables.

    Looks in AMENT_PREFIX_PATH, then next to the imported package (the colcon install).
    """
    prefixes = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    module = __import__(package)
    # <prefix>/lib/pythonX.Y/site-packages/<package>/__init__.py -> <prefix>
    prefixes.append(Path(module.__file__).resolve().parents[4])
    for prefix in prefixes:
        path = prefix / 'lib' / package / name
        if path.is_file() and os.access(path, os.X_OK):
            return path
    raise GraphError(f'executable {package}/{name} not found under '
                     + ', '.join(str(p) for p in prefixes) + '; run make build')


@dataclass(frozen=True)
class LiveOptions:
    """Where the live view listens (``gantry-experiment --live``)."""

    port: int = 8765
    host: str = '127.0.0.1'
    states: str = 'trial'
    """``trial``: states rebuilt at each trial's end; ``sample``: forwarded as published."""
    cross_arm_length: float | None = None
    """The run's ``plant.cross_arm_length`` for the 3D scene (None: the packaged one) [m]."""

    def parameters(self) -> dict[str, object]:
        """Return the live node's parameters by name (``cross_arm_length`` when given)."""
        values: dict[str, object] = {'port': self.port, 'host': self.host,
                                     'states': self.states}
        if self.cross_arm_length is not None:
            values['cross_arm_length'] = float(self.cross_arm_length)
        return values

    def ros_args(self) -> list[str]:
        """Return its parameters as ``-p`` arguments (the host quoted: always a string)."""
        args: list[str] = []
        for name, value in self.parameters().items():
            # A float by repr (every digit); the host quoted, so it stays a string.
            text = f"'{value}'" if name == 'host' else \
                repr(value) if isinstance(value, float) else str(value)
            args += ['-p', f'{name}:={text}']
        return args


LIVE_NODE = 'gantry_live'
"""The live view's node name (gantry_experiments.live.node.NODE_NAME, not imported here:
that would load foxglove into every run)."""


@dataclass
class NodeSpec:
    """One node of the graph: package, executable, node name and extra ROS arguments."""

    package: str
    executable: str
    node: str
    ros_args: list[str] = field(default_factory=list)
    hosts: tuple[str, ...] = ()
    """The graph nodes this process runs, when not just ``node`` (the composed layout)."""

    @property
    def nodes(self) -> tuple[str, ...]:
        """Return the names of the graph nodes in this process."""
        return self.hosts or (self.node,)


def params_file_args(params_files: Path | Sequence[Path]) -> list[str]:
    """Return ``--params-file F`` for each file in order (rcl: a later file wins)."""
    files = [params_files] if isinstance(params_files, (str, Path)) else list(params_files)
    return [arg for path in files for arg in ('--params-file', str(path))]


def graph_nodes(params_file: Path | Sequence[Path], overrides: Sequence[str], executor: str,
                manager_args: Sequence[str], controller_args: Sequence[str] = (),
                composed: bool = False) -> list[NodeSpec]:
    """
    Return the five nodes of :func:`gantry_common.interface.expected_graph` with arguments.

    ``params_file`` is the scenario's file, or its layers in order (each a ``--params-file``).
    With ``composed``, the three controllers are one process (``gist_controller
    controllers``), in the place of the first.
    """
    common = [*params_file_args(params_file), '-p', f'executor:={executor}']
    for text in overrides:
        common += ['-p', text]
    nodes = []
    for node in api.expected_graph():
        args = list(common)
        if node.axis is not None:
            args += ['-r', f'__node:={node.name}', '-p', f"axis:='{node.axis}'",
                     *controller_args]
        if node.name == api.MANAGER_NODE:
            args += list(manager_args)
        nodes.append(NodeSpec(node.package, node.executable, node.name, args))
    if composed:
        hosted = [n for n in nodes if n.executable == 'controller']
        container = NodeSpec('gist_controller', 'controllers', COMPOSED_NODE,
                             [*common, *controller_args], tuple(n.node for n in hosted))
        nodes = [container if n is hosted[0] else n for n in nodes if n not in hosted[1:]]
    return nodes


def live_node_spec(live: LiveOptions, executor: str) -> NodeSpec:
    """Return the live view's process: no scenario file, it declares no scenario value."""
    return NodeSpec('gantry_experiments', 'live', LIVE_NODE,
                    ['-p', f'executor:={executor}', *live.ros_args()])
