"""
Every scenario parameter a user can set, from the specs that validate it, and who reads it.

The scenario (:class:`ilc_core.scenario.Scenario`) is made of blocks: the trial's
``sample_time`` and ``samples_per_trial``, ``timing.*``, ``reference.*``, ``plant.*``,
``controller.law``, one gain block per law (``controller.*`` for GIST, ``st.*``, ...) and
``learning.*``. Each value's description, unit and range are its field's
:class:`~gantry_common.spec.Spec`; this module walks them in file order, so the listing
(``gantry-params``), the manual's parameter page and the suggestions of the error messages
come from the same specs that validate the values.

**Who reads a block.** The shared blocks and ``controller.law`` act under every law; a gain
block only under its law; ``learning.*`` only under a law that learns (its memory update
proposes m_{i+1}: gist, pid_ilc, noilc): under the others the memory stays zero, and
shaping zero gives zero.
"""

from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass
from typing import Any, Callable, Mapping

from gantry_common.spec import ConfigError, Spec, spec_of
from gantry_common.timing import ClockOptions, Timing
from gantry_sim.plant import PlantParams
from gantry_sim.reference import ReferenceParams
from gist_controller.laws import LAW_PARAMETER, law_named, law_names
from ilc_core.learning import LearningOptions

LISTING_TOOL = 'gantry-params'
"""The command that lists every parameter (named by the error messages)."""
LEARNING_BLOCK = 'learning'


@dataclass(frozen=True)
class Parameter:
    """One scenario parameter: its dotted name, block, type, spec and the laws that read it."""

    name: str
    block: str
    field_type: str
    spec: Spec
    laws: tuple[str, ...]


@dataclass(frozen=True)
class Block:
    """One block of the scenario: its prefix ('' for the trial's values) and parameters."""

    name: str
    title: str
    laws: tuple[str, ...]
    parameters: tuple[Parameter, ...]


def learning_laws() -> tuple[str, ...]:
    """Return the laws that learn (have a memory update), in :func:`law_names` order."""
    return tuple(n for n in law_names() if law_named(n).update is not None)


def _fields(block: str, cls: type, laws: tuple[str, ...]) -> tuple[Parameter, ...]:
    out = []
    for field in dataclasses.fields(cls):
        if 'spec' in field.metadata:
            name = f'{block}.{field.name}' if block else field.name
            out.append(Parameter(name, block, str(field.type), spec_of(field), laws))
    return tuple(out)


def law_parameter() -> Parameter:
    """Return ``controller.law``: not a field of a gains dataclass, read by every law."""
    names = law_names()
    spec = Spec('The law every controller runs (its gains: the block of that name)',
                choices=names)
    return Parameter(LAW_PARAMETER, LAW_PARAMETER.partition('.')[0], 'str', spec, names)


def parameter_blocks() -> tuple[Block, ...]:
    """Return every block of the scenario in the packaged file's order, with its parameters."""
    every = law_names()
    blocks = [Block('', 'trial', every, _fields('', Timing, every)),
              Block('timing', 'timing', every, _fields('timing', ClockOptions, every)),
              Block('reference', 'reference', every,
                    _fields('reference', ReferenceParams, every)),
              Block('plant', 'plant', every, _fields('plant', PlantParams, every))]
    for name in every:
        law = law_named(name)
        gains = _fields(law.block, law.gains_type, (name,))
        if law.block == LAW_PARAMETER.partition('.')[0]:
            gains = (law_parameter(),) + gains
        blocks.append(Block(law.block, law.block, (name,), gains))
    learners = learning_laws()
    blocks.append(Block(LEARNING_BLOCK, LEARNING_BLOCK, learners,
                        _fields(LEARNING_BLOCK, LearningOptions, learners)))
    return tuple(blocks)


def parameters(law: str | None = None) -> list[Parameter]:
    """Return every parameter, or only those law ``law`` reads (ConfigError: unknown law)."""
    if law is not None:
        law = law_named(law).name
    return [p for block in parameter_blocks() for p in block.parameters
            if law is None or law in p.laws]


def known_names() -> list[str]:
    """Return every dotted parameter name, in file order."""
    return [p.name for p in parameters()]


def laws_reading(name: str) -> tuple[str, ...]:
    """Return the laws that read parameter ``name`` (empty: no known parameter)."""
    for p in parameters():
        if p.name == name:
            return p.laws
    return ()


def closest_names(name: str, names: list[str] | None = None) -> list[str]:
    """
    Return the known names closest to ``name``: by spelling, else those that end like it.

    A bare ``k1`` is most likely a gain without its block: then every ``<block>.k1``.
    """
    names = known_names() if names is None else names
    close = difflib.get_close_matches(name, names, n=3, cutoff=0.75)
    if close:
        best = difflib.SequenceMatcher(None, name, close[0]).ratio()
        # Only the near-best: controller.k11 means controller.k1, not also controller.kc.
        return [n for n in close
                if difflib.SequenceMatcher(None, name, n).ratio() >= best - 0.05]
    return [n for n in names if n.endswith('.' + name)][:3]


def unknown_message(name: str, source: str, names: list[str] | None = None) -> str:
    """Return the message of an unknown parameter: the closest names and the listing tool."""
    close = closest_names(name, names)
    hint = f'; did you mean {" or ".join(close)}?' if close else ''
    return (f'unknown parameter {name} ({source}){hint} '
            f'({LISTING_TOOL} lists every parameter)')


def check_read(settings: Mapping[str, str], law: str, chosen: str,
               switch: str | Callable[[str], str]) -> None:
    """
    Refuse a value the user set that law ``law`` does not read (it would change nothing).

    ``settings`` maps each dotted name the user set to where (``--set NAME:=VALUE`` or a
    file); ``chosen`` says how the law was chosen (``controller.law is gist``) and
    ``switch`` how to choose another (``--set controller.law:={law}``, or a function of
    the law's name).
    """
    for name, source in settings.items():
        readers = laws_reading(name)
        if not readers or law in readers:
            continue
        who = (f'law {readers[0]}' if len(readers) == 1
               else f'the laws {", ".join(readers)}')
        other = '' if len(readers) == 1 else ' (or another of them)'
        fix = switch(readers[0]) if callable(switch) else switch.format(law=readers[0])
        raise ConfigError(f'{source}: {name} is read by {who}, but {chosen}; add '
                          f'{fix}{other} or drop it')


def format_range(parameter: Parameter) -> str:
    """Return the admissible values of a parameter: an interval, choices or ``any``."""
    spec = parameter.spec
    if parameter.field_type == 'bool':
        return 'true, false'
    if spec.choices is not None:
        return ', '.join(spec.choices)
    if parameter.field_type == 'str':
        return 'any text'
    if spec.low is None and spec.high is None:
        interval = 'any'
    else:
        low = '(-inf' if spec.low is None else ('(' if spec.low_open else '[') + f'{spec.low:g}'
        high = 'inf)' if spec.high is None else f'{spec.high:g}]'
        interval = f'{low}, {high}'
    if parameter.field_type == 'int':
        interval = f'whole number in {interval}' if interval != 'any' else 'whole number'
    if parameter.field_type.startswith('tuple'):
        count = f'{spec.length} values' if spec.length is not None else 'values'
        interval = f'{count} in {interval}' if interval != 'any' else count
    return interval


DISPLAY_DIGITS = 12
"""Significant digits a listed float shows: 9.669500000000001 (a sum in binary) as 9.6695."""


def format_value(value: Any) -> str:
    """
    Return a parameter value as a file writes it (``true``, ``[1.0, 2.0]``), for reading.

    A float shows DISPLAY_DIGITS significant digits, as its shortest form (``1.0``, ``0.001``).
    """
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(format_value(v) for v in value) + ']'
    if isinstance(value, float):
        return repr(float(f'{value:.{DISPLAY_DIGITS}g}'))
    return str(value)
