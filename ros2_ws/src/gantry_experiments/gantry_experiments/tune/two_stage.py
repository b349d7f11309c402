"""
The two-stage design of ``gantry-tune``: the feedback first and fixed, then only the learning.

A learning law runs a feedback loop and learns on top of it: PD-ILC and NO-ILC on a PID,
GIST-ILC on its generalized super-twisting (GST) sliding feedback. Searching both at once
spends most candidates on an unstable feedback, where no learning can converge. Here the
feedback gains of the candidate are those of a *feedback file* (a gain file of the feedback
law, by default the packaged realistic-tuned one), exactly, and the study searches only the
learning parameters of :data:`LEARNING_SPACES`.

**Screening.** A :data:`Screen` judges a candidate before it runs; a rejected candidate is not
run, not scored and not counted in the budget: it is recorded as *screened out* with its
reason (an Optuna trial in the PRUNED state, user attribute :data:`SCREENED`).
:func:`screen_for` gives the study's screen: the convergence condition of PD-ILC and NO-ILC
(:func:`convergence_screen`).

Pure of Optuna but for the ``candidate`` objects :func:`suggest` is handed.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from gantry_common.spec import ConfigError
from gantry_experiments.studies.gains import (LEARNING_PREFIX, GainSet, gain_set,
                                              packaged_tuned_folder, read_gain_file)
from gantry_experiments.tune.objective import DIVERGED, Settings
from gist_controller.laws import law_named
from ilc_core.convergence import LEARNING_LAWS, violations
from ilc_core.learning import LearningOptions
from ilc_core.scenario import Scenario

FEEDBACK_LAWS: dict[str, str] = {'pid_ilc': 'pid', 'noilc': 'pid', 'gist': 'gst'}
"""The feedback law of each learning law: its gains are the feedback gains of the learning law."""

LEARNING_SPACES: dict[str, tuple[tuple[str, float, float, bool], ...]] = {
    'pid_ilc': (('learning_gain', 0.05, 2.0, True), ('lead', 0, 5, False),
                ('q_cutoff', 2.0, 200.0, True)),
    'noilc': (('model_delay', 0, 4, False), ('input_weight', 1e-4, 1e6, True),
              ('change_weight', 1e-3, 1e5, True)),
    'gist': (('q', 0.01, 10.0, True), ('epsilon', 1e-6, 1e-2, True),
             ('learning.memory_filter_cutoff', 1.0, 100.0, True),
             ('learning.gain_decay', 0.3, 1.0, False)),
}
"""
The learning parameters each learning law searches on its fixed feedback: (name, low, high,
log scale); an integer gain (lead, model_delay) is searched over the integers low..high.
PD-ILC: the learning gain, the lead (samples) and the Q cutoff (Hz). NO-ILC: the design
model's delay (samples) and the weights r and s, r up to 1e6 (a structural mode near the
feedback's bandwidth needs about 1e4). GIST-ILC: the paper's learning gain q (with beta
fixed: only the product q beta acts) and hold band epsilon, and the memory shaping; its
sliding feedback lam, k1, k2, kc is the GST's.
"""

Screen = Callable[[Scenario], tuple[bool, str]]
"""
Judges a candidate before it runs: given the base scenario running the candidate's design
(``scenario.law_gains``, with its sample time and trial length), returns (ok, reason).
"""
SCREENED = 'screened_out'
"""The user attribute of a screened-out candidate: the screen's reason."""
SCREENED_LIMIT_FACTOR = 10
"""A study screens out at most this many candidates per candidate of its budget, then stops."""


@dataclasses.dataclass(frozen=True)
class TwoStageSettings(Settings):
    """A study of the learning only: the settings and the fixed feedback it runs on."""

    feedback_law: str = ''
    feedback_file: str = ''
    feedback: tuple[tuple[str, Any], ...] = ()
    """The feedback gains, (name, value) in the feedback law's order (tuples as lists)."""


def is_learning_law(law: str) -> bool:
    """Return True for a law the two-stage design applies to (it has a feedback law)."""
    return law in FEEDBACK_LAWS


def feedback_fields(law: str) -> tuple[str, ...]:
    """Return the gains of ``law`` that are its feedback's: the feedback law's fields."""
    gains_type = law_named(FEEDBACK_LAWS[law]).gains_type
    return tuple(f.name for f in dataclasses.fields(gains_type) if 'spec' in f.metadata)


def default_feedback_file(law: str) -> Path:
    """Return the packaged realistic-tuned gain file of the feedback law of ``law``."""
    return packaged_tuned_folder() / f'{FEEDBACK_LAWS[law]}.yaml'


def read_feedback(path: Path, law: str, base: Scenario) -> dict[str, Any]:
    """
    Return the feedback gains of ``law`` held by the gain file ``path``.

    The file is one of the feedback law (``pid.yaml`` for PD-ILC and NO-ILC, ``gst.yaml``
    for GIST-ILC) or of ``law`` itself (its feedback part is taken, the rest ignored).
    """
    file_law, gains = read_gain_file(Path(path), base)
    if file_law not in (FEEDBACK_LAWS[law], law):
        raise ConfigError(f'--feedback {path}: holds law {file_law}; the feedback of {law} is '
                          f'a gain file of law {FEEDBACK_LAWS[law]} (or of {law})')
    return {name: getattr(gains.gains, name) for name in feedback_fields(law)}


def with_feedback(base: Scenario, law: str, feedback: Mapping[str, Any]) -> Scenario:
    """Return ``base`` with the gain block of ``law`` carrying ``feedback`` (law unchanged)."""
    block = law_named(law).block
    gains = gain_set(base, law, feedback).gains
    return dataclasses.replace(base, gain_blocks={**base.gain_blocks, block: gains})


def feedback_gain_set(base: Scenario, law: str, feedback: Mapping[str, Any]) -> GainSet:
    """Return the gain set of the feedback law of ``law`` alone, with ``feedback``."""
    return gain_set(base, FEEDBACK_LAWS[law], feedback)


def settings_of(settings: Settings, path: Path, feedback: Mapping[str, Any]) -> TwoStageSettings:
    """Return ``settings`` as a two-stage study on ``feedback`` read from ``path``."""
    values = {f.name: getattr(settings, f.name) for f in dataclasses.fields(Settings)}
    record = tuple((k, list(v) if isinstance(v, tuple) else v) for k, v in feedback.items())
    return TwoStageSettings(**values, feedback_law=FEEDBACK_LAWS[settings.law],
                            feedback_file=str(Path(path).resolve()), feedback=record)


def check_space(law: str, space: Sequence[tuple[str, float, float, bool]]) -> None:
    """Refuse a search range on a feedback gain: the two-stage design keeps them fixed."""
    fixed = set(feedback_fields(law))
    for name, *_ in space:
        if name in fixed:
            raise ConfigError(f'--space {name}: a feedback gain of {law}, fixed by --feedback '
                              'in the two-stage design; --joint searches it with the learning')


def check_not_set(law: str, user_set: Mapping[str, str]) -> None:
    """Refuse a feedback gain set by --set or --config: the feedback file sets them."""
    prefix = law_named(law).block + '.'
    for name in feedback_fields(law):
        if prefix + name in user_set:
            raise ConfigError(f'{user_set[prefix + name]}: {prefix}{name} is a feedback gain, '
                              f'fixed by the feedback file in the two-stage design; give '
                              '--feedback FILE, or --joint to search it')


def integer_names(law: str) -> frozenset[str]:
    """Return the integer gains of ``law`` and the integer ``learning.*`` options."""
    names = {f.name for f in dataclasses.fields(law_named(law).gains_type)
             if 'spec' in f.metadata and f.type == 'int'}
    names.update(LEARNING_PREFIX + f.name for f in dataclasses.fields(LearningOptions)
                 if 'spec' in f.metadata and f.type == 'int')
    return frozenset(names)


def check_integer_ranges(space: Iterable[tuple[str, float, float, bool]],
                         integers: frozenset[str]) -> None:
    """Refuse a range of an integer gain whose bounds are not integers."""
    for name, low, high, _ in space:
        if name in integers and not (float(low).is_integer() and float(high).is_integer()):
            raise ConfigError(f'--space {name}: an integer gain; LOW and HIGH must be integers')


def suggest(candidate: Any, space: Iterable[tuple[str, float, float, bool]],
            integers: frozenset[str]) -> dict[str, Any]:
    """Return the candidate's values: integers over low..high, floats over [low, high]."""
    return {name: (candidate.suggest_int(name, int(low), int(high), log=log)
                   if name in integers else candidate.suggest_float(name, low, high, log=log))
            for name, low, high, log in space}


def screen_for(settings: Settings) -> Screen | None:
    """
    Return the screen of a study's candidates (None: every candidate runs).

    PD-ILC and NO-ILC: the convergence condition (:mod:`ilc_core.convergence`) in its
    frequency form, on the candidate's design model and on the base scenario's plant
    linearised; a candidate that fails either is screened out with the bands in Hz.
    GIST-ILC (not covered by the condition) and the feedback laws: None.
    """
    if settings.law not in LEARNING_LAWS:
        return None
    return convergence_screen


def convergence_screen(scenario: Scenario) -> tuple[bool, str]:
    """Return (False, the failed check's summary) for a design the condition rejects."""
    try:
        failed = violations(scenario, lifted=False)
    except ConfigError as exc:  # a design loop that is unstable cannot learn either
        return False, f'convergence condition: {exc}'
    if failed:
        return False, 'convergence condition: ' + failed[0].summary()
    return True, ''


class ScreenLimit:
    """An Optuna callback: stops the study once it holds ``limit`` screened-out candidates."""

    def __init__(self, limit: int, already: int) -> None:
        """Count from ``already`` screened-out candidates of the study."""
        self.limit = limit
        self.screened = already

    @property
    def left(self) -> int:
        """Return how many more candidates may be screened out."""
        return max(self.limit - self.screened, 0)

    def __call__(self, study: Any, candidate: Any) -> None:
        """Count ``candidate`` if it was screened out; stop the study at the limit."""
        if SCREENED in candidate.user_attrs:
            self.screened += 1
            if self.screened >= self.limit:
                study.stop()


def screened_record(trials: Iterable[Any]) -> list[dict[str, Any]]:
    """Return {candidate, params, reason} of every screened-out trial, in order."""
    return [{'candidate': t.number + 1, 'params': t.params, 'reason': t.user_attrs[SCREENED]}
            for t in trials if SCREENED in t.user_attrs]


def diverged_count(values: Iterable[float | None]) -> int:
    """Return how many finished candidates diverged or tripped a plant (objective DIVERGED)."""
    return sum(1 for v in values if v is not None and math.isclose(v, DIVERGED))


def report_lines(report: Mapping[str, Any]) -> list[str]:
    """Return the lines of tune.md on the design: the fixed feedback and the screening."""
    lines = []
    design = report.get('design')
    if design is not None and design['feedback_law']:
        gains = ', '.join(f'{k} {v}' for k, v in design['feedback'].items())
        alone = report['held_out_worst_error'].get('feedback')
        lines += ['## Fixed feedback (two-stage design)', '',
                  f'The feedback gains are those of `{design["feedback_file"]}` (law '
                  f'{design["feedback_law"]}), fixed: {gains}. Only the learning parameters '
                  'were searched.' + ('' if alone is None else
                                      f' The feedback alone, worst held-out error: '
                                      f'{alone:.3e} m.'), '']
    screened = report.get('screened', [])
    lines += [f'{report["finished_candidates"]} candidates ran, '
              f'{report.get("diverged_candidates", 0)} of them diverged; {len(screened)} '
              'were screened out before running (not run, not counted in the budget).', '']
    lines += [f'- candidate {s["candidate"]}: {s["reason"]}' for s in screened[:20]]
    if len(screened) > 20:
        lines.append(f'- and {len(screened) - 20} more (tune.json)')
    return lines + ([''] if screened else [])
