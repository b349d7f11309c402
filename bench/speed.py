"""
Benchmark: every speed figure, each measured ``--repeat`` times, as min and median.

One pass measures, in this order:

- ``offline_pure_rtf`` and ``offline_compiled_rtf``: the experiment of ``--trials`` trials
  through the offline backend, with ``GANTRY_JIT=0`` and compiled (each in its own process;
  the compiled one after a warm-up run, so compilation is not timed; the median of
  ``--offline-repeats`` runs);
- for every layout (processes, composed, one_process) and clock (lockstep, wall), one
  ``gantry-experiment`` run of ``--trials`` trials, all with the same bag storage
  (``--bags``), watched from outside (bench/graph_speed.py): ``LAYOUT/CLOCK/rtf``,
  ``cpu_ms_per_sample`` (between the end of the first trial and the end of the last),
  ``pss_mb`` and ``rss_mb`` (the node processes at the end of the last trial); on the wall
  clock also ``miss_rate`` (the worst axis over all trials), ``latency_p99_ms`` (the worst
  trial's), ``period_worst_ms``, ``collections`` (the most garbage collections the plant's
  process ran inside one trial) and ``LAYOUT/wall_maxae_it6_over_lockstep``;
- ``dds_ops_per_sample``: DDS operations on the lock-step path per sample, counted on the
  running five-process graph by introspection (for every per-sample topic, its writers times
  one write plus one delivery per matched reader);
- ``graph_live_rtf``, ``live_slowdown``, ``graph_live_sample_rtf``, ``live_sample_slowdown``:
  the five processes with ``--live`` and one viewer (bench/live_speed.py), ``--live-pairs``
  rounds;
- ``monte_carlo_N_s``: the wall time of ``gantry-sweep --monte-carlo N --trials 10``.

The passes run back to back; the output gives every figure's min and median over them, the
machine, its load average at the start of each pass, and the command. Prints figures;
asserts nothing. ``--markdown FILE.json`` prints the table of a saved ``--json`` output
(docs/performance.md is made so).

    python bench/speed.py [--json] [--repeat 3] [--trials 8] [--bags mcap | none]
                          [--layouts processes composed one_process] [--clocks lockstep wall]
                          [--monte-carlo 1000 | 0] [--live-pairs 2 | 0] [--set NAME:=VALUE]
    python bench/speed.py --markdown FILE.json
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import shlex
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Sequence

sys.path.insert(0, str(Path(__file__).resolve().parent))
import graph_speed  # noqa: E402

from gantry_common import interface as api  # noqa: E402
from ilc_core.scenario_file import load_scenario  # noqa: E402

LAYOUTS = ('processes', 'composed', 'one_process')
CLOCKS = ('lockstep', 'wall')
DETAIL_ITERATION = 6
"""The iteration whose MaxAE is compared (the paper's detail iteration)."""
PER_SAMPLE_TOPICS = (api.JOINT_STATES, api.CLOCK, api.COMMAND,
                     *(api.diagnostics_topic(a) for a in api.AXES))
"""Topics that carry one message per sample (diagnostics only with live_diagnostics)."""
VARIANT_VARIABLES = ('GANTRY_JIT', 'FASTDDS_BUILTIN_TRANSPORTS', 'RMW_FASTRTPS_PUBLICATION_MODE')
"""The environment variables that select a measured variant, named in the output."""

OFFLINE_PROBE = '''
import sys, time
from ilc_core.offline import run_offline
from ilc_core.scenario_file import load_scenario
scenario = load_scenario(overrides=sys.argv[3:])
trials, repeats = int(sys.argv[1]), int(sys.argv[2])
run_offline(scenario, 1)  # warm-up: loads or compiles the kernels
times = []
for _ in range(repeats):
    start = time.perf_counter()
    run_offline(scenario, trials)
    times.append(time.perf_counter() - start)
print(min(times), sorted(times)[len(times) // 2])
'''


def offline_rtf(trials: int, jit: bool, repeats: int, overrides: Sequence[str] = ()) -> float:
    """Return the median real-time factor of the offline backend in a fresh process."""
    env = dict(os.environ, GANTRY_JIT='1' if jit else '0')
    done = subprocess.run([sys.executable, '-c', OFFLINE_PROBE, str(trials), str(repeats),
                           *overrides], capture_output=True, text=True, env=env, check=True)
    _, median = (float(v) for v in done.stdout.split())
    return trials * load_scenario(overrides=overrides).timing.duration / median


def count_dds_ops(domain: int, stop: threading.Event, result: dict) -> None:
    """Count the per-sample DDS operations of the graph on ``domain`` while it runs."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node('dds_op_counter', context=context)
    try:
        while not stop.is_set():
            counts = {}
            for topic in PER_SAMPLE_TOPICS:
                writers = len(node.get_publishers_info_by_topic(topic))
                readers = len([i for i in node.get_subscriptions_info_by_topic(topic)
                               if i.node_name != 'dds_op_counter'])
                counts[topic] = (writers, readers)
            if counts[api.COMMAND][0] == len(api.AXES) and counts[api.JOINT_STATES][1] >= 3:
                result['ops'] = sum(w * (1 + r) for w, r in counts.values())
            time.sleep(0.5)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def counted_run(trials: int, overrides: Sequence[str], bags: str) -> tuple[dict, int | None]:
    """Run the five processes in lock-step while counting DDS operations; return both."""
    domain = graph_speed.free_domain()
    stop = threading.Event()
    ops: dict = {}
    counter = threading.Thread(target=count_dds_ops, args=(domain, stop, ops), daemon=True)
    counter.start()
    try:
        run = graph_speed.measure('processes', 'lockstep', trials, overrides, bags,
                                  domain=domain)
    finally:
        stop.set()
        counter.join()
    return run, ops.get('ops')


def wall_figures(run: dict) -> dict:
    """Return the wall-clock figures of a run's summary (misses of the worst axis)."""
    entries = run['summary']['iterations']
    samples = len(entries) * run['samples_per_trial']
    rate = max(sum(e[f'wall_overruns_{a}'] for e in entries) / samples for a in api.AXES)
    return {'miss_rate': rate,
            'latency_p99_ms': 1e3 * max(e['wall_latency_p99'] for e in entries),
            'period_worst_ms': 1e3 * max(e['wall_period_worst'] for e in entries),
            'collections': max(e['wall_collections'] for e in entries)}


def graph_pass(args: argparse.Namespace) -> dict:
    """Measure every layout on every clock once; return the flat figures."""
    spt = load_scenario(overrides=args.overrides).timing.samples_per_trial
    out: dict = {}
    maxae: dict = {}
    for layout in args.layouts:
        for clock in args.clocks:
            if (layout, clock) == ('processes', 'lockstep'):
                run, ops = counted_run(args.trials, args.overrides, args.bags)
                out['dds_ops_per_sample'] = ops
            else:
                run = graph_speed.measure(layout, clock, args.trials, args.overrides,
                                          args.bags)
            run['samples_per_trial'] = spt
            key = f'{layout}/{clock}'
            for name in ('rtf', 'cpu_ms_per_sample', 'pss_mb', 'rss_mb'):
                out[f'{key}/{name}'] = run[name]
            if clock == 'wall':
                out.update({f'{key}/{k}': v for k, v in wall_figures(run).items()})
            maxae[(layout, clock)] = [e['maxae'] for e in run['summary']['iterations']]
        both = maxae.get((layout, 'wall')), maxae.get((layout, 'lockstep'))
        if None not in both and len(both[0]) >= DETAIL_ITERATION:
            out[f'{layout}/wall_maxae_it{DETAIL_ITERATION}_over_lockstep'] = (
                both[0][DETAIL_ITERATION - 1] / both[1][DETAIL_ITERATION - 1])
    return out


def monte_carlo_seconds(plants: int, trials: int) -> float:
    """Return the wall time of a Monte Carlo sweep of ``plants`` plants."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        subprocess.run([str(Path(sys.prefix) / 'bin' / 'gantry-sweep'), '--monte-carlo',
                        str(plants), '--seed', '1', '--trials', str(trials), '--out',
                        str(Path(tmp) / 'mc'), '--quiet'], check=True,
                       stdout=subprocess.DEVNULL)
        return time.perf_counter() - start


def one_pass(args: argparse.Namespace) -> dict:
    """Measure every figure once; return them flat (name: number)."""
    figures = {'offline_pure_rtf': offline_rtf(args.trials, False, args.offline_repeats,
                                               args.overrides),
               'offline_compiled_rtf': offline_rtf(args.trials, True, args.offline_repeats,
                                                   args.overrides)}
    figures.update(graph_pass(args))
    if args.live_pairs:
        import live_speed
        live = live_speed.live_figures(args.trials, args.live_pairs)
        figures.update({k: live[k] for k in ('graph_live_rtf', 'live_slowdown',
                                             'graph_live_sample_rtf', 'live_sample_slowdown')})
    if args.monte_carlo:
        figures[f'monte_carlo_{args.monte_carlo}_s'] = monte_carlo_seconds(args.monte_carlo, 10)
    return figures


def machine() -> str:
    """Return the machine in a few words: cores, architecture, CPU model, Python."""
    model = platform.processor()
    with contextlib.suppress(OSError):
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    return (f'{os.cpu_count()} cores, {platform.machine()}, {model or "CPU unknown"}, '
            f'Python {sys.version.split()[0]}')


def measure_all(args: argparse.Namespace, argv: Sequence[str]) -> dict:
    """Run ``args.repeat`` passes; return every figure's runs, min and median."""
    passes, loads = [], []
    for _ in range(args.repeat):
        loads.append(os.getloadavg()[0])
        passes.append(one_pass(args))
    figures = {}
    for name in passes[0]:
        runs = [p.get(name) for p in passes]
        known = [r for r in runs if r is not None]
        figures[name] = {'min': min(known) if known else None,
                         'median': statistics.median(known) if known else None, 'runs': runs}
    return {'machine': machine(), 'command': shlex.join(['python', 'bench/speed.py', *argv]),
            'repeat': args.repeat, 'trials': args.trials, 'bags': args.bags,
            'overrides': args.overrides,
            'variant': {n: os.environ[n] for n in VARIANT_VARIABLES if n in os.environ},
            'load_average_at_start': loads, 'figures': figures}


LAYOUT_NAMES = {'processes': 'five processes', 'composed': 'composed',
                'one_process': 'one process'}
FIGURE_NAMES = {
    'rtf': ('real-time factor', '{:.2f}×'), 'cpu_ms_per_sample': ('CPU per sample', '{:.3f} ms'),
    'pss_mb': ('memory, PSS', '{:.0f} MB'), 'rss_mb': ('memory, RSS', '{:.0f} MB'),
    'miss_rate': ('missed deadlines, worst axis', '{:.2%}'),
    'latency_p99_ms': ('latency p99, worst trial', '{:.3f} ms'),
    'period_worst_ms': ('longest period', '{:.2f} ms'),
    'collections': ('collections inside trials, most of a trial', '{:.0f}')}
FLAT_NAMES = {
    'offline_pure_rtf': ('offline, `GANTRY_JIT=0`: real-time factor', '{:.1f}×'),
    'offline_compiled_rtf': ('offline, compiled: real-time factor', '{:.1f}×'),
    'dds_ops_per_sample': ('DDS operations per sample, five processes, lock-step', '{:.0f}'),
    'graph_live_rtf': ('five processes, `--live` and a viewer: real-time factor', '{:.2f}×'),
    'live_slowdown': ('the same: slowdown against a plain run', '{:.1%}'),
    'graph_live_sample_rtf': ('the same, `--live-states sample`: real-time factor',
                              '{:.2f}×'),
    'live_sample_slowdown': ('the same: slowdown against a plain run', '{:.1%}')}


def describe(name: str) -> tuple[str, str]:
    """Return the words and the number format of a figure's key."""
    if name in FLAT_NAMES:
        return FLAT_NAMES[name]
    if name.startswith('monte_carlo_'):
        return f'Monte Carlo, {name.split("_")[2]} plants × 10 trials: wall time', '{:.1f} s'
    parts = name.split('/')
    if len(parts) == 2 and parts[1].startswith('wall_maxae'):
        return (f'{LAYOUT_NAMES[parts[0]]}: MaxAE at iteration {DETAIL_ITERATION}, '
                'wall / lock-step', '{:.2f}')
    layout, clock, figure = parts
    words, form = FIGURE_NAMES[figure]
    return f'{LAYOUT_NAMES[layout]}, {clock.replace("lockstep", "lock-step")}: {words}', form


def rows(result: dict) -> list[tuple[str, str, str]]:
    """Return (figure, min, median) of every figure, formatted."""
    out = []
    for name, value in result['figures'].items():
        words, form = describe(name)
        cells = [('—' if value[k] is None else form.format(value[k])) for k in ('min', 'median')]
        out.append((words, *cells))
    return out


def loads_text(result: dict) -> str:
    """Return the load averages at the start of the passes, as words."""
    return ', '.join(f'{load:.2f}' for load in result['load_average_at_start'])


def markdown(result: dict) -> str:
    """Return the figures as a Markdown table, with the machine, load and command above."""
    lines = [f'Machine: {result["machine"]}. Load average (1 min) at the start of each of the '
             f'{result["repeat"]} passes: {loads_text(result)}. Bags: {result["bags"]}'
             + (f'; variant {result["variant"]}' if result['variant'] else '') + '.',
             '', f'    {result["command"]}', '',
             f'| Figure | Min of {result["repeat"]} | Median |', '| --- | --- | --- |']
    lines += [f'| {words} | {low} | {mid} |' for words, low, mid in rows(result)]
    return '\n'.join(lines) + '\n'


def main(argv: Sequence[str] | None = None) -> int:
    """Measure and print, or render a saved result."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true', help='one JSON object')
    parser.add_argument('--markdown', type=Path, metavar='FILE.json',
                        help='print the table of a saved --json output, measure nothing')
    parser.add_argument('--repeat', type=int, default=3, help='passes (min and median)')
    parser.add_argument('--trials', type=int, default=8, help='trials of every run')
    parser.add_argument('--offline-repeats', type=int, default=3,
                        help='offline runs per pass (their median)')
    parser.add_argument('--bags', choices=graph_speed.BAG_STORAGES, default='mcap',
                        help='bag storage of every graph run, on both clocks')
    parser.add_argument('--layouts', nargs='+', choices=LAYOUTS, default=list(LAYOUTS))
    parser.add_argument('--clocks', nargs='+', choices=CLOCKS, default=list(CLOCKS))
    parser.add_argument('--monte-carlo', type=int, default=1000,
                        help='plants of the Monte Carlo figure (0: skip)')
    parser.add_argument('--live-pairs', type=int, default=2,
                        help='plain/--live run pairs of the live-view figure (0: skip)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NAME:=VALUE', help='a scenario override for every run '
                        '(as gantry-experiment --set), e.g. samples_per_trial:=200')
    args = parser.parse_args(argv)
    if args.markdown is not None:
        print(markdown(json.loads(args.markdown.read_text())), end='')
        return 0
    if args.repeat < 1 or args.trials < 2:
        parser.error('--repeat must be at least 1 and --trials at least 2 (the CPU per '
                     'sample is measured from the end of the first trial to the last)')
    result = measure_all(args, argv)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f'{result["machine"]}; load average {loads_text(result)} at the start of the '
          f'passes; bags {result["bags"]}; {result["command"]}')
    table = [('figure', f'min of {args.repeat}', 'median'), *rows(result)]
    width = max(len(w) for w, _, _ in table)
    for words, low, mid in table:
        print(f'  {words:{width}s}  {low:>12s}  {mid:>12s}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
