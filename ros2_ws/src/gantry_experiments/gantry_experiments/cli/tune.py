"""
``gantry-tune``: a law's gains from an Optuna study, scored on held-out scenarios.

Example::

    gantry-tune --law gist --out results/tune-gist --budget 200
    gantry-tune --law pid --out results/tune-pid --budget 200 --sampler cmaes

**Objective.** For a candidate gain set, every *training* scenario (the nominal plant,
with ``--training-encoder`` also the nominal plant with that encoder, and
``--training-draws`` plants drawn like gantry-sweep's Monte Carlo from
``--training-seed``, with ``--training-limits`` also a random command delay, current loop,
encoder noise and structural mode) runs ``--trials`` trials offline; its score is the worst MaxAE over
iterations 4..N (:func:`gantry_experiments.studies.scores.worst_maxae`). The objective is the worst
score over the training scenarios. **Constraints** (optional): ``--max-tv-u`` (A, on every
iteration's tv_u), ``--max-peak`` (A, on the peak |u|) and ``--max-tv-drift`` (tv_u of the
iterations >= 4 at most this fraction above iteration 4's). A candidate that violates one
scores :data:`PENALTY` plus the relative violation; one that diverges or trips the plant's
envelope scores :data:`DIVERGED`. Both samplers (TPE, CMA-ES) see the same number.

**Search space.** Ranges of the law's float gains, :data:`DEFAULT_SPACES` for the built-in
laws, or ``--space NAME:LOW:HIGH[:log]`` (repeatable; a plugin law needs it); a name
``learning.memory_filter_cutoff`` or ``learning.gain_decay`` tunes the memory shaping along
with the gains. Every other value keeps the scenario's.

**Study.** It lives in ``--storage`` (default: ``sqlite:///OUT/study.db``) under
``--study-name`` (default ``tune-<law>``): running the same command again continues it up to
``--budget`` finished trials, and several processes given the same storage and name share
it. With one process and a seed, the study is reproducible.

**Output** (in ``--out``): ``gains.yaml`` (the law and its tuned block, a gain file for
``gantry-compare --matrix --tuned``), ``tuned.yaml`` (the whole scenario with those gains and
``controller.law``, for ``gantry-experiment --config``), ``tune.json``/``tune.md`` (the best
trial, the training scores, and the held-out *evaluation*: the mismatch scenarios of the
comparison matrix plus ``--evaluation-draws`` plants from ``--evaluation-seed``, each with the
scenario's and the tuned gains), ``history.png`` and ``importance.png`` (Optuna's plots).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path
from typing import Sequence

from gantry_common.spec import ConfigError
from gantry_experiments.cli import refuse
from gantry_experiments.studies import parallel
from gantry_experiments.studies.gains import LEARNING_PREFIX, gain_set
from gantry_experiments.tune import notes, study as tune_study
from gantry_experiments.tune.objective import DEFAULT_SPACES, Settings, parse_space
from gist_controller.laws import law_named
from ilc_core.learning import LearningOptions
from ilc_core.parameters import check_read
from ilc_core.scenario_file import check_new_folder, load_scenario, user_settings


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='gantry-tune', description='Tune a law\'s gains with Optuna (offline backend).')
    parser.add_argument('--law', required=True, help='the law to tune (gist, st, gst, pid, '
                        'pid_ilc, noilc, or a plugin)')
    parser.add_argument('--out', type=Path, required=True,
                        help='output folder (new, empty, or this study\'s to continue it)')
    parser.add_argument('--budget', type=int, default=100,
                        help='finished Optuna trials the study should hold (100)')
    parser.add_argument('--sampler', choices=('tpe', 'cmaes'), default='tpe')
    parser.add_argument('--seed', type=int, default=0, help='sampler seed (0)')
    parser.add_argument('--trials', type=int, default=10,
                        help='experiment trials (iterations) per scenario (10)')
    parser.add_argument('--training-draws', type=int, default=4)
    parser.add_argument('--training-seed', type=int, default=101)
    parser.add_argument('--training-encoder', type=float, default=0.0, metavar='M',
                        help='also train on the nominal plant with this encoder resolution '
                        '(m; 0 = none)')
    parser.add_argument('--training-limits', action='store_true',
                        help='draw the plant limits too (command delay, current loop, encoder '
                        'noise, structural mode) in the training and evaluation draws, and '
                        'hold out the realistic scenarios of the matrix')
    parser.add_argument('--evaluation-draws', type=int, default=8)
    parser.add_argument('--evaluation-seed', type=int, default=202)
    parser.add_argument('--space', action='append', default=[], metavar='NAME:LOW:HIGH[:log]',
                        help='search range of one gain (default: the law\'s built-in space)')
    parser.add_argument('--max-tv-u', type=float, default=None, metavar='A')
    parser.add_argument('--max-peak', type=float, default=None, metavar='A')
    parser.add_argument('--max-tv-drift', type=float, default=None, metavar='FRACTION')
    parser.add_argument('--storage', default=None,
                        help='Optuna storage URL (default sqlite:///OUT/study.db)')
    parser.add_argument('--study-name', default=None, help='(default tune-<law>)')
    parser.add_argument('--config', type=Path, default=None, help='base scenario YAML')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NAME:=VALUE', help='override one base scenario parameter')
    parser.add_argument('--no-figures', action='store_true')
    parallel.add_arguments(parser)
    return parser


def settings_from(args: argparse.Namespace) -> Settings:
    """Return the study's settings; ConfigError names what is wrong."""
    law = law_named(args.law).name
    space = parse_space(args.space) if args.space else DEFAULT_SPACES.get(law)
    if not space:
        raise ConfigError(f'--law {law}: no built-in search space; give --space')
    gains = [f.name for f in dataclasses.fields(law_named(law).gains_type)
             if 'spec' in f.metadata and f.type == 'float']
    shaping = [LEARNING_PREFIX + f.name for f in dataclasses.fields(LearningOptions)
               if 'spec' in f.metadata and f.type == 'float']
    for name, *_ in space:
        if name not in gains + shaping:
            raise ConfigError(f'--space {name}: not a float gain of law {law} '
                              f'({", ".join(gains + shaping)})')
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
        if not tune_study.is_own_study(args.out, settings):
            check_new_folder(args.out, 'gantry-tune')
    except ConfigError as exc:
        return refuse('gantry-tune', exc)
    try:
        # One progress line per candidate, not a bar per batch of scenarios.
        with parallel.connect(dataclasses.replace(plan, quiet=True)) as runner:
            return tune_study.run(args, settings, base, runner)
    except KeyboardInterrupt:
        print('gantry-tune: interrupted; the study keeps every finished trial (run the '
              'same command to continue)', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
