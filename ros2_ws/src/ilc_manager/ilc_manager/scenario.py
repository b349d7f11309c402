"""
The validated scenario that every layout runs: timing, reference, plant, gains, learning.

Built from flat ROS parameter names (what the nodes declare, what the scenario file
holds); its dictionary is the ``config`` of summary.json, and its fingerprint marks the
memories learned under it.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any, Mapping

from gantry_common.spec import ConfigError, from_mapping, to_mapping
from gantry_common.timing import Timing
from gantry_sim.plant import PlantParams
from gantry_sim.reference import ReferenceParams
from gist_controller.law import ControllerGains
from ilc_manager.learning import PAPER_LEARNING, LearningOptions


@dataclass(frozen=True)
class Scenario:
    """
    The validated scenario: timing, reference, plant, controller gains, learning options.

    ``learning`` (how the manager shapes the stored memory) defaults to the paper's
    update, so a scenario built without it, or a file without a ``learning`` block,
    runs the paper's law.
    """

    timing: Timing
    reference: ReferenceParams
    plant: PlantParams
    controller: ControllerGains
    learning: LearningOptions = PAPER_LEARNING

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> 'Scenario':
        """Build from flat dotted parameter names; unknown names are an error."""
        groups: dict[str, dict[str, Any]] = {'': {}, 'reference': {}, 'plant': {},
                                             'controller': {}, 'learning': {}}
        for name, value in values.items():
            head, _, tail = name.partition('.')
            if tail and head in groups:
                groups[head][tail] = value
            elif not tail:
                groups[''][name] = value
            else:
                raise ConfigError(f'unknown parameter: {name}')
        return cls(
            timing=from_mapping(Timing, groups[''], ''),
            reference=from_mapping(ReferenceParams, groups['reference'], 'reference'),
            plant=from_mapping(PlantParams, groups['plant'], 'plant'),
            controller=from_mapping(ControllerGains, groups['controller'], 'controller'),
            learning=from_mapping(LearningOptions,
                                  {**to_mapping(PAPER_LEARNING), **groups['learning']},
                                  'learning'),
        )

    def to_dict(self) -> dict[str, Any]:
        """Return the scenario as nested JSON-ready values (the summary's ``config``)."""
        out: dict[str, Any] = dict(to_mapping(self.timing))
        out['reference'] = to_mapping(self.reference)
        out['plant'] = to_mapping(self.plant)
        out['controller'] = to_mapping(self.controller)
        out['learning'] = to_mapping(self.learning)
        return out

    def learning_fingerprint(self) -> str:
        """
        Return a digest of everything a stored memory depends on.

        A memory learned under other gains, another Ts or another N is not valid here.
        """
        key = {'controller': to_mapping(self.controller), **to_mapping(self.timing)}
        return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()
