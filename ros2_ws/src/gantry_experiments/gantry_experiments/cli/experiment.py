"""
``gantry-experiment``: run the GIST-ILC experiment and write a results folder.

Example::

    gantry-experiment --trials 8 --out results/run1          # the ROS 2 graph
    gantry-experiment --backend offline --trials 8 --out results/run1
    gantry-experiment --set controller.q:=1.0 --set plant.k_v:=4000.0 --out results/q1
    gantry-experiment --live --out results/run2          # and watch it in Foxglove
    gantry-experiment --list-params --law pid            # what --set can change
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from gantry_common.files import private_outputs
from gantry_common.interface import EXECUTORS
from gantry_common.spec import ConfigError
from gantry_common.timing import CLOCK_MODES, WALL
from gantry_experiments import params
from gantry_experiments.cli import (description_of, done, interrupted, new_parser, print_listing,
                                    refuse)
from gantry_experiments.runner.signals import Terminated, terminate_as_interrupt
from gist_controller.laws import LAW_PARAMETER
from ilc_core.parameters import check_read
from ilc_core.scenario_file import (config_layers, load_scenario, scenario_sources,
                                    user_settings)
from ilc_manager.bag_writer import BAG_STORAGES
from gantry_experiments.runner.supervisor import (DEFAULT_EXECUTOR, LAYOUTS, LOG_DIR, MAX_RESPAWNS,
                                                  GraphError, LiveOptions, RunReport,
                                                  failure_reason, run_graph)
from ilc_core.experiment import TrialFailed
from ilc_core.memory import InvalidMemory
from ilc_core.offline import run_offline_experiment
from ilc_core.convergence import checks, warning_line, write_checks
from ilc_core.scenario import command_limit_note
from ilc_core.results import SUMMARY, ResultsError, check_output_folder, write_sources

BACKENDS = ('graph', 'offline')
USAGE = ('%(prog)s --out DIR [--backend {graph,offline}] [--trials N] [options]\n'
         '       %(prog)s --list-params [--law NAME] [--format {text,markdown}]')
"""The two forms: a run needs --out; --list-params does not (argparse cannot say so)."""


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = new_parser('gantry-experiment', description_of(__doc__), usage=USAGE)
    parser.add_argument('--backend', choices=BACKENDS, default='graph',
                        help='graph (default): the five ROS 2 nodes; offline: the same cores '
                        'in one loop, no ROS')
    parser.add_argument('--layout', choices=LAYOUTS, default='processes',
                        help='graph only: one process per node (default), the three '
                        'controllers in one process (composed), or all in one')
    parser.add_argument('--executor', choices=EXECUTORS, default=DEFAULT_EXECUTOR,
                        help=f'graph only: rclpy executor of every node '
                        f'(default {DEFAULT_EXECUTOR})')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='graph only: ROS_DOMAIN_ID of the run (default: the first one free '
                        'from the PID on, held while the run lasts)')
    parser.add_argument('--bag-storage', choices=BAG_STORAGES, default='mcap',
                        help='graph only: rosbag2 storage of the per-trial bags')
    parser.add_argument('--trials', type=int, default=8, help='number of trials (default 8)')
    parser.add_argument('--out', type=Path, default=None,
                        help='results folder; must be new or empty (required unless '
                        '--list-params)')
    parser.add_argument('--config', type=Path, action='append', default=[],
                        metavar='FILE', help='a scenario parameter file layered on the '
                        'packaged experiment.yaml; repeat it for several, a later one wins, '
                        '--set wins over all (a tuned gain file holds only its law)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NAME:=VALUE', help='override one scenario parameter')
    parser.add_argument('--resume', action='store_true',
                        help='complete an unfinished run in --out (same configuration) from '
                        'its persisted memory; a report rendered before (gantry-report) is '
                        'rendered again')
    parser.add_argument('--live-diagnostics', action='store_true',
                        help='graph only: controllers also publish the law internals of every '
                        'sample on /gantry/<axis>/diagnostics (for live plots)')
    parser.add_argument('--live', action='store_true',
                        help='graph only: also start the live view, a Foxglove WebSocket '
                        'server (ws://HOST:PORT) outside the lock-step')
    parser.add_argument('--live-port', type=int, default=LiveOptions.port,
                        help=f'port of the live view (default {LiveOptions.port}; 0: any)')
    parser.add_argument('--live-host', default=LiveOptions.host,
                        help=f'address the live view listens on (default {LiveOptions.host}: '
                        'this machine only; 0.0.0.0 lets anyone on the network read every '
                        'topic, without authentication)')
    parser.add_argument('--live-states', choices=('trial', 'sample'),
                        default=LiveOptions.states,
                        help="trial (default): the live view takes no per-sample message and "
                        "serves each trial's states at its end, rebuilt from the plant's "
                        'record; sample: it forwards every state as published (costs the '
                        'loop more)')
    parser.add_argument('--respawn', action='store_true',
                        help='graph only: restart a plant or controller process that dies, '
                        'or that stops answering (killed first); the aborted trial is run '
                        'again')
    parser.add_argument('--max-respawns', type=int, default=MAX_RESPAWNS,
                        help=f'with --respawn: restarts per node at most (default {MAX_RESPAWNS})')
    parser.add_argument('--clock', choices=CLOCK_MODES, default=None,
                        help='lockstep: the plant waits for every command (exact, '
                        "repeatable); wall: it steps every Ts on the monotonic clock "
                        "(graph only). Default: the scenario's timing.mode (lockstep)")
    parser.add_argument('--realtime', action='store_true',
                        help='wall clock: the loop threads ask for SCHED_FIFO, the CPUs of '
                        'timing.realtime_cpus and 1 us timer slack (a refusal is warned of '
                        f'and the run goes on); sets {REALTIME_PARAMETER}:=true. Lock-step '
                        'ignores it')
    parser.add_argument('--use-sim-time', action='store_true',
                        help="graph only: every node runs with use_sim_time:=true, its ROS "
                        "clock following the plant's /clock (the numbers do not change)")
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    parser.add_argument('--list-params', action='store_true',
                        help='list every scenario parameter (name, default, unit, range, '
                        'the laws that read it) and exit; the same as gantry-params')
    params.add_arguments(parser, '--list-params')
    return parser


CLOCK_PARAMETER = 'timing.mode'
"""The scenario parameter that ``--clock`` sets."""
REALTIME_PARAMETER = 'timing.realtime'
"""The scenario parameter that ``--realtime`` sets."""
SIM_TIME_OVERRIDE = 'use_sim_time:=true'
"""What ``--use-sim-time`` adds to every node's parameters (rclpy's own, not the scenario's)."""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.list_params:
        return print_listing(args, 'gantry-experiment')
    if args.out is None:
        parser.error('the following arguments are required: --out')
    if args.law is not None or args.list_format != 'text':
        return refuse('gantry-experiment', '--law and --format go with --list-params; the '
                      'law that runs is --set controller.law:=NAME')
    if args.trials < 1:
        return refuse('gantry-experiment', '--trials must be at least 1')
    if args.domain_id is not None and not 0 <= args.domain_id <= 101:
        return refuse('gantry-experiment', '--domain-id must be in 0..101')
    if not 0 <= args.live_port <= 65535:
        return refuse('gantry-experiment', '--live-port must be in 0..65535')
    if args.max_respawns < 0:
        return refuse('gantry-experiment', '--max-respawns must be at least 0')
    if args.live and args.backend != 'graph':
        return refuse('gantry-experiment', '--live needs the graph backend')
    # A folder of another run (or anyone's) keeps its modes: only a new one or a resumed one.
    with terminate_as_interrupt(), private_outputs(args.out, markers=(SUMMARY,)):
        return run(args)


def run(args: argparse.Namespace) -> int:
    """Run the experiment that ``args`` asks for; return the exit status."""
    if args.clock is not None:
        args.overrides = [*args.overrides, f'{CLOCK_PARAMETER}:={args.clock}']
    if args.realtime:
        args.overrides = [*args.overrides, f'{REALTIME_PARAMETER}:=true']
    try:
        check_output_folder(args.out, args.resume)  # before anything starts or is created
        scenario = load_scenario(args.config, args.overrides)
        # One law runs: a gain block the user set for another law would change nothing.
        check_read(user_settings(args.config, args.overrides), scenario.law,
                   f'{LAW_PARAMETER} is {scenario.law}', f'--set {LAW_PARAMETER}:={{law}}')
        note = command_limit_note(scenario)
        if note is not None:
            print(f'gantry-experiment: warning: {note}', file=sys.stderr)
        conditions = checks(scenario)  # PD-ILC and NO-ILC: before anything runs
        for failed in (c for c in conditions if not c.converges):
            print(f'gantry-experiment: warning: {warning_line(failed)}', file=sys.stderr)
        if scenario.clock.wall and args.backend == 'offline':
            raise ConfigError(f'{CLOCK_PARAMETER} = {WALL!r}: the wall clock paces the '
                              'graph; the offline backend runs lock-step only (use '
                              '--backend graph, or --clock lockstep)')
        if args.use_sim_time and args.backend == 'offline':
            raise ConfigError('--use-sim-time: the offline backend has no nodes and no '
                              '/clock (use --backend graph)')
        if not args.quiet:
            print(f'gantry-experiment: {args.backend} backend'
                  + (f', {args.layout} layout' if args.backend == 'graph' else '')
                  + f', {scenario.clock.mode} clock', flush=True)
        if args.backend == 'offline':
            run_offline_experiment(scenario, args.trials, args.out, args.quiet, args.resume)
        else:
            report = RunReport()
            sim_time = [SIM_TIME_OVERRIDE] if args.use_sim_time else []
            status = run_graph(config_layers(args.config), [*args.overrides, *sim_time],
                               args.trials, args.out, args.layout, args.executor,
                               args.domain_id, args.bag_storage, resume=args.resume,
                               respawn=args.respawn, report=report,
                               live_diagnostics=args.live_diagnostics,
                               live=LiveOptions(args.live_port, args.live_host,
                                                args.live_states,
                                                scenario.plant.cross_arm_length)
                               if args.live else None,
                               max_respawns=args.max_respawns)
            if status != 0:
                print(f'gantry-experiment: the graph failed (status {status}): '
                      f'{failure_reason(status, report, args.out)}; node logs: '
                      f'{args.out / LOG_DIR}', file=sys.stderr)
                return status
        write_sources(args.out, scenario_sources(args.config, args.overrides))
        if conditions:
            write_checks(args.out, conditions)
    except (ConfigError, ResultsError, InvalidMemory, GraphError, TrialFailed) as exc:
        return refuse('gantry-experiment', exc)
    except Terminated as exc:
        print(f'gantry-experiment: stopped by {exc}', file=sys.stderr)
        return 128 + exc.signum
    except KeyboardInterrupt:
        return interrupted('gantry-experiment')
    if args.resume:
        return rerender_report(args.out)
    return done(f'results: {args.out / SUMMARY}')


def rerender_report(out: Path) -> int:
    """After --resume: render again the report and figures of fewer trials, if there are."""
    from gantry_experiments.report import REPORT, ReportError, write_report
    if not (out / REPORT).is_file():
        return done(f'results: {out / SUMMARY}')
    from_bags = 'rosbags (indices from' in (out / REPORT).read_text()  # its Source line
    try:
        path = write_report(out, from_bags)  # a few seconds: cheaper than a stale report
    except ReportError as exc:
        return refuse('gantry-experiment', f'the run is complete, but its report is stale '
                      f'and could not be rendered again: {exc}')
    return done(f'results: {out / SUMMARY}; report rendered again: {path}')


if __name__ == '__main__':
    sys.exit(main())
