"""
The validated scenario that every layout runs: timing, reference, plant, gains, learning.

Built from flat ROS parameter names (what the nodes declare, what the scenario file
holds); its dictionary is the ``config`` of summary.json, and its fingerprint marks the
memories learned under it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from gantry_common.spec import ConfigError, from_mapping, to_mapping
from gantry_common.timing import LOCKSTEP_CLOCK, ClockOptions, Timing
from gantry_sim.plant import PlantParams, check_modes
from gantry_sim.reference import ReferenceParams
from gist_controller.laws import DEFAULT_LAW, LAW_PARAMETER, Law, law_named, law_of_block
from ilc_core.learning import PAPER_LEARNING, LearningOptions

LAW_BLOCK, _, LAW_KEY = LAW_PARAMETER.partition('.')
"""The block of the scenario that names the law (``controller``), and the key (``law``)."""

SETTLE_FRACTION = 0.1
"""The least rest a trial holds after the move, as a share of ``reference.move_time``."""


def check_trial_length(timing: Timing, reference: ReferenceParams, clock: ClockOptions) -> None:
    """
    Refuse a trial that ends before the reference has moved and settled.

    N Ts must reach ``move_time (1 + SETTLE_FRACTION)``: a shorter trial scores only part
    of the move (changing ``sample_time`` alone shortens it). ``timing.allow_short_trial``
    lets it run.
    """
    settle = SETTLE_FRACTION * reference.move_time
    needed = reference.move_time + settle
    if clock.allow_short_trial or timing.duration >= needed * (1 - 1e-12):
        return
    least = math.ceil(needed / timing.sample_time * (1 - 1e-12))
    raise ConfigError(
        f'samples_per_trial = {timing.samples_per_trial} at sample_time = '
        f'{timing.sample_time!r} s is a {timing.duration:g} s trial, shorter than the move '
        f'(reference.move_time = {reference.move_time!r} s) and a settle of {settle:g} s: '
        f'set samples_per_trial to at least {least}, or timing.allow_short_trial:=true to '
        f'run only its first {timing.duration:g} s')


def command_limit_note(scenario: 'Scenario') -> str | None:
    """
    Return why the law's saturation cannot act, or None: its u_max above the plant's limit.

    A command beyond ``plant.current_limit`` trips the trial (zero force) before the law's
    own saturation ``u_max`` would hold it; a scenario may mean that (a trip test), so this
    is a note, not an error.
    """
    u_max = getattr(scenario.law_gains, 'u_max', None)
    limit = scenario.plant.current_limit
    if u_max is None or u_max <= limit:
        return None
    block = scenario.law_definition.block
    return (f'{block}.u_max = {u_max!r} A is above plant.current_limit = {limit!r} A: a command '
            f'beyond the limit trips the trial instead of saturating (set {block}.u_max to at '
            f'most {limit!r})')


@dataclass(frozen=True)
class Scenario:
    """
    The validated scenario: timing, reference, plant, the law and its gains, learning.

    ``law`` names the law the controllers run (``controller.law``, default ``gist``) and
    ``gain_blocks`` holds the gain blocks given, by block name (``controller`` for GIST's,
    ``pid``, ``st``, ...); the law's own block must be one of them. ``learning`` (how the
    manager shapes the stored memory) defaults to the paper's update, so a scenario built
    without it, or a file without a ``learning`` block, runs the paper's law.
    """

    timing: Timing
    reference: ReferenceParams
    plant: PlantParams
    gain_blocks: dict[str, Any] = field(default_factory=dict)
    learning: LearningOptions = PAPER_LEARNING
    law: str = DEFAULT_LAW
    clock: ClockOptions = LOCKSTEP_CLOCK

    def __post_init__(self) -> None:
        """Check the trial's length, the modes against Ts, the law and its gain block."""
        check_trial_length(self.timing, self.reference, self.clock)
        check_modes(self.plant, self.timing.sample_time)
        law = law_named(self.law)
        gains = self.gain_blocks.get(law.block)
        if gains is None:
            raise ConfigError(f'{LAW_PARAMETER} = {self.law!r} needs its gain block '
                              f'{law.block}.* (missing)')
        law.check_gains(gains)

    @property
    def law_definition(self) -> Law:
        """Return the law the controllers run."""
        return law_named(self.law)

    @property
    def law_gains(self) -> Any:
        """Return the gains of the law the controllers run."""
        return self.gain_blocks[self.law_definition.block]

    def with_law(self, name: str, gains: Any = None) -> 'Scenario':
        """Return this scenario running law ``name`` (with ``gains``, or its block's)."""
        blocks = dict(self.gain_blocks)
        if gains is not None:
            blocks[law_named(name).block] = gains
        return dataclasses.replace(self, law=name, gain_blocks=blocks)

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> 'Scenario':
        """Build from flat dotted parameter names; unknown names are an error."""
        values = dict(values)
        law = values.pop(LAW_PARAMETER, DEFAULT_LAW)
        if not isinstance(law, str):
            raise ConfigError(f'{LAW_PARAMETER}: expected a law name, got {law!r}')
        groups: dict[str, dict[str, Any]] = {'': {}, 'timing': {}, 'reference': {},
                                             'plant': {}, 'learning': {}}
        blocks: dict[str, dict[str, Any]] = {}
        for name, value in values.items():
            head, _, tail = name.partition('.')
            if tail and head in groups:
                groups[head][tail] = value
            elif not tail:
                groups[''][name] = value
            elif law_of_block(head) is not None:
                blocks.setdefault(head, {})[tail] = value
            else:
                raise ConfigError(f'unknown parameter: {name}')
        return cls(
            timing=from_mapping(Timing, groups[''], ''),
            reference=from_mapping(ReferenceParams, groups['reference'], 'reference'),
            plant=from_mapping(PlantParams, groups['plant'], 'plant'),
            gain_blocks={block: from_mapping(law_of_block(block).gains_type, given, block)
                         for block, given in blocks.items()},
            learning=from_mapping(LearningOptions,
                                  {**to_mapping(PAPER_LEARNING), **groups['learning']},
                                  'learning'),
            law=law,
            clock=from_mapping(ClockOptions,
                               {**to_mapping(LOCKSTEP_CLOCK), **groups['timing']}, 'timing'),
        )

    def to_dict(self) -> dict[str, Any]:
        """
        Return the scenario as nested JSON-ready values (the summary's ``config``).

        ``controller.law`` comes first in its block, after the plant; the gains of the law
        that runs are merged under their block's name (the others do not act), so GIST's
        stand beside ``law`` and another law's block follows ``learning``.
        """
        out: dict[str, Any] = dict(to_mapping(self.timing))
        out['timing'] = to_mapping(self.clock)
        out['reference'] = to_mapping(self.reference)
        out['plant'] = to_mapping(self.plant)
        out[LAW_BLOCK] = {LAW_KEY: self.law}
        out['learning'] = to_mapping(self.learning)
        out.setdefault(self.law_definition.block, {}).update(to_mapping(self.law_gains))
        return out

    def learning_fingerprint(self) -> str:
        """
        Return a digest of everything a stored memory depends on.

        A memory learned under another law or other gains, another Ts or another N is not
        valid here.
        """
        key = {'law': self.law, 'gains': to_mapping(self.law_gains), **to_mapping(self.timing)}
        return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()
