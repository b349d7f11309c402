"""
``gantry-experiment``: run the GIST-ILC experiment and write a results folder.

Example::

    gantry-experiment --backend offline --trials 8 --out results/run1
    gantry-experiment --set controller.q:=1.0 --set plant.k_v:=4000.0 --out results/q1
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Sequence

from gantry_sim.spec import ConfigError
from ilc_manager.config import Scenario, load_scenario
from ilc_manager.memory import InvalidMemory, LearningMemory
from ilc_manager.results import ResultsError, ResultsFolder
from ilc_manager.runner import run_offline
from ilc_manager.trial import TrialRecord

BACKENDS = ('offline',)


def progress_line(entry: dict, trials: int, elapsed: float) -> str:
    """Return the one-line progress report of a finished trial."""
    return (f'trial {entry["iteration"]}/{trials}: RMSE {entry["rmse"]:.3e} m, '
            f'MaxAE {entry["maxae"]:.3e} m, MaxAE e_x {entry["maxae_ex"]:.3e} m, '
            f'MaxAE e_y {entry["maxae_ey"]:.3e} m, '
            f'tv_u (x1, x2, y) ({entry["tv_u_x1"]:.1f}, {entry["tv_u_x2"]:.1f}, '
            f'{entry["tv_u_y"]:.1f}) A  [{elapsed:.2f} s]')


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='gantry-experiment', description=__doc__.split('\n\n')[0].strip('`: \n'))
    parser.add_argument('--backend', choices=BACKENDS, default='offline',
                        help='offline: plant, controllers and manager in one loop')
    parser.add_argument('--trials', type=int, default=8, help='number of trials (default 8)')
    parser.add_argument('--out', type=Path, required=True,
                        help='results folder; must be new or empty')
    parser.add_argument('--config', type=Path, default=None,
                        help='scenario YAML (default: the packaged experiment.yaml)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NAME:=VALUE', help='override one scenario parameter')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    return parser


def run_offline_experiment(scenario: Scenario, trials: int, out: Path,
                           quiet: bool = False) -> ResultsFolder:
    """Run the offline backend and write its results folder."""
    folder = ResultsFolder(out, scenario.to_dict(), 'offline', trials)
    start = time.perf_counter()

    def on_trial(record: TrialRecord, next_memory: LearningMemory) -> None:
        entry = folder.add_trial(record, next_memory,
                                 {'missed_samples': 0, 'duplicated_samples': 0})
        if not quiet:
            print(progress_line(entry, trials, time.perf_counter() - start), flush=True)

    try:
        run_offline(scenario, trials, on_trial)
    except KeyboardInterrupt:
        folder.finish('interrupted', 'interrupted by the user')
        raise
    folder.finish()
    return folder


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status."""
    args = build_parser().parse_args(argv)
    if args.trials < 1:
        print('gantry-experiment: --trials must be at least 1', file=sys.stderr)
        return 2
    try:
        scenario = load_scenario(args.config, args.overrides)
        folder = run_offline_experiment(scenario, args.trials, args.out, args.quiet)
    except (ConfigError, ResultsError, InvalidMemory) as exc:
        print(f'gantry-experiment: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('gantry-experiment: interrupted', file=sys.stderr)
        return 130
    print(f'results: {folder.root / "summary.json"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
