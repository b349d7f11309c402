"""
``gantry-tune``: a law's gains from an Optuna study, scored on held-out scenarios.

Example::

    gantry-tune --law gist --out results/tune-gist --budget 200
    gantry-tune --law pid --out results/tune-pid --budget 200 --sampler cmaes

**Words.** A *candidate* is one gain set the study proposes (an Optuna trial); a *trial* is
one iteration of the experiment (ILC trial), as everywhere else in the tools.

**Objective.** For a candidate, every *training* scenario (the nominal plant, with
``--training-encoder`` also the nominal plant with that encoder, and ``--training-draws``
plants drawn like gantry-sweep's Monte Carlo from ``--training-seed``, with
``--training-limits`` also a random command delay, current loop, encoder noise and structural
mode) runs ``--trials`` trials offline; its score is the worst MaxAE over iterations 4..N of
the trajectory error e_d and of the tracking errors e_x and e_y
(:func:`gantry_experiments.studies.scores.run_score`). The objective is the highest of the
three over the training scenarios (:func:`gantry_experiments.tune.objective.worst_error`):
e_d alone cancels a lag common to both axes. **Constraints** (optional): ``--max-tv-u`` (A,
on every iteration's tv_u summed over the 3 axes), ``--max-peak`` (A, on the peak |u|) and
``--max-tv-drift`` (that summed tv_u of the iterations >= 4 at most this fraction above
iteration 4's). A
candidate that violates one scores :data:`PENALTY` plus the relative violation; one that
diverges or trips the plant's envelope scores :data:`DIVERGED`. Both samplers (TPE, CMA-ES)
see the same number.

**Two-stage design** (the learning laws pid_ilc, noilc and gist, by default). The feedback
is designed first and kept fixed: the candidate's feedback gains are those of the gain file
``--feedback FILE`` exactly (default: the packaged realistic-tuned ``pid.yaml`` for pid_ilc
and noilc, ``gst.yaml``, GIST-ILC's own sliding feedback without learning, for gist), and
only the learning parameters are searched
(:data:`gantry_experiments.tune.two_stage.LEARNING_SPACES`): pid_ilc its learning gain, lead
and Q cutoff; noilc its model delay and weights r (up to 1e6) and s; gist q, epsilon and
the memory shaping. The held-out evaluation also scores the feedback alone. ``--joint``
searches the feedback with the learning instead (:data:`DEFAULT_SPACES`, the search that
tuned the packaged learning gain files), for comparison.

**Search space.** Ranges of the law's float and integer gains (an integer gain, such as
lead, is searched over the integers), the built-in space of the law, or ``--space
NAME:LOW:HIGH[:log]`` (repeatable; a plugin law needs it); a name ``learning.*``
(``memory_filter_cutoff``, ``gain_decay``, ``start_trial``) tunes the memory shaping along
with the gains. Every other value keeps the scenario's (in the two-stage design, the
feedback file's). The scenario's own gains (the *start*) are the first candidate.

**Screening.** A study may screen each candidate before it runs: a rejected one is not run,
not counted in the budget, and reported as screened out with its reason (progress line,
tune.json ``screened``, tune.md), apart from the candidates that ran and diverged. If every
candidate is screened out (at most 10 per candidate of the budget), no gain file is written
and the exit status is 4.

**Study.** It lives in ``--storage`` (default: ``sqlite:///OUT/study.db``) under
``--study-name`` (default ``tune-<law>``): running the same command again continues it up to
``--budget`` finished candidates, and several processes given the same storage and name share
it. With one process and a seed, the study is reproducible. No lock file is left behind: the
creation of a new SQLite study is serialised by a lock on the folder that holds it.

**Output** (in ``--out``): ``gains.yaml`` (the law and its tuned block, a gain file for
``gantry-compare --matrix --tuned``), ``tuned.yaml`` (the whole scenario with those gains and
``controller.law``, for ``gantry-experiment --config``), ``tune.json``/``tune.md`` (the best
candidate, the training scores, and the held-out *evaluation*: the mismatch scenarios of the
comparison matrix plus ``--evaluation-draws`` plants from ``--evaluation-seed``, each with the
scenario's and the tuned gains), ``history.png`` and ``importance.png`` (Optuna's plots).

**Worse than the start.** When the tuned gains' worst MaxAE over the held-out scenarios is
above the start's, a warning with both numbers goes to stderr, ``gains.yaml`` and
``tuned.yaml`` are not written (an older pair of this folder is removed) and the exit status
is 3; ``--force`` writes them anyway (status 0). tune.json and tune.md are written either way.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path
from typing import Sequence

from gantry_common.files import private_outputs
from gantry_common.spec import ConfigError
from gantry_experiments.cli import new_parser, refuse
from gantry_experiments.studies import parallel
from gantry_experiments.studies.gains import LEARNING_PREFIX, gain_set
from gantry_experiments.tune import notes, study as tune_study, two_stage
from gantry_experiments.tune.objective import DEFAULT_SPACES, Settings, parse_space
from gist_controller.laws import law_named
from ilc_core.learning import LearningOptions
from ilc_core.parameters import check_read
from ilc_core.scenario import Scenario
from ilc_core.scenario_file import check_new_folder, load_scenario, user_settings

EPILOG = (
    'Learning laws (pid_ilc, noilc, gist) are tuned in two stages by default: the feedback '
    'gains are those of --feedback FILE, fixed (default: the packaged realistic-tuned pid.yaml '
    'for pid_ilc and noilc, gst.yaml for gist), and only the learning parameters are searched '
    '(pid_ilc: learning_gain, lead, q_cutoff; noilc: model_delay, input_weight, change_weight; '
    'gist: q, epsilon, learning.memory_filter_cutoff, learning.gain_decay). --joint searches '
    'the feedback with the learning instead. Candidates a screen rejects are not run, and '
    'are reported as screened out; exit status 4 when every one was.')


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = new_parser('gantry-tune', 'Tune a law\'s gains with Optuna (offline backend).',
                        epilog=EPILOG)
    parser.add_argument('--law', required=True, help='the law to tune (gist, st, gst, pid, '
                        'pid_ilc, noilc, or a plugin)')
    parser.add_argument('--out', type=Path, required=True,
                        help='output folder (new, empty, or this study\'s to continue it)')
    parser.add_argument('--budget', type=int, default=100, metavar='N',
                        help='finished candidates (Optuna trials) the study should hold (100)')
    parser.add_argument('--sampler', choices=('tpe', 'cmaes'), default='tpe',
                        help='Optuna sampler that proposes the candidates (tpe)')
    parser.add_argument('--seed', type=int, default=0, help='sampler seed (0)')
    parser.add_argument('--trials', type=int, default=10,
                        help='experiment trials (ILC iterations) per scenario and candidate '
                        '(default 10)')
    parser.add_argument('--training-draws', type=int, default=4, metavar='N',
                        help='random plants to train on besides the nominal one (4)')
    parser.add_argument('--training-seed', type=int, default=101,
                        help='seed of the training draws (101)')
    parser.add_argument('--training-encoder', type=float, default=0.0, metavar='M',
                        help='also train on the nominal plant with this encoder resolution '
                        '(m; 0 = none)')
    parser.add_argument('--training-limits', action='store_true',
                        help='draw the plant limits too (command delay, current loop, encoder '
                        'noise, structural mode) in the training and evaluation draws, and '
                        'hold out the realistic scenarios of the matrix')
    parser.add_argument('--evaluation-draws', type=int, default=8, metavar='N',
                        help='held-out random plants of the evaluation, besides the matrix\'s '
                        'mismatch scenarios (8)')
    parser.add_argument('--evaluation-seed', type=int, default=202,
                        help='seed of the evaluation draws; must differ from '
                        '--training-seed (202)')
    parser.add_argument('--space', action='append', default=[], metavar='NAME:LOW:HIGH[:log]',
                        help='search range of one gain (default: the law\'s built-in space; '
                        'in the two-stage design, learning parameters only)')
    parser.add_argument('--feedback', type=Path, default=None, metavar='FILE',
                        help='two-stage design: the gain file of the fixed feedback (default: '
                        'the packaged realistic-tuned pid.yaml for pid_ilc and noilc, gst.yaml '
                        'for gist)')
    parser.add_argument('--joint', action='store_true',
                        help='search a learning law\'s feedback gains with its learning, in '
                        'one space (the search of the packaged learning gain files), instead '
                        'of the two-stage design')
    parser.add_argument('--max-tv-u', type=float, default=None, metavar='A',
                        help='constraint: tv_u summed over the 3 axes, of every iteration, '
                        'at most A (none)')
    parser.add_argument('--max-peak', type=float, default=None, metavar='A',
                        help='constraint: peak |u| of any axis at most A (none)')
    parser.add_argument('--max-tv-drift', type=float, default=None, metavar='FRACTION',
                        help='constraint: the summed tv_u of the iterations >= 4 at most '
                        'FRACTION above iteration 4\'s (none)')
    parser.add_argument('--storage', default=None,
                        help='Optuna storage URL (default sqlite:///OUT/study.db)')
    parser.add_argument('--study-name', default=None,
                        help='name of the study in the storage (default tune-<law>)')
    parser.add_argument('--config', type=Path, default=None, help='base scenario YAML')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NAME:=VALUE', help='override one base scenario parameter')
    parser.add_argument('--no-figures', action='store_true',
                        help='no history.png and importance.png')
    parser.add_argument('--force', action='store_true',
                        help='write gains.yaml and tuned.yaml even when the tuned gains are '
                        'worse than the start on the held-out scenarios (otherwise they are '
                        f'not written and the exit status is {tune_study.WORSE_THAN_START})')
    parallel.add_arguments(parser)
    return parser


def settings_from(args: argparse.Namespace) -> Settings:
    """Return the study's settings; ConfigError names what is wrong."""
    law = law_named(args.law).name
    staged = two_stage.is_learning_law(law) and not args.joint
    if args.joint and not two_stage.is_learning_law(law):
        raise ConfigError(f'--joint: law {law} has no separate feedback to search jointly')
    if args.feedback is not None and not staged:
        raise ConfigError('--feedback: the fixed feedback of the two-stage design, for the '
                          f'learning laws ({", ".join(two_stage.FEEDBACK_LAWS)}) without '
                          f'--joint; here --law {law}' + (' --joint' if args.joint else ''))
    built_in = (two_stage.LEARNING_SPACES if staged else DEFAULT_SPACES).get(law)
    space = parse_space(args.space) if args.space else built_in
    if not space:
        raise ConfigError(f'--law {law}: no built-in search space; give --space')
    kinds = ('float', 'int')
    gains = [f.name for f in dataclasses.fields(law_named(law).gains_type)
             if 'spec' in f.metadata and f.type in kinds]
    shaping = [LEARNING_PREFIX + f.name for f in dataclasses.fields(LearningOptions)
               if 'spec' in f.metadata and f.type in kinds]
    for name, *_ in space:
        if name not in gains + shaping:
            raise ConfigError(f'--space {name}: not a float or integer gain of law {law} '
                              f'({", ".join(gains + shaping)})')
    two_stage.check_integer_ranges(space, two_stage.integer_names(law))
    if staged:
        two_stage.check_space(law, space)
    if args.trials < 1 or args.budget < 1 or args.training_draws < 0 or args.evaluation_draws < 0:
        raise ConfigError('need --trials >= 1, --budget >= 1 and draws >= 0')
    if args.training_seed == args.evaluation_seed and args.evaluation_draws > 0:
        raise ConfigError('--evaluation-seed must differ from --training-seed: the '
                          'evaluation plants are held out')
    if not (math.isfinite(args.training_encoder) and args.training_encoder >= 0.0):
        raise ConfigError('--training-encoder must be >= 0 (m)')
    return Settings(law, space, args.trials, args.training_draws, args.training_seed,
                    args.training_encoder, args.evaluation_draws, args.evaluation_seed,
                    args.max_tv_u, args.max_peak, args.max_tv_drift, args.training_limits)


def design_from(args: argparse.Namespace, settings: Settings,
                base: Scenario) -> tuple[Settings, Scenario]:
    """
    Return the settings and base scenario of the study's design.

    Two-stage (a learning law without ``--joint``): the settings name the feedback file and
    its gains, and the base carries them in the law's block. Otherwise both are unchanged.
    """
    if not two_stage.is_learning_law(settings.law) or args.joint:
        return settings, base
    two_stage.check_not_set(settings.law, user_settings(args.config, args.overrides))
    path = args.feedback or two_stage.default_feedback_file(settings.law)
    feedback = two_stage.read_feedback(path, settings.law, base)
    return (two_stage.settings_of(settings, path, feedback),
            two_stage.with_feedback(base, settings.law, feedback))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status."""
    notes.install('gantry-tune')  # Optuna's warnings, as our one-line notes
    args = build_parser().parse_args(argv)
    plan = parallel.plan_from(args)
    try:
        if parallel.plan_error(plan):
            raise ConfigError(parallel.plan_error(plan))
        settings = settings_from(args)
        base = load_scenario(args.config, args.overrides)
        # --law is the one law that runs: another law's block would change nothing.
        check_read(user_settings(args.config, args.overrides), settings.law,
                   f'--law is {settings.law}', '--law {law}')
        gain_set(base, settings.law, {})  # the base has the law's block
        settings, base = design_from(args, settings, base)
        if not tune_study.is_own_study(args.out, settings):
            check_new_folder(args.out, 'gantry-tune')
    except ConfigError as exc:
        return refuse('gantry-tune', exc)
    try:
        # One progress line per candidate, not a bar per batch of scenarios.
        with private_outputs(args.out, markers=(tune_study.SETTINGS_FILE,)), \
                parallel.connect(dataclasses.replace(plan, quiet=True)) as runner:
            return tune_study.run(args, settings, base, runner,
                                  screen=two_stage.screen_for(settings))
    except KeyboardInterrupt:
        print('gantry-tune: interrupted; the study keeps every finished candidate (run '
              'the same command to continue)', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
