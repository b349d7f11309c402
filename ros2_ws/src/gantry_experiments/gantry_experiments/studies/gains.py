"""
Gain sets: a law's gains with the memory shaping they go with, and the gain files.

A gain file (``<law>.yaml``, written by ``gantry-tune``; the packaged ones in
``share/ilc_core/config/tuned``) holds ``controller.law``, that law's block and optionally
``learning.*``. The comparison matrix and the tuner read and apply them through here.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Mapping

from gantry_common.spec import ConfigError
from gist_controller.laws import LAW_PARAMETER, law_named
from ilc_core.learning import LearningOptions
from ilc_core.scenario import Scenario
from ilc_core.scenario_file import SHARED_BLOCK, default_scenario_path, read_parameter_file

LEARNING_PREFIX = 'learning.'
"""Gain files and search spaces may also set the memory shaping, ``learning.*``."""


@dataclasses.dataclass(frozen=True)
class GainSet:
    """A law's gains, and the memory shaping they go with (None: the scenario's)."""

    gains: Any
    learning: LearningOptions | None = None

    def apply(self, scenario: Scenario, law: str) -> Scenario:
        """Return ``scenario`` running ``law`` with these gains (and shaping)."""
        out = scenario.with_law(law, self.gains)
        return out if self.learning is None else dataclasses.replace(out, learning=self.learning)


def gain_set(base: Scenario, law: str, values: Mapping[str, Any]) -> GainSet:
    """Return ``base``'s gains of ``law`` with ``values`` (gain or ``learning.*``) replaced."""
    shaping = {k[len(LEARNING_PREFIX):]: v for k, v in values.items()
               if k.startswith(LEARNING_PREFIX)}
    gains = {k: v for k, v in values.items() if not k.startswith(LEARNING_PREFIX)}
    try:
        return GainSet(dataclasses.replace(base.with_law(law).law_gains, **gains),
                       dataclasses.replace(base.learning, **shaping) if shaping else None)
    except TypeError as exc:
        raise ConfigError(str(exc)) from None


def read_gain_file(path: Path, base: Scenario) -> tuple[str, GainSet]:
    """Return (law, gain set) of a gain file: ``controller.law``, its block, ``learning``."""
    values = read_parameter_file(path).get(SHARED_BLOCK)
    if values is None or LAW_PARAMETER not in values:
        raise ConfigError(f'{path}: a gain file needs {SHARED_BLOCK} with {LAW_PARAMETER}')
    law = law_named(values[LAW_PARAMETER])
    prefix = law.block + '.'
    given = {k[len(prefix):]: v for k, v in values.items()
             if k.startswith(prefix) and k != LAW_PARAMETER}
    given.update((k, v) for k, v in values.items() if k.startswith(LEARNING_PREFIX))
    unknown = [k for k in values if not k.startswith((prefix, LEARNING_PREFIX))
               and k != LAW_PARAMETER]
    if unknown:
        raise ConfigError(f'{path}: a gain file holds one law block (and learning); also '
                          f'found {", ".join(sorted(unknown))}')
    try:
        return law.name, gain_set(base, law.name, given)
    except ConfigError as exc:
        raise ConfigError(f'{path}: {exc}') from None


def packaged_tuned_folder() -> Path:
    """Return the installed folder of the gain files tuned on realistic plants."""
    return default_scenario_path().parent / 'tuned'


def packaged_ideal_folder() -> Path:
    """Return the installed folder of the gain files tuned on ideal plants (tuned_ideal)."""
    return default_scenario_path().parent / 'tuned_ideal'


def tuned_gains(folder: Path | None, base: Scenario) -> dict[str, GainSet]:
    """Return {law: gain set} of every ``<law>.yaml`` gain file in ``folder``."""
    if folder is None:
        return {}
    found = {}
    for path in sorted(Path(folder).glob('*.yaml')):
        law, gains = read_gain_file(path, base)
        if law != path.stem:
            raise ConfigError(f'{path}: holds law {law!r}; name it {law}.yaml')
        found[law] = gains
    return found
