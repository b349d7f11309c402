"""
``gantry-compare``: the baselines and GIST-ILC on the same plant, reference and loop.

Example::

    gantry-compare --out results/compare --trials 20
    gantry-compare --out results/tiny --trials 2 --set samples_per_trial:=1100
    gantry-compare --matrix --out results/matrix --trials 50

The methods, the PID tuning and the convergence rule are those of
:mod:`gantry_experiments.studies.compare`; the matrix is
:mod:`gantry_experiments.studies.matrix`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from gantry_common.files import private_outputs
from gantry_common.spec import ConfigError
from gantry_experiments.cli import interrupted, new_parser, refuse
from gantry_experiments.studies import compare, matrix, parallel
from gantry_experiments.studies.gains import GainSet, packaged_tuned_folder, tuned_gains
from gantry_experiments.studies.methods import METHODS, known_methods
from ilc_core.scenario import Scenario
from ilc_core.scenario_file import check_new_folder, load_scenario

COMPARE_TRIALS = 20
"""Trials per method of the comparison (the matrix: matrix.MATRIX_TRIALS per cell)."""


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = new_parser('gantry-compare',
                        'Run the baselines and GIST-ILC offline on the same scenario.')
    parser.add_argument('--out', type=Path, required=True,
                        help='output folder (new or empty)')
    parser.add_argument('--trials', type=int, default=None,
                        help=f'trials per method (default {COMPARE_TRIALS}; with --matrix, '
                        f'{matrix.MATRIX_TRIALS} per cell)')
    parser.add_argument('--methods', default=','.join(METHODS),
                        help='comma-separated subset of: ' + ', '.join(METHODS))
    parser.add_argument('--config', type=Path, action='append', default=[], metavar='FILE',
                        help='a scenario parameter file layered on the packaged '
                        'experiment.yaml (repeatable: a later one wins; --set wins over all)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NAME:=VALUE', help='override one scenario parameter')
    parser.add_argument('--no-figures', action='store_true', help='tables only')
    parser.add_argument('--matrix', action='store_true',
                        help='run every method on every scenario of the comparison matrix, '
                        'with the paper\'s gains and with the tuned gains of --tuned')
    parser.add_argument('--tuned', type=Path, default=None, metavar='DIR',
                        help='--matrix: folder of tuned gain files <law>.yaml (gantry-tune); '
                        'default: the packaged config/tuned (tuned on realistic plants)')
    parser.add_argument('--tuned-ideal', type=Path, default=None, metavar='DIR',
                        help='--matrix: also run the gain files of DIR, labelled tuned_ideal '
                        '(the packaged ones tuned on ideal plants are config/tuned_ideal)')
    parallel.add_arguments(parser)
    return parser


def method_problem(methods: Sequence[str]) -> str:
    """Return what is wrong with ``--methods`` (an unknown one, by name), or ''."""
    known = known_methods()
    unknown = [m for m in methods if m not in known]
    if unknown:
        return (f'unknown method{"s" if len(unknown) > 1 else ""} {", ".join(unknown)}; '
                f'known: {", ".join(known)}')
    return '' if methods else f'--methods is empty; known: {", ".join(known)}'


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status."""
    args = build_parser().parse_args(argv)
    if args.trials is None:
        args.trials = matrix.MATRIX_TRIALS if args.matrix else COMPARE_TRIALS
    methods = [m.strip() for m in args.methods.split(',') if m.strip()]
    plan = parallel.plan_from(args)
    problem = ('need --trials >= 1' if args.trials < 1
               else method_problem(methods) or parallel.plan_error(plan))
    if problem:
        return refuse('gantry-compare', problem)
    try:
        scenario = load_scenario(args.config, args.overrides)
        check_new_folder(args.out, 'gantry-compare')
        tuned = (tuned_gains(args.tuned or packaged_tuned_folder(), scenario)
                 if args.matrix else {})
        ideal = tuned_gains(args.tuned_ideal, scenario) if args.matrix else {}
    except ConfigError as exc:
        return refuse('gantry-compare', exc)
    with private_outputs(args.out):
        return run(args, scenario, methods, tuned, plan, ideal)


def run(args: argparse.Namespace, scenario: Scenario, methods: list[str],
        tuned: dict[str, GainSet], plan: parallel.Plan,
        ideal: dict[str, GainSet] | None = None) -> int:
    """Run the comparison (or the matrix) and write its outputs; return the exit status."""
    try:
        with parallel.connect(plan) as runner:
            if args.matrix:
                cells = matrix.run_matrix(scenario, methods, tuned, args.trials, runner, ideal)
            else:
                results = compare.run_all(scenario, args.trials, methods, runner)
    except KeyboardInterrupt:
        return interrupted('gantry-compare', '; nothing written')
    if args.matrix:
        compare.write_matrix_outputs(args.out, scenario, args.trials, cells, tuned,
                                     not args.no_figures)
        return 0
    compare.write_comparison(args.out, scenario, args.trials, results, not args.no_figures)
    compare.print_summaries(results)
    print(f'tables and figures: {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
