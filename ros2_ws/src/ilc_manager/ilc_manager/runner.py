"""
The offline experiment: plant, three controllers and the learning memory in one loop.

Per sample k the loop does what the node graph does, in the same order and through the
same functions: the plant measures, the reference is sampled, each axis controller
steps with its memory sample, and the plant integrates one period under u(k).
"""

from __future__ import annotations

from typing import Callable

from gantry_sim.interface import AXES
from gantry_sim.plant import GantryPlant
from gantry_sim.reference import reference_sample
from gist_controller.law import GistAxisController
from ilc_manager.config import Scenario
from ilc_manager.memory import LearningMemory
from ilc_manager.trial import TrialRecord, TrialRecorder


class OfflineLoop:
    """The plant and the three controllers of one experiment, stepped in one process."""

    def __init__(self, scenario: Scenario) -> None:
        """Build the plant and one controller per axis."""
        self.scenario = scenario
        self.plant = GantryPlant(scenario.plant, scenario.timing)
        self.controllers = [GistAxisController(scenario.controller,
                                               scenario.timing.sample_time) for _ in AXES]

    def run_trial(self, memory: LearningMemory) -> TrialRecord:
        """Run trial ``memory.trial`` with feedforward m_i = ``memory``."""
        timing = self.scenario.timing
        reference = self.scenario.reference
        n = timing.samples_per_trial
        memory.check_for(memory.trial, n, self.scenario.learning_fingerprint(), 'offline')
        plant = self.plant
        plant.reset(memory.trial)
        c1, c2, cy = self.controllers
        for controller in self.controllers:
            controller.reset()
        recorder = TrialRecorder(memory.trial, n)
        m = memory.profile.tolist()
        for k in range(n):
            meas = plant.measure()
            t = timing.time_of(k)
            r, r_dot = reference_sample(t, reference)
            pos, vel = meas.position, meas.velocity
            mk = m[k]
            o1 = c1.step(pos[0], vel[0], r, r_dot, mk[0])
            o2 = c2.step(pos[1], vel[1], r, r_dot, mk[1])
            oy = cy.step(pos[2], vel[2], r, r_dot, mk[2])
            recorder.add_state(k, t, pos, vel)
            recorder.add_reference(k, r, r_dot)
            recorder.add_output(k, 0, o1)
            recorder.add_output(k, 1, o2)
            recorder.add_output(k, 2, oy)
            plant.step((o1.u, o2.u, oy.u))
        return recorder.finish()


def run_offline(scenario: Scenario, trials: int,
                on_trial: Callable[[TrialRecord, LearningMemory], None] | None = None,
                first: LearningMemory | None = None) -> list[TrialRecord]:
    """
    Run ``trials`` trials with learning between them; return every record.

    ``on_trial(record, next_memory)`` is called after each trial (to persist and report).
    ``first`` resumes from a stored memory; by default learning starts from m_1 = 0.
    """
    fingerprint = scenario.learning_fingerprint()
    memory = first or LearningMemory.zeros(scenario.timing.samples_per_trial, fingerprint)
    loop = OfflineLoop(scenario)
    records = []
    for _ in range(trials):
        record = loop.run_trial(memory)
        memory = record.next_memory(fingerprint)
        if on_trial is not None:
            on_trial(record, memory)
        records.append(record)
    return records
