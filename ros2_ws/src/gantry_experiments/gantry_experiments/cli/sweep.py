"""
``gantry-sweep``: GIST-ILC with fixed gains over perturbed plants (is it model-free?).

Example::

    gantry-sweep --out results/sweep --trials 10
    gantry-sweep --out results/mc --monte-carlo 1000 --seed 1 --trials 10

The scenarios and outputs are those of :mod:`gantry_experiments.studies.sweep` (with
``--monte-carlo N``, :mod:`gantry_experiments.studies.montecarlo`); they run as batched Dask
tasks (:mod:`gantry_experiments.studies.parallel`): ``--jobs``, ``--scheduler``,
``--batch-size``, ``--quiet``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Sequence

from gantry_common.files import private_outputs
from gantry_common.spec import ConfigError
from gantry_experiments.cli import interrupted, new_parser, refuse
from gantry_experiments.studies import parallel, sweep
from gantry_experiments.studies.methods import METHOD_LAWS, known_methods
from ilc_core.parameters import check_read
from ilc_core.scenario import Scenario
from ilc_core.scenario_file import check_new_folder, load_scenario, user_settings


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = new_parser('gantry-sweep', 'Robustness sweep of GIST-ILC with fixed gains.')
    parser.add_argument('--out', type=Path, required=True, help='output folder (new or empty)')
    parser.add_argument('--trials', type=int, default=10, help='trials per scenario (default 10)')
    parser.add_argument('--method', default='gist_ilc',
                        help='method of gantry_experiments.studies.compare to sweep '
                        '(default gist_ilc)')
    parser.add_argument('--monte-carlo', type=int, default=None, metavar='N',
                        help='run N random plants instead of the fixed scenarios')
    parser.add_argument('--seed', type=int, default=None,
                        help='seed of the --monte-carlo draw (default 0)')
    parser.add_argument('--config', type=Path, action='append', default=[], metavar='FILE',
                        help='a scenario parameter file layered on the packaged '
                        'experiment.yaml (repeatable: a later one wins; --set wins over all)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NAME:=VALUE', help='override one base scenario parameter')
    parser.add_argument('--no-figures', action='store_true', help='no --monte-carlo figure')
    parallel.add_arguments(parser)
    return parser


def check_method_reads(args: argparse.Namespace) -> None:
    """Refuse a gain block the user set that the one law of --method does not read."""
    if args.method not in known_methods():
        return  # the run names the unknown method
    law = METHOD_LAWS.get(args.method, (args.method, None))[0]
    method_of = {name: method for method, (name, _) in reversed(METHOD_LAWS.items())}
    check_read(user_settings(args.config, args.overrides), law,
               f'--method {args.method} runs law {law}',
               lambda other: f'--method {method_of.get(other, other)}')


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status."""
    started = time.perf_counter()
    args = build_parser().parse_args(argv)
    plan = parallel.plan_from(args)
    problem = parallel.plan_error(plan)
    if args.trials < 1:
        problem = 'need --trials >= 1'
    elif args.monte_carlo is not None and args.monte_carlo < 1:
        problem = 'need --monte-carlo >= 1'
    elif args.seed is not None and args.monte_carlo is None:
        problem = '--seed needs --monte-carlo'
    if problem:
        return refuse('gantry-sweep', problem)
    try:
        base = load_scenario(args.config, args.overrides)
        check_method_reads(args)
        check_new_folder(args.out, 'gantry-sweep')
    except ConfigError as exc:
        return refuse('gantry-sweep', exc)
    with private_outputs(args.out):
        return run(args, base, plan, started)


def run(args: argparse.Namespace, base: Scenario, plan: parallel.Plan, started: float) -> int:
    """Run the sweep (or the Monte Carlo) and write its outputs; return the exit status."""
    seed = 0 if args.seed is None else args.seed
    try:
        # The cluster lives only while the runs do; tables and figures are written after.
        with parallel.connect(plan) as runner:
            where = runner.description
            if args.monte_carlo is not None:
                batch = parallel.batch_size_for(args.monte_carlo, runner.workers(),
                                                runner.batch_size)
                plants, wall = sweep.run_monte_carlo(base, args.monte_carlo, seed, args.trials,
                                                     runner, args.method)
            else:
                results, wall = sweep.run_sweep(base, args.trials, runner, args.method)
    except KeyboardInterrupt:
        return interrupted('gantry-sweep', '; nothing written')
    args.out.mkdir(parents=True, exist_ok=True)
    if args.monte_carlo is not None:
        sweep.write_monte_carlo(args.out, base, args.trials, args.method, seed, plants, wall,
                                where, batch, started, not args.no_figures)
    else:
        sweep.write_sweep(args.out, base, args.trials, args.method, args.jobs, results, wall,
                          where, started)
    return 0


if __name__ == '__main__':
    sys.exit(main())
