"""
Benchmark: the graph on the wall clock and in lock-step, per layout, at 1 kHz.

For each layout (processes, composed, one_process) and each clock (lockstep, wall) it runs
the default experiment and prints, from the run's summary and the processes' /proc:

- the real-time factor over the trials (start-up excluded; a wall-clock run is 1.0 by
  construction unless the plant falls behind);
- the CPU time per sample of every process together (ms) and their peak memory (MB);
- on the wall clock (with no overrun limit, so that every trial is measured): the missed
  deadlines per axis as a share of the samples (the worst axis, over all trials), the
  latency p99 (the worst trial's), and MaxAE at iteration 6 against lock-step's.

Prints figures; asserts nothing. The figures depend on the machine and its load: say which.
The environment selects the variants it measures, and the output names them
(:data:`VARIANT_VARIABLES`): ``GANTRY_JIT=0`` (plain-Python cores in every node),
``FASTDDS_BUILTIN_TRANSPORTS=SHM`` (Fast DDS over shared memory only).

    python bench/wall_speed.py [--trials 20] [--layouts processes composed one_process]
                               [--clocks lockstep wall] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import resource
import sys
import tempfile
from pathlib import Path
from typing import Sequence

sys.path.insert(0, str(Path(__file__).resolve().parent))
from graph_speed import elapsed_from, free_domain, run_sampled  # noqa: E402

from gantry_common import interface as api  # noqa: E402
from gantry_experiments.runner.supervisor import graph_nodes, run_graph  # noqa: E402
from ilc_core.scenario_file import default_scenario_path, load_scenario  # noqa: E402

LAYOUTS = ('processes', 'composed', 'one_process')
CLOCKS = ('lockstep', 'wall')
DETAIL_ITERATION = 6
"""The iteration whose MaxAE is compared (the paper's detail iteration)."""
VARIANT_VARIABLES = ('GANTRY_JIT', 'FASTDDS_BUILTIN_TRANSPORTS', 'RMW_FASTRTPS_PUBLICATION_MODE')
"""The environment variables that select a measured variant, named in the output."""
MEASURE_EVERY_MISS = 1.0
"""The overrun limit of a measured run: no attempt is aborted for its misses, so a layout that
misses more than the default limit (``timing.max_overrun_fraction``) is measured, not retried."""


def run_layout(layout: str, clock: str, trials: int, domain: int,
               scenario_overrides: Sequence[str] = ()) -> dict:
    """Run one layout on one clock; return its elapsed trial time, CPU, memory and summary."""
    overrides = [*scenario_overrides, f'timing.mode:={clock}']
    if clock == 'wall':
        overrides.append(f'timing.max_overrun_fraction:={MEASURE_EVERY_MISS}')
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'run'
        if layout == 'one_process':
            before = resource.getrusage(resource.RUSAGE_SELF)
            text = io.StringIO()
            with contextlib.redirect_stdout(text):
                status = run_graph(default_scenario_path(), overrides, trials, out,
                                   'one_process', domain_id=domain, bag_storage='none')
            after = resource.getrusage(resource.RUSAGE_SELF)
            cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
            usage = {'one_process': (cpu, after.ru_maxrss / 1024.0)}
            console = text.getvalue()
        else:
            manager_args = ['-p', f'trials:={trials}', '-p', f'output_dir:={out}',
                            '-p', 'bag_storage:=none']
            nodes = graph_nodes(default_scenario_path(), overrides, 'events', manager_args,
                                composed=layout == 'composed')
            status, console, usage = run_sampled(nodes, domain, out)
        summary = json.loads((out / 'summary.json').read_text())
        if status != 0:
            raise RuntimeError(f'{layout}, {clock}: status {status}: {summary.get("reason")}')
        return {'elapsed': elapsed_from(console), 'usage': usage, 'summary': summary}


def figures_of(run: dict, trials: int, overrides: Sequence[str] = ()) -> dict:
    """Return one run's figures."""
    timing = load_scenario(overrides=overrides).timing
    samples = trials * timing.samples_per_trial
    entries = run['summary']['iterations']
    out = {'rtf': trials * timing.duration / run['elapsed'],
           'cpu_ms_per_sample': 1e3 * sum(cpu for cpu, _ in run['usage'].values()) / samples,
           'rss_mb_total': sum(peak for _, peak in run['usage'].values()),
           'maxae': [e['maxae'] for e in entries]}
    if 'wall_overruns_x1' in entries[0]:
        per_axis = {a: sum(e[f'wall_overruns_{a}'] for e in entries) / samples
                    for a in api.AXES}
        out['wall_miss_rate_by_axis'] = per_axis
        out['wall_miss_rate'] = max(per_axis.values())
        out['wall_latency_p99_ms'] = 1e3 * max(e['wall_latency_p99'] for e in entries)
        out['wall_period_worst_ms'] = 1e3 * max(e['wall_period_worst'] for e in entries)
    return out


def wall_figures(trials: int, layouts=LAYOUTS, clocks=CLOCKS,
                 overrides: Sequence[str] = ()) -> dict:
    """Run every layout on every clock; return the figures of bench/speed.py's wall keys."""
    runs = {}
    for layout in layouts:
        for clock in clocks:
            run = run_layout(layout, clock, trials, free_domain(), overrides)
            runs[(layout, clock)] = figures_of(run, trials, overrides)
    result: dict = {'wall_trials': trials, 'by_layout': {
        f'{layout}/{clock}': figures for (layout, clock), figures in runs.items()}}
    result['cpu_ms_per_sample'] = {k: v['cpu_ms_per_sample']
                                   for k, v in result['by_layout'].items()}
    result['rss_mb_total_by_layout'] = {k: v['rss_mb_total']
                                        for k, v in result['by_layout'].items()}
    result['wall_miss_rate'] = {layout: runs[(layout, 'wall')]['wall_miss_rate']
                                for layout in layouts if (layout, 'wall') in runs}
    result['wall_latency_p99_ms'] = {layout: runs[(layout, 'wall')]['wall_latency_p99_ms']
                                     for layout in layouts if (layout, 'wall') in runs}
    detail = DETAIL_ITERATION - 1
    ratios = {}
    for layout in layouts:
        if (layout, 'wall') in runs and (layout, 'lockstep') in runs and trials > detail:
            ratios[layout] = (runs[(layout, 'wall')]['maxae'][detail]
                              / runs[(layout, 'lockstep')]['maxae'][detail])
    result[f'wall_maxae_it{DETAIL_ITERATION}_over_lockstep'] = ratios
    return result


def main() -> int:
    """Measure and print."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--trials', type=int, default=20)
    parser.add_argument('--layouts', nargs='+', choices=LAYOUTS, default=list(LAYOUTS))
    parser.add_argument('--clocks', nargs='+', choices=CLOCKS, default=list(CLOCKS))
    parser.add_argument('--json', action='store_true', help='one JSON object')
    args = parser.parse_args()
    start_load = os.getloadavg()[0]
    result = wall_figures(args.trials, args.layouts, args.clocks)
    result['machine'] = f'{os.cpu_count()} cores, Python {sys.version.split()[0]}'
    result['load_average_at_start'] = start_load
    result['variant'] = {name: os.environ[name] for name in VARIANT_VARIABLES
                         if name in os.environ}
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f'{result["machine"]}; load average {start_load:.2f} at start; '
          f'{args.trials} trials per run; variant {result["variant"] or "default"}')
    for key, figures in result['by_layout'].items():
        line = (f'  {key:22s} {figures["rtf"]:5.2f}x real time, '
                f'{figures["cpu_ms_per_sample"]:.3f} ms CPU/sample, '
                f'{figures["rss_mb_total"]:.0f} MB')
        if 'wall_miss_rate' in figures:
            line += (f', misses {100 * figures["wall_miss_rate"]:.3f} % (worst axis), '
                     f'latency p99 {figures["wall_latency_p99_ms"]:.3f} ms, '
                     f'worst period {figures["wall_period_worst_ms"]:.2f} ms')
        print(line)
    for layout, ratio in result[f'wall_maxae_it{DETAIL_ITERATION}_over_lockstep'].items():
        print(f'  {layout}: MaxAE at iteration {DETAIL_ITERATION}, wall / lockstep = '
              f'{ratio:.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
