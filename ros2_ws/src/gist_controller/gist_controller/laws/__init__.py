"""
The control laws a controller runs, found by name: six built in, more from plugins.

A law is a :class:`Law` (:mod:`gist_controller.laws.base`): the dataclass of its gains
(one block of the scenario, validated by its field specs like every other value), a pure
per-sample controller for one axis (``reset()`` and ``step(y, y_dot, r, r_dot, memory) ->
AxisOutput``) or the compiled kernel that steps it, and, for a learning law, its memory
update between trials (``update(gains, signals) -> m_{i+1}``, shape (N, 3)). Each built-in
law is one module of this package exporting one ``LAW``, written as a plugin is. The
controller nodes and the offline loop build the axis controllers through
:meth:`Law.axis_controller`; the manager and the offline loop both learn through
:meth:`Law.next_profile`. The scenario's ``controller.law`` names the law:

===========  =================  ============================================================
name         gain block         what
===========  =================  ============================================================
``gist``     ``controller.*``   the paper's GIST-ILC (the default); learns m_{i+1} = u_ilc,i
``st``       ``st.*``           classic super-twisting (the GIST kernel with kc = q = 0)
``gst``      ``gst.*``          generalized super-twisting (the GIST kernel with q = 0)
``pid``      ``pid.*``          PID by pole placement on a stated design model
``pid_ilc``  ``pid_ilc.*``      that PID plus the PD-type ILC with a zero-phase Q-filter
``noilc``    ``noilc.*``        that PID plus lifted norm-optimal ILC on its design model
===========  =================  ============================================================

**Plugins.** A distribution adds a law with an entry point in the group
:data:`ENTRY_POINT_GROUP` whose name is the law's name and whose object is a :class:`Law`
(see docs/writing-a-law.md). A plugin cannot take a built-in name, and is
loaded only when a scenario names it or holds its gain block.

**Loaded when asked for.** A built-in law's module is imported the first time the law is
looked up (:func:`law_named`, or an item of :data:`BUILT_IN_LAWS`), so that a controller
process imports only the law it runs and what that law needs (scipy for ``pid_ilc`` and
``noilc``). Names and gain blocks are known without an import (:data:`BUILT_IN_BLOCKS`).
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Iterator, Mapping
from importlib.metadata import entry_points
from typing import Any

from gantry_common.spec import ConfigError
from gist_controller.laws.base import (DIAGNOSTIC_FIELDS, AxisLaw, AxisOutput,
                                       CompiledAxisLaw, KernelAxisController, Law,
                                       TrialSignals)

__all__ = ['BUILT_IN_BLOCKS', 'BUILT_IN_LAWS', 'DEFAULT_LAW', 'DIAGNOSTIC_FIELDS',
           'ENTRY_POINT_GROUP', 'LAW_PARAMETER', 'AxisLaw', 'AxisOutput', 'CompiledAxisLaw',
           'KernelAxisController', 'Law', 'TrialSignals', 'law_named', 'law_names', 'law_of_block']

ENTRY_POINT_GROUP = 'gantry.laws'
"""The entry-point group where plugin laws are found."""
DEFAULT_LAW = 'gist'
LAW_PARAMETER = 'controller.law'
"""The scenario parameter that names the law every controller runs."""

BUILT_IN_BLOCKS: dict[str, str] = {'gist': 'controller', 'st': 'st', 'gst': 'gst',
                                   'pid': 'pid', 'pid_ilc': 'pid_ilc', 'noilc': 'noilc'}
"""Every built-in law's name (the name of its module in this package) and its gain block."""


class _BuiltInLaws(Mapping):
    """The built-in laws by name, each module imported at its first look-up."""

    def __getitem__(self, name: str) -> Law:
        if name not in BUILT_IN_BLOCKS:
            raise KeyError(name)
        return importlib.import_module(f'{__name__}.{name}').LAW

    def __contains__(self, name: object) -> bool:
        return name in BUILT_IN_BLOCKS  # without importing (Mapping's would look it up)

    def __iter__(self) -> Iterator[str]:
        return iter(BUILT_IN_BLOCKS)

    def __len__(self) -> int:
        return len(BUILT_IN_BLOCKS)


BUILT_IN_LAWS: Mapping[str, Law] = _BuiltInLaws()
"""The laws every install has (a read-only mapping; looking one up imports its module)."""


@functools.lru_cache(maxsize=1)
def _plugin_entry_points() -> dict[str, Any]:
    found = {}
    for point in entry_points(group=ENTRY_POINT_GROUP):
        if point.name in BUILT_IN_LAWS:
            raise ConfigError(f'entry point {point.name} = {point.value} ({ENTRY_POINT_GROUP}):'
                              ' that name is a built-in law; choose another')
        found[point.name] = point
    return found


def law_names() -> tuple[str, ...]:
    """Return every law's name: the built-in ones, then the plugins'."""
    return tuple(BUILT_IN_LAWS) + tuple(sorted(_plugin_entry_points()))


@functools.lru_cache(maxsize=None)
def law_named(name: str) -> Law:
    """Return the law ``name``; ConfigError names the known laws or the broken plugin."""
    if name in BUILT_IN_LAWS:
        return BUILT_IN_LAWS[name]
    point = _plugin_entry_points().get(name)
    if point is None:
        raise ConfigError(f'{LAW_PARAMETER} = {name!r}: unknown law; known: '
                          f'{", ".join(law_names())}')
    try:
        law = point.load()
    except Exception as exc:  # a plugin's import error, whatever it is, is its own
        raise ConfigError(f'law {name!r}: loading {point.value} failed: {exc}') from exc
    if not isinstance(law, Law) or law.name != name:
        raise ConfigError(f'law {name!r}: {point.value} must be a gist_controller.laws.Law '
                          f'named {name!r}')
    return law


def law_of_block(block: str) -> Law | None:
    """Return the law whose gain block is ``block`` (None: no law has it)."""
    for name, law_block in BUILT_IN_BLOCKS.items():
        if law_block == block:
            return BUILT_IN_LAWS[name]
    if block in _plugin_entry_points():
        law = law_named(block)
        return law if law.block == block else None
    return None

