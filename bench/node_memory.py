"""
Benchmark: the memory of every node process, and the heavy libraries each has loaded.

Runs the five-process graph (``--trials`` short trials, no bags) ``--repeat`` times and
prints, per node process at the end of the last trial, the min and median PSS and RSS (MB)
and which of scipy's linear algebra, signal and statistics modules and llvmlite (numba's
compiler) it has mapped (bench/graph_speed.py measures), with the machine and its load
average at the start of each run. ``--json`` prints the same as one JSON object. Prints
figures; asserts nothing.

    python bench/node_memory.py [--json] [--repeat 3] [--trials 2] [--set NAME:=VALUE]
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import statistics
import sys
from pathlib import Path
from typing import Sequence

sys.path.insert(0, str(Path(__file__).resolve().parent))
import graph_speed  # noqa: E402
import speed  # noqa: E402

VARIANT_VARIABLES = ('GANTRY_JIT', 'PYTHONPATH')
"""The environment that selects a variant (PYTHONPATH: other sources before the install)."""
SHORT_TRIALS = ('samples_per_trial:=300', 'timing.allow_short_trial:=true')
"""The trial length unless ``--set`` gives one: memory needs no long trials."""


def measure(repeat: int, trials: int, overrides: Sequence[str]) -> dict:
    """Run the graph ``repeat`` times; return the machine, loads and each run's processes."""
    loads, runs = [], []
    for _ in range(repeat):
        loads.append(os.getloadavg()[0])
        runs.append(graph_speed.measure('processes', 'lockstep', trials, overrides,
                                        'none')['by_process'])
    return {'machine': speed.machine(), 'load_average_at_start': loads,
            'variant': {n: os.environ[n] for n in VARIANT_VARIABLES if n in os.environ},
            'runs': runs}


def table(result: dict) -> str:
    """Return the per-process table of ``result`` (min and median over its runs)."""
    runs = result['runs']
    variant = ' '.join(f'{n}={v}' for n, v in result['variant'].items()) or 'default'
    lines = [f'{result["machine"]}; load average '
             f'{", ".join(f"{v:.2f}" for v in result["load_average_at_start"])} at the start '
             f'of the {len(runs)} runs; variant {variant}',
             f'  {"process":24s} {"PSS min":>8s} {"median":>8s} {"RSS min":>8s} {"median":>8s}'
             '  libraries']
    totals = {kind: [sum(p[kind] for p in run.values()) for run in runs]
              for kind in ('pss_mb', 'rss_mb')}
    rows = [(name, [run[name]['pss_mb'] for run in runs], [run[name]['rss_mb'] for run in runs],
             ', '.join(runs[0][name]['libraries']) or '-') for name in sorted(runs[0])]
    rows.append(('all', totals['pss_mb'], totals['rss_mb'], ''))
    for name, pss, rss, libraries in rows:
        lines.append(f'  {name:24s} {min(pss):8.0f} {statistics.median(pss):8.0f} '
                     f'{min(rss):8.0f} {statistics.median(rss):8.0f}  {libraries}'.rstrip())
    return '\n'.join(lines) + '\n'


def main(argv: Sequence[str] | None = None) -> int:
    """Measure and print."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true', help='one JSON object')
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--trials', type=int, default=2)
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NAME:=VALUE')
    args = parser.parse_args(argv)
    if args.repeat < 1 or args.trials < 1:
        parser.error(f'--repeat {args.repeat} --trials {args.trials}: each must be at least 1')
    result = measure(args.repeat, args.trials, [*SHORT_TRIALS, *args.overrides])
    result['command'] = shlex.join(['python', 'bench/node_memory.py',
                                    *(sys.argv[1:] if argv is None else argv)])
    print(json.dumps(result, indent=2) if args.json else table(result), end='\n' * args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())
