"""
Benchmark: a learning design on the fixed realistic-tuned PID against that PID alone.

Runs, offline, the packaged realistic-tuned PID (``config/tuned/pid.yaml``) alone and a
learning law on that same feedback, fixed (as the two-stage design of ``gantry-tune`` does:
``tune/two_stage.py``), on every realistic scenario of the matrix, for ``--trials`` trials.
Prints, per scenario, the worst MaxAE over iterations ``--first``..N of the trajectory error
e_d and of the tracking errors e_x and e_y of each, the PID's over the design's (the factor
the design beats it by; below 1 it loses), and the design's status (diverged or tripped: the
first trial that did), then the floor that each level of encoder noise sets
(:func:`noise_floor`). The learning parameters are the scenario file's, changed with
``--set``, or those of a gain file (``--gains FILE``, read as a ``--config`` file before the
``--set`` ones; ``--gains packaged``: the law's packaged realistic-tuned file), whose
feedback part is ignored; a feedback gain given with ``--set`` is refused, since the
feedback stays the PID's. Prints figures; asserts nothing.

    python bench/learning_goal.py --law pid_ilc [--trials 100] [--first 10] \\
        [--set pid_ilc.learning_filter:=inverse ...] [--scenarios NAME,...]
    python bench/learning_goal.py --law noilc --gains packaged
    python bench/learning_goal.py --law noilc --gains packaged --draws 12 --seed 11

``--draws COUNT`` runs, instead of the matrix's scenarios, ``COUNT`` realistic Monte Carlo
draws (:func:`gantry_experiments.studies.scenarios.draw_limits`: masses, dampings, friction
and the flexure mismatched, a non-repeating force, and drawn limits), held out from every
design; each line names the draw's delay, current loop, mode, force and friction factors.

``--model plant`` gives NO-ILC, per scenario, a design model with that scenario's plant
limits (command delay, current loop, structural modes); ``--model identified`` those limits
fitted (:mod:`ilc_core.model_fit`) to the scenario's response measured offline under the PID
alone, as ``gantry-identify`` measures it; each line names the fitted limits.

    python bench/learning_goal.py --law noilc --gains packaged --model plant \\
        --set noilc.q_cutoff:=80.0
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from typing import Any, NamedTuple

from pathlib import Path

import numpy as np

from gantry_experiments.studies import methods, scenarios, scores
from gantry_experiments.identify.run import IdentifyOptions, run_identification
from gantry_experiments.studies.gains import GainSet, packaged_tuned_folder
from gantry_experiments.tune import two_stage
from ilc_core.model_fit import design_limits, fit_response
from ilc_core.scenario import Scenario
from ilc_core.scenario_file import load_scenario, parse_override

FEEDBACK = 'pid'
"""The baseline every design is compared with: the packaged realistic-tuned PID alone."""
IDENTIFY = (IdentifyOptions(rms=0.5, settle=3), IdentifyOptions(rms=2.0, settle=3))
"""The measurements of --model identified, in turn until one is coherent: 0.5 A RMS, then
2 A (with the 50 Hz mode and no delay, the friction at rest holds the stage at 0.5 A in a
cycle that the excitation does not lock: coherence below 0.1), 3 periods dropped."""
FIT_COHERENCE = 0.9
"""The lines the fit uses: coherence above this; a measurement is coherent if the median
line of every axis is above it."""


def worst_errors(rows: list[dict], first: int) -> dict[str, float]:
    """Return the worst MaxAE of e_d, e_x and e_y over iterations ``first``..N (inf: diverged)."""
    return {error: scores.worst_of(rows, key, first) for error, key in scores.ERRORS.items()}


def noise_floor(noise: float, samples: int, trials: int, draws: int = 64,
                seed: int = 0) -> dict[str, float]:
    """
    Return the floor the encoder noise sets on the worst MaxAE of e_d, e_x and e_y (m).

    A stage whose true position follows the reference exactly still measures the noise:
    e_x = (n1 + n2) / 2, e_y = n3, e_d = |e_x - e_y| / sqrt(2), with n white, ``noise`` m RMS
    per encoder and sample (as the plant draws it). The floor is the mean, over ``draws``
    draws, of the highest |e| over ``trials`` trials of ``samples`` samples: what the bench's
    worst MaxAE over those trials reads on such a stage.
    """
    rng = np.random.default_rng(seed)
    peaks = {error: 0.0 for error in scores.ERRORS}
    for _ in range(draws):
        n = rng.normal(0.0, noise, (trials * samples, 3))
        e_x, e_y = 0.5 * (n[:, 0] + n[:, 1]), n[:, 2]
        for error, e in (('e_d', (e_x - e_y) / math.sqrt(2.0)), ('e_x', e_x), ('e_y', e_y)):
            peaks[error] += float(np.max(np.abs(e))) / draws
    return peaks


def fixed_feedback(law: str, base: Scenario) -> tuple[dict[str, Any], GainSet]:
    """Return the packaged feedback gains of ``law``'s feedback law, and that law alone."""
    feedback = two_stage.read_feedback(two_stage.default_feedback_file(law), law, base)
    return feedback, two_stage.feedback_gain_set(base, law, feedback)


def gain_file(law: str, name: str) -> Path:
    """Return the gain file ``name`` (``packaged``: the law's packaged realistic-tuned one)."""
    return packaged_tuned_folder() / f'{law}.yaml' if name == 'packaged' else Path(name)


def baseline_pid(base: Scenario) -> GainSet:
    """Return the packaged realistic-tuned PID alone (GIST-ILC's own feedback is GST's)."""
    return fixed_feedback('pid_ilc', base)[1]


def with_limits(scenario: Scenario, limits: dict[str, Any]) -> Scenario:
    """Return ``scenario`` with these fields of its ``noilc`` block (the design model's)."""
    gains = dataclasses.replace(scenario.gain_blocks['noilc'], **limits)
    return dataclasses.replace(scenario, gain_blocks={**scenario.gain_blocks, 'noilc': gains})


def identified(scenario: Scenario, alone: GainSet) -> tuple[Scenario, str]:
    """
    Return ``scenario`` with NO-ILC's model limits fitted to its measured response, and them.

    ``gantry-identify``'s offline measurement (:data:`IDENTIFY`) of the scenario's plant
    under the PID alone; :func:`ilc_core.model_fit.fit_axis` per axis on its plant response,
    on the lines of coherence above :data:`FIT_COHERENCE`.
    """
    measured = alone.apply(scenario, FEEDBACK)
    for options in IDENTIFY:
        frf, _ = run_identification(measured, options)
        if np.all(np.median(frf.axis_coherence(), axis=0) > FIT_COHERENCE):
            break
    limits = design_limits(fit_response(frf, measured.law_gains, FIT_COHERENCE))
    text = (f" (measured at {options.rms:g} A; fitted: delay {limits['model_delay']}, loop "
            f"{limits['model_amplifier_bandwidth']:.0f} Hz, modes "
            + '/'.join(f'{f:.0f}' for f in limits['model_mode_frequency']) + ' Hz, mass '
            'fractions ' + '/'.join(f'{m:.2f}' for m in limits['model_mode_mass_fraction']) + ')')
    return with_limits(scenario, limits), text


def matched(scenario: Scenario, alone: GainSet) -> tuple[Scenario, str]:
    """Return ``scenario`` with NO-ILC's model limits set to its plant's: delay, loop, modes."""
    plant = scenario.plant
    limits = {'model_delay': plant.command_delay,
              'model_amplifier_bandwidth': plant.amplifier_bandwidth,
              'model_mode_frequency': plant.mode_frequency,
              'model_mode_damping': plant.mode_damping,
              'model_mode_mass_fraction': plant.mode_mass_fraction}
    return with_limits(scenario, limits), ''


MODELS = {'identified': identified, 'plant': matched}
"""--model: how each scenario's NO-ILC design model gets its limits (else the file's)."""


class Comparison(NamedTuple):
    """The worst errors of the PID alone and of the design on it, its status and its rows."""

    baseline: dict[str, float]
    design: dict[str, float]
    status: str
    rows: list[dict]


def compare(scenario: Scenario, law: str, feedback: dict[str, Any], alone: GainSet,
            trials: int, first: int, baselines: dict[str, dict] | None = None,
            key: str = '') -> Comparison:
    """
    Return the worst errors of the PID alone and of ``law`` on it, the status and rows.

    ``baselines``: the PID alone's runs by ``key`` (a scenario's name), reused when there
    (the PID alone is the same for every design of a scenario).
    """
    baselines = {} if baselines is None else baselines
    if not key or key not in baselines:
        baselines[key] = methods.run_method(FEEDBACK, alone.apply(scenario, FEEDBACK), trials)
    design = methods.run_method(law, two_stage.with_feedback(scenario, law, feedback), trials)
    return Comparison(worst_errors(baselines[key]['rows'], first),
                      worst_errors(design['rows'], first), design['status'], design['rows'])


def draw_text(draw: dict[str, float]) -> str:
    """Return what sets one realistic draw apart: its limits, force and friction factors."""
    return (f" ({draw['command_delay']:.0f} samples, loop {draw['amplifier_bandwidth']:.0f} Hz,"
            f" mode {draw['mode_frequency']:.0f} Hz, force {draw['random_force_std']:.2f} N,"
            f" friction x{draw['friction_x1']:.2f} x{draw['friction_x2']:.2f}"
            f" x{draw['friction_y']:.2f}, m_e x{draw['m_e']:.2f})")


def row_text(name: str, baseline: dict[str, float], design: dict[str, float],
             status: str) -> str:
    """Return one scenario's line: both worst errors (µm), their factor and the status."""
    def um(value: float) -> str:
        return f'{value * 1e6:9.2f}' if math.isfinite(value) else f'{"inf":>9s}'

    def factor(error: str) -> str:
        ratio = baseline[error] / design[error] if design[error] > 0.0 else math.inf
        return f'{ratio:6.2f}' if math.isfinite(ratio) else f'{"-":>6s}'
    return (f'{name:22s} ' + ' '.join(um(baseline[e]) for e in scores.ERRORS) + ' | '
            + ' '.join(um(design[e]) for e in scores.ERRORS) + ' | '
            + ' '.join(factor(e) for e in scores.ERRORS) + f'  {status}')


def main(argv: list[str] | None = None) -> int:
    """Run both on every scenario and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--law', required=True, help='the learning law (pid_ilc, noilc, gist)')
    parser.add_argument('--trials', type=int, default=100, help='trials per run (100)')
    parser.add_argument('--first', type=int, default=10,
                        help='the first iteration the worst MaxAE counts (10)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NAME:=VALUE', help='a learning parameter of the law')
    parser.add_argument('--gains', metavar='FILE',
                        help="the learning parameters of this gain file ('packaged': the "
                             "law's packaged tuned file) instead of the scenario file's")
    parser.add_argument('--draws', type=int, default=0, metavar='COUNT',
                        help='run COUNT realistic Monte Carlo draws instead of the scenarios')
    parser.add_argument('--seed', type=int, default=11, help='the draws\' seed (11)')
    parser.add_argument('--model', choices=('file', *MODELS), default='file',
                        help="NO-ILC's design model: the file's; its delay, current loop "
                             'and modes fitted to each scenario measured under the PID alone '
                             "(identified); or the scenario plant's own (plant)")
    parser.add_argument('--scenarios', default=','.join(scenarios.REALISTIC_SCENARIOS),
                        help='comma-separated matrix scenarios (the realistic ones)')
    args = parser.parse_args(argv)
    if not 1 <= args.first <= args.trials:
        parser.error(f'--first {args.first}: must be from 1 to --trials ({args.trials})')
    if not two_stage.is_learning_law(args.law):
        parser.error(f'--law {args.law}: not a learning law on a feedback law')
    if args.model != 'file' and args.law != 'noilc':
        parser.error(f'--model {args.model}: sets a NO-ILC design model, not {args.law}\'s')
    if args.draws < 0:
        parser.error(f'--draws {args.draws}: must be 0 or more')
    configs = [gain_file(args.law, args.gains)] if args.gains else None
    base = load_scenario(configs, args.overrides)
    if args.gains and base.law != args.law:
        parser.error(f'--gains {args.gains}: holds law {base.law}, not {args.law}')
    named = scenarios.named_scenarios(base)
    unknown = [s for s in args.scenarios.split(',') if s not in named]
    if unknown:
        parser.error(f'--scenarios: unknown {", ".join(unknown)}; '
                     f'known: {", ".join(named)}')
    runs = ({f'draw {i}': (scenarios.monte_carlo_scenario(base, draw), draw_text(draw))
             for i, draw in enumerate(scenarios.draw_limits(args.draws, args.seed))}
            if args.draws else {name: (named[name], '') for name in args.scenarios.split(',')})
    two_stage.check_not_set(args.law, dict(map(parse_override, args.overrides)))
    feedback, _ = fixed_feedback(args.law, base)
    alone = baseline_pid(base)
    scalars = ', '.join(f'{k} {v:g}' for k, v in feedback.items() if isinstance(v, (int, float)))
    print(f'{args.law} on the fixed {two_stage.FEEDBACK_LAWS[args.law]} of '
          f'{two_stage.default_feedback_file(args.law).name} ({scalars}) against the PID of '
          f'pid.yaml alone, {args.trials} trials, worst MaxAE over iterations '
          f'{args.first}..{args.trials} (µm); --gains {args.gains or "none"}; '
          f'--set {" ".join(args.overrides) or "none"}; --model {args.model}')
    print(f'{"scenario":22s} {"PID e_d":>9s} {"e_x":>9s} {"e_y":>9s} | {"design e_d":>9s} '
          f'{"e_x":>9s} {"e_y":>9s} | {"x e_d":>6s} {"x e_x":>6s} {"x e_y":>6s}  status')
    start = time.perf_counter()
    for name, (scenario, text) in runs.items():
        if args.model != 'file':
            try:
                scenario, fitted = MODELS[args.model](scenario, alone)
            except ValueError as exc:  # no measurement coherent enough to fit
                print(f'{name:22s} not identified: {exc}{text}', flush=True)
                continue
            text += fitted
        baseline, design, status, _ = compare(scenario, args.law, feedback, alone,
                                              args.trials, args.first)
        print(row_text(name, baseline, design, status) + text, flush=True)
    levels = sorted({s.plant.encoder_noise for s, _ in runs.values()} - {0.0})
    for level in levels:
        floor = noise_floor(level, base.timing.samples_per_trial, args.trials - args.first + 1)
        print(f'noise floor of {level:g} m RMS over iterations {args.first}..{args.trials} '
              '(µm): ' + ', '.join(f'{e} {v * 1e6:.4f}' for e, v in floor.items()))
    print(f'{time.perf_counter() - start:.0f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
