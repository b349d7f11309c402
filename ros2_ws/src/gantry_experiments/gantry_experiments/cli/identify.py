"""
``gantry-identify``: measure each axis's frequency response in closed loop with a multisine.

Example::

    gantry-identify --out results/frf
    gantry-identify --out results/frf-delay --set plant.command_delay:=1 --model
    gantry-identify --out results/frf-gist --scenario-law --set controller.epsilon:=0.0

Each axis in turn gets the multisine added to the command of the fixed feedback (by
default the packaged tuned PID, ``config/tuned/pid.yaml``), at rest and with learning off;
frf.npz, frf.csv and bode.png hold the process sensitivity PS, the sensitivity S, the
plant P = PS / S and the coherence (:mod:`gantry_experiments.identify`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from gantry_common.files import private_outputs
from gantry_common.spec import ConfigError
from gantry_experiments.cli import description_of, done, interrupted, new_parser, refuse
from gantry_experiments.identify.outputs import (fit_lines, model_lines, summary_lines,
                                                 write_bode, write_frf)
from gantry_experiments.identify.run import (IdentifyOptions, coherent_band, injection_warning,
                                             model_deviations, run_identification)
from ilc_core.frf_model import pid_kernel_rows
from gantry_experiments.studies.gains import packaged_tuned_folder, read_gain_file
from ilc_core.identify import GRIDS, PHASES
from ilc_core.model_fit import design_limits, fit_response, set_arguments
from ilc_core.offline import TrialAborted
from ilc_core.scenario_file import check_new_folder, load_scenario

DEFAULTS = IdentifyOptions()


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = new_parser('gantry-identify', description_of(__doc__))
    parser.add_argument('--out', type=Path, required=True, help='output folder (new or empty)')
    parser.add_argument('--config', type=Path, default=None,
                        help='scenario YAML (default: the packaged experiment.yaml)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NAME:=VALUE', help='override one scenario parameter')
    parser.add_argument('--gains', type=Path, default=None, metavar='FILE',
                        help='gain file of the feedback (default: the packaged tuned '
                        'config/tuned/pid.yaml)')
    parser.add_argument('--scenario-law', action='store_true',
                        help="run the scenario's own law and gains instead of --gains")
    parser.add_argument('--period', type=float, default=DEFAULTS.period,
                        help=f'multisine period, s; the line spacing is its inverse '
                        f'(default {DEFAULTS.period})')
    parser.add_argument('--periods', type=int, default=DEFAULTS.periods,
                        help=f'periods averaged per axis (default {DEFAULTS.periods})')
    parser.add_argument('--settle', type=int, default=DEFAULTS.settle,
                        help=f'periods dropped first (default {DEFAULTS.settle})')
    parser.add_argument('--f-min', type=float, default=DEFAULTS.f_min,
                        help=f'lowest excited frequency, Hz (default {DEFAULTS.f_min})')
    parser.add_argument('--f-max', type=float, default=DEFAULTS.f_max,
                        help=f'highest excited frequency, Hz (default {DEFAULTS.f_max})')
    parser.add_argument('--rms', type=float, default=DEFAULTS.rms,
                        help=f'RMS of the excitation current, A (default {DEFAULTS.rms})')
    parser.add_argument('--grid', choices=GRIDS, default=DEFAULTS.grid,
                        help='odd (default): odd harmonics only; full: every harmonic')
    parser.add_argument('--phase', choices=PHASES, default=DEFAULTS.phase,
                        help='schroeder (default): low crest factor; random: seeded phases')
    parser.add_argument('--seed', type=int, default=DEFAULTS.seed,
                        help=f'seed of the random phases (default {DEFAULTS.seed})')
    parser.add_argument('--model', action='store_true',
                        help='also print the deviation from the analytic response of the '
                        "scenario's plant linearised at rest with its PID (a PID-kernel law)")
    parser.add_argument('--fit', action='store_true',
                        help="also fit each axis's delay, current loop and structural mode "
                             "(ilc_core.model_fit) and print them as NO-ILC's design model")
    parser.add_argument('--no-figure', action='store_true', help='no bode.png')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status."""
    args = build_parser().parse_args(argv)
    options = IdentifyOptions(args.period, args.periods, args.settle, args.f_min, args.f_max,
                              args.rms, args.grid, args.phase, args.seed)
    problem = options.problem()
    if args.scenario_law and args.gains is not None:
        problem = '--gains and --scenario-law exclude each other'
    if problem:
        return refuse('gantry-identify', problem)
    try:
        scenario = load_scenario(args.config, args.overrides)
        if not args.scenario_law:
            law, gains = read_gain_file(args.gains or packaged_tuned_folder() / 'pid.yaml',
                                        scenario)
            scenario = gains.apply(scenario, law)
        if args.model or args.fit:
            pid_kernel_rows(scenario)
        check_new_folder(args.out, 'gantry-identify')
    except (ConfigError, ValueError) as exc:
        return refuse('gantry-identify', exc)
    warning = injection_warning(scenario)
    if warning:
        print(f'gantry-identify: warning: {warning}', file=sys.stderr)
    try:
        frf, _ = run_identification(scenario, options)
    except ValueError as exc:  # a band without lines
        return refuse('gantry-identify', exc)
    except TrialAborted as exc:
        return refuse('gantry-identify', f'{exc}; lower --rms')
    except KeyboardInterrupt:
        return interrupted('gantry-identify', '; nothing written')
    with private_outputs(args.out):
        args.out.mkdir(parents=True, exist_ok=True)
        write_frf(args.out, frf)
        if not args.no_figure:
            write_bode(args.out, frf)
    print(f'gantry-identify: law {scenario.law}, at rest, learning off')
    for line in summary_lines(frf, coherent_band(frf)):
        print(line)
    for line in model_lines(model_deviations(frf, scenario)) if args.model else []:
        print(line)
    if args.fit:
        try:
            fits = fit_response(frf, scenario.law_gains)
        except ValueError as exc:  # too few coherent lines
            return refuse('gantry-identify', f'--fit: {exc}; raise --rms or --periods')
        for line in fit_lines(fits):
            print(line)
        print('NO-ILC design model: ' + ' '.join(set_arguments(design_limits(fits))))
    return done(f'frequency responses: {args.out}')


if __name__ == '__main__':
    sys.exit(main())
