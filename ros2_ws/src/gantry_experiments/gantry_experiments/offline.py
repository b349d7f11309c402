"""
The offline experiment: plant, three controllers and the learning memory in one loop.

Per sample k the loop does what the node graph does, in the same order and through the
same functions: the plant measures, the reference is sampled, each axis controller
steps with its memory sample, and the plant integrates one period under u(k).
"""

from __future__ import annotations

from typing import Callable, Protocol, Sequence

from gantry_common.interface import AXES
from gantry_sim.plant import GantryPlant
from gantry_sim.reference import reference_sample
from gist_controller.law import AxisOutput, GistAxisController
from ilc_manager.scenario import Scenario
from ilc_manager.learning import next_memory
from ilc_manager.memory import LearningMemory
from ilc_manager.trial import TrialRecord, TrialRecorder


class AxisController(Protocol):
    """What the loop needs of one axis' controller (the GIST law or a baseline)."""

    def reset(self) -> None:
        """Start a trial."""

    def step(self, y: float, y_dot: float, r: float, r_dot: float,
             memory: float) -> AxisOutput:
        """Return the command of this sample; ``memory`` is m_i(k)."""


MemoryUpdate = Callable[[TrialRecord, LearningMemory], LearningMemory]
"""``update(record, memory) -> next memory``: how learning goes from trial i to i + 1."""


class TrialAborted(RuntimeError):
    """The plant left its safety envelope; the trial stopped in the safe state."""


class OfflineLoop:
    """The plant and the three controllers of one experiment, stepped in one process."""

    def __init__(self, scenario: Scenario,
                 controllers: Sequence[AxisController] | None = None) -> None:
        """Build the plant and one controller per axis (by default the GIST law)."""
        self.scenario = scenario
        self.plant = GantryPlant(scenario.plant, scenario.timing)
        if controllers is None:
            controllers = [GistAxisController(scenario.controller,
                                              scenario.timing.sample_time) for _ in AXES]
        if len(controllers) != len(AXES):
            raise ValueError(f'expected {len(AXES)} controllers, got {len(controllers)}')
        self.controllers = list(controllers)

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
            currents = (o1.u, o2.u, oy.u)
            violation = plant.envelope_violation(currents)
            if violation is None:
                plant.step(currents)
                violation = plant.envelope_violation()
            if violation is not None:
                raise TrialAborted(f'trial {memory.trial} aborted: {violation}')
        return recorder.finish()


def run_offline(scenario: Scenario, trials: int,
                on_trial: Callable[[TrialRecord, LearningMemory], None] | None = None,
                first: LearningMemory | None = None,
                controllers: Sequence[AxisController] | None = None,
                update: MemoryUpdate | None = None) -> list[TrialRecord]:
    """
    Run ``trials`` trials with learning between them; return every record.

    ``on_trial(record, next_memory)`` is called after each trial (to persist and report).
    ``first`` resumes from a stored memory; by default learning starts from m_1 = 0.
    ``controllers`` replaces the three GIST controllers (a baseline), ``update`` the
    memory update; by default it is :func:`ilc_manager.learning.next_memory` with the
    scenario's ``learning`` options (the paper's ``m_{i+1} = u_ilc_i`` when they are off).
    """
    fingerprint = scenario.learning_fingerprint()
    memory = first or LearningMemory.zeros(scenario.timing.samples_per_trial, fingerprint)
    loop = OfflineLoop(scenario, controllers)
    if update is None:
        def update(record: TrialRecord, memory: LearningMemory) -> LearningMemory:
            return next_memory(record, memory, scenario.learning, scenario.timing,
                               fingerprint)
    records = []
    for _ in range(trials):
        record = loop.run_trial(memory)
        memory = update(record, memory)
        if on_trial is not None:
            on_trial(record, memory)
        records.append(record)
    return records
