"""
The scenario file: one ROS 2 parameter YAML, read as rcl reads it, into a Scenario.

The file ``config/experiment.yaml`` of this package is the single source of the
scenario; ``--config`` files layer on it in order (a later file wins), then ``--set``. Its
``/**`` block holds every value that more than one node needs (timing, reference, plant,
controller gains, learning); the per-node blocks hold node options.
The offline backend reads the ``/**`` block; the nodes receive the same file as
``--params-file`` and build the same :class:`ilc_core.scenario.Scenario`.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import yaml

from gantry_common.spec import ConfigError
from gist_controller.laws import LAW_PARAMETER, law_of_block
from ilc_core.parameters import closest_names, known_names, unknown_message
from ilc_core.scenario import Scenario

SHARED_BLOCK = '/**'
SCENARIO_FILE = 'experiment.yaml'
PACKAGE = 'ilc_core'


def default_scenario_path() -> Path:
    """
    Return the path of the packaged scenario YAML.

    Looks in the colcon install share (``<prefix>/share/ilc_core/config``), then in
    the source tree, so it works from an install and from a checkout.
    """
    here = Path(__file__).resolve()
    candidates = [here.parents[1] / 'config' / SCENARIO_FILE]
    # <prefix>/lib/pythonX.Y/site-packages/ilc_core/scenario_file.py -> share/...
    if len(here.parents) > 4:
        candidates.insert(0, here.parents[4] / 'share' / PACKAGE / 'config' / SCENARIO_FILE)
    for path in candidates:
        if path.is_file():
            return path
    raise ConfigError(f'scenario file {SCENARIO_FILE} not found in: '
                      + ', '.join(str(p) for p in candidates))


# The doubles of rcl's parameter parser: strtod of the whole scalar, plus YAML's .inf/.nan.
# A '.' or an exponent is required, so a bare integer stays int (rcl tries strtol first).
_FLOAT_TAG = 'tag:yaml.org,2002:float'
_FLOAT = re.compile(r'''^(?:[-+]?(?:[0-9]+\.[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?
                        |[-+]?[0-9]+[eE][-+]?[0-9]+
                        |[-+]?\.(?:inf|Inf|INF)
                        |\.(?:nan|NaN|NAN))$''', re.VERBOSE)


class ParameterLoader(yaml.SafeLoader):
    """
    A SafeLoader that reads floats as rcl does: ``1e-6``, ``1E3``, ``.5``, ``5.`` are doubles.

    PyYAML follows YAML 1.1, where ``1e-6`` is a string; rcl reads it as a double, so the
    offline runner and the nodes would disagree about the same file.
    """


# Swap the YAML 1.1 float resolver for _FLOAT in place (resolvers are tried in order). Its
# underscore and base-60 forms are gone too: rcl reads those as strings.
ParameterLoader.yaml_implicit_resolvers = {
    first: [(tag, _FLOAT if tag == _FLOAT_TAG else regexp) for tag, regexp in resolvers]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}


def load_yaml(text: str) -> Any:
    """Parse YAML text with :class:`ParameterLoader` (floats as rcl reads them)."""
    return yaml.load(text, Loader=ParameterLoader)


def flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Flatten nested parameter dicts into ROS-style dotted names."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, Mapping):
            out.update(flatten(value, name))
        else:
            out[name] = value
    return out


def read_parameter_file(path: Path) -> dict[str, dict[str, Any]]:
    """Return ``{node_key: {dotted_name: value}}`` from a ROS 2 parameter YAML."""
    try:
        tree = load_yaml(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f'{path}: cannot read parameter file: {exc}') from exc
    if not isinstance(tree, Mapping):
        raise ConfigError(f'{path}: expected a mapping of node names')
    blocks: dict[str, dict[str, Any]] = {}
    for node, body in tree.items():
        if not isinstance(body, Mapping) or set(body) != {'ros__parameters'}:
            raise ConfigError(f'{path}: block {node!r} must hold exactly ros__parameters')
        params = body['ros__parameters']
        if not isinstance(params, Mapping):
            raise ConfigError(f'{path}: {node}.ros__parameters must be a mapping')
        blocks[str(node)] = flatten(params)
    return blocks


def parse_override(text: str) -> tuple[str, Any]:
    """
    Parse ``name:=value``; the value is read as YAML like ``ros2 -p``, and may hold ``=``.

    ``name=value`` is refused with the right syntax: rcl takes only ``:=``, and a single
    ``=`` would reach the nodes as a different parameter.
    """
    name, sep, raw = text.partition(':=')
    if not sep or '=' in name:
        if '=' in text:
            bare, _, value = text.partition('=')
            example = _example_name(bare.strip().rstrip(':'))
            raise ConfigError(f'--set {text}: use NAME:=VALUE, e.g. --set {example}:={value}')
        raise ConfigError(f'--set {text}: expected NAME:=VALUE')
    name = name.strip()
    if not name:
        raise ConfigError(f'--set {text}: empty parameter name')
    try:
        value = load_yaml(raw)
    except yaml.YAMLError as exc:
        raise ConfigError(f'--set {text}: value is not valid YAML: {exc}') from exc
    return name, value


def _example_name(name: str) -> str:
    """Return ``name`` if known, else the closest known name (``k1`` -> ``controller.k1``)."""
    names = known_names()
    if name in names:
        return name
    close = closest_names(name, names)
    return close[0] if close else name


def _law_parameter(name: str, values: Iterable[str]) -> bool:
    """Return True for ``controller.law`` or a gain of a law whose block the file lacks."""
    if name == LAW_PARAMETER:
        return True
    head = name.partition('.')[0]
    return (not any(v.startswith(head + '.') for v in values)
            and law_of_block(head) is not None)


def _shared_values(path: Path) -> dict[str, Any]:
    """Return the ``/**`` block of a parameter file (ConfigError naming the file)."""
    blocks = read_parameter_file(path)
    if SHARED_BLOCK not in blocks:
        raise ConfigError(f'{path}: no {SHARED_BLOCK} block with the shared scenario')
    return dict(blocks[SHARED_BLOCK])


def _overrides(values: Mapping[str, Any], overrides: Iterable[str]) -> dict[str, tuple]:
    """Return {name: (value, '--set TEXT')} of the overrides; unknown names are refused."""
    known = [*values, *(n for n in known_names() if n not in values)]
    out: dict[str, tuple] = {}
    for text in overrides:
        name, value = parse_override(text)
        if name not in values and not _law_parameter(name, values):
            raise ConfigError(unknown_message(name, f'--set {text}', known))
        out[name] = (value, f'--set {text}')
    return out


PACKAGED_SOURCE = f'{SCENARIO_FILE} (packaged)'
"""Where a value of the packaged scenario comes from, as the provenance names it."""


def config_layers(configs: Path | str | Sequence[Path | str] | None) -> list[Path]:
    """
    Return the scenario's files in the order they apply: the packaged one, then each given.

    A later file wins, as with repeated ``--params-file``: a file need hold only what it
    changes (a tuned gain file, say).
    """
    if configs is None:
        given: list[Path] = []
    elif isinstance(configs, (str, Path)):
        given = [Path(configs)]
    else:
        given = [Path(c) for c in configs]
    return [default_scenario_path(), *given]


def _layered(layers: Sequence[Path]) -> tuple[dict[str, Any], dict[str, str]]:
    """Return the ``/**`` values of ``layers`` merged in order, and the file each came from."""
    values: dict[str, Any] = {}
    sources: dict[str, str] = {}
    for index, path in enumerate(layers):
        for name, value in _shared_values(path).items():
            values[name] = value
            sources[name] = PACKAGED_SOURCE if index == 0 else str(path)
    return values, sources


def _blame(message: str, layers: Sequence[Path], given: Mapping[str, tuple]) -> str:
    """
    Return who made a scenario fail: the override the message names, else a file, else all.

    Every scenario message starts with the dotted name it is about (``name = value: ...``,
    ``name: ...``, ``name[i] ...``). A message about no overridden name is that of the first
    file whose layer fails (the files before it load), else that of the overrides together.
    """
    for name, (_, source) in reversed(list(given.items())):
        if re.match(re.escape(name) + r'(?:[ :\[]|$)', message):
            return source
    for count in range(1, len(layers) + 1):
        try:
            Scenario.from_parameters(_layered(layers[:count])[0])
        except ConfigError:
            return str(layers[count - 1])
    return ' '.join(source for _, source in given.values()) or str(layers[-1])


def load_scenario(configs: Path | str | Sequence[Path | str] | None = None,
                  overrides: Iterable[str] = ()) -> Scenario:
    """
    Load the packaged scenario, then each ``--config`` file in order, then the overrides.

    An error names what the user gave that is wrong: the ``--set NAME:=VALUE`` it is about,
    or the file.
    """
    layers = config_layers(configs)
    file_values, _ = _layered(layers)
    given = _overrides(file_values, overrides)
    values = {**file_values, **{name: value for name, (value, _) in given.items()}}
    try:
        return Scenario.from_parameters(values)
    except ConfigError as exc:
        raise ConfigError(f'{_blame(str(exc), layers, given)}: {exc}') from None


def scenario_values(configs: Path | str | Sequence[Path | str] | None,
                    overrides: Iterable[str] = ()) -> tuple[dict[str, Any], dict[str, str]]:
    """
    Return the scenario's values, unvalidated, and {name: where its value came from}.

    That is the packaged file, the last ``--config`` file that holds it, or its
    ``--set NAME:=VALUE`` (an unknown name is refused).
    """
    values, sources = _layered(config_layers(configs))
    for name, (value, source) in _overrides(values, overrides).items():
        values[name] = value
        sources[name] = source
    return values, sources


def scenario_sources(configs: Path | str | Sequence[Path | str] | None,
                     overrides: Iterable[str]) -> dict[str, str]:
    """Return {name: where its value came from} for every value of the scenario."""
    return scenario_values(configs, overrides)[1]


def user_settings(configs: Path | str | Sequence[Path | str] | None,
                  overrides: Iterable[str]) -> dict[str, str]:
    """
    Return {name: where the user set it} for every value beyond the packaged scenario.

    That is each override (``--set NAME:=VALUE``), and each value of a ``--config`` file that
    differs from the packaged file's (the packaged file holds every law's block, so a copy
    of it sets nothing). Call after :func:`load_scenario` accepted the same input.
    """
    layers = config_layers(configs)
    packaged = _shared_values(layers[0])
    values, sources = _layered(layers)
    out = {name: sources[name] for name, value in values.items()
           if sources[name] != PACKAGED_SOURCE
           and (name not in packaged or packaged[name] != value)}
    for text in overrides:
        name, _ = parse_override(text)
        out[name] = f'--set {text}'
    return out


def check_new_folder(out: Path, prog: str) -> None:
    """Raise ConfigError unless ``out`` is absent or an empty folder."""
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ConfigError(f'{out}: exists and is not an empty folder')
