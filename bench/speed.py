"""
Benchmark: every speed figure of one run, as a table or as one JSON object.

- ``offline_pure_rtf`` and ``offline_compiled_rtf``: the default 8-trial experiment (12 s
  simulated) through the offline backend, with ``GANTRY_JIT=0`` and compiled (each in its
  own process; the compiled one after a warm-up run, so compilation is not timed);
- ``graph_processes_rtf`` and ``graph_one_process_rtf``: the same 8 trials on the node
  graph (EventsExecutor, MCAP bags), trials only (start-up excluded);
- ``dds_ops_per_sample``: DDS operations on the lock-step path per sample, counted on the
  running graph by introspection: for every per-sample topic, its writers times (one write
  plus one delivery per matched reader);
- ``rss_mb_total``: the peak resident memory of the five processes, added up;
- ``monte_carlo_1000_s``: wall time of ``gantry-sweep --monte-carlo 1000 --trials 10``;
- ``graph_live_rtf`` and ``live_slowdown``: the five processes with ``--live`` and one
  viewer subscribed to every channel (bench/live_speed.py), run back to back with a plain
  run; the slowdown is 1 - (live / plain), the median over the rounds (target <= 0.10);
  ``graph_live_sample_rtf`` and ``live_sample_slowdown`` the same with
  ``--live-states sample``; ``live_states_received`` the viewer's share of the states;
- ``wall_miss_rate`` and ``wall_latency_p99_ms`` per layout (processes, composed,
  one_process) over ``--wall-trials`` trials on the wall clock, ``cpu_ms_per_sample`` and
  ``rss_mb_total_by_layout`` per layout and clock, and MaxAE at iteration 6 on the wall clock
  over lock-step's (bench/wall_speed.py).

Prints figures; asserts nothing. The figures depend on the machine: say which.

    python bench/speed.py [--json] [--trials 8] [--monte-carlo 1000 | --monte-carlo 0]
                          [--live-pairs 2 | --live-pairs 0] [--wall-trials 20 | 0]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Sequence

sys.path.insert(0, str(Path(__file__).resolve().parent))
import graph_speed  # noqa: E402
import live_speed  # noqa: E402
import wall_speed  # noqa: E402

from gantry_common import interface as api  # noqa: E402
from ilc_core.scenario_file import load_scenario  # noqa: E402

PER_SAMPLE_TOPICS = (api.JOINT_STATES, api.CLOCK, api.COMMAND,
                     *(api.diagnostics_topic(a) for a in api.AXES))
"""Topics that carry one message per sample (diagnostics only with live_diagnostics)."""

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
                result['per_topic'] = counts
                result['ops'] = sum(w * (1 + r) for w, r in counts.values())
            time.sleep(0.5)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def graph_figures(trials: int, overrides: Sequence[str] = ()) -> dict:
    """Run both layouts; return their real-time factors, the op count and the RSS total."""
    simulated = trials * load_scenario(overrides=overrides).timing.duration
    domain = graph_speed.free_domain()
    stop = threading.Event()
    ops: dict = {}
    counter = threading.Thread(target=count_dds_ops, args=(domain, stop, ops), daemon=True)
    counter.start()
    try:
        elapsed, usage = graph_speed.run_multi(trials, 'events', domain, overrides)
    finally:
        stop.set()
        counter.join()
    single, _, _ = graph_speed.run_single(trials, 'events', graph_speed.free_domain(),
                                          overrides)
    return {'graph_processes_rtf': simulated / elapsed,
            'graph_one_process_rtf': simulated / single,
            'dds_ops_per_sample': ops.get('ops'),
            'dds_ops_by_topic': {t: {'writers': w, 'readers': r}
                                 for t, (w, r) in ops.get('per_topic', {}).items()},
            'rss_mb_total': sum(peak for _, peak in usage.values()),
            'rss_mb': {name: peak for name, (_, peak) in sorted(usage.items())}}


def monte_carlo_seconds(plants: int, trials: int) -> float:
    """Return the wall time of a Monte Carlo sweep of ``plants`` plants."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        subprocess.run([str(Path(sys.prefix) / 'bin' / 'gantry-sweep'), '--monte-carlo',
                        str(plants), '--seed', '1', '--trials', str(trials), '--out',
                        str(Path(tmp) / 'mc'), '--quiet'], check=True,
                       stdout=subprocess.DEVNULL)
        return time.perf_counter() - start


def main() -> int:
    """Measure and print."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true', help='one JSON object')
    parser.add_argument('--trials', type=int, default=8)
    parser.add_argument('--repeats', type=int, default=5, help='offline repeats (median)')
    parser.add_argument('--monte-carlo', type=int, default=1000,
                        help='plants of the Monte Carlo figure (0: skip)')
    parser.add_argument('--live-pairs', type=int, default=2,
                        help='plain/--live run pairs of the live-view figure (0: skip)')
    parser.add_argument('--wall-trials', type=int, default=20,
                        help='trials of each wall-clock and lock-step layout run (0: skip)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NAME:=VALUE', help='a scenario override for every run '
                        '(as gantry-experiment --set), e.g. samples_per_trial:=200')
    args = parser.parse_args()
    figures: dict = {'machine': f'{os.cpu_count()} cores, Python {sys.version.split()[0]}',
                     'load_average_at_start': os.getloadavg()[0]}
    figures['offline_pure_rtf'] = offline_rtf(args.trials, False, max(1, args.repeats // 2),
                                              args.overrides)
    figures['offline_compiled_rtf'] = offline_rtf(args.trials, True, args.repeats,
                                                  args.overrides)
    figures.update(graph_figures(args.trials, args.overrides))
    if args.live_pairs:
        figures.update(live_speed.live_figures(args.trials, args.live_pairs))
    if args.wall_trials:
        figures.update(wall_speed.wall_figures(args.wall_trials, overrides=args.overrides))
    if args.monte_carlo:
        seconds = monte_carlo_seconds(args.monte_carlo, 10)
        figures[f'monte_carlo_{args.monte_carlo}_s'] = seconds
    if args.json:
        print(json.dumps(figures, indent=2))
        return 0
    rows = [('offline, GANTRY_JIT=0', f'{figures["offline_pure_rtf"]:.1f}x real time'),
            ('offline, compiled', f'{figures["offline_compiled_rtf"]:.1f}x real time'),
            ('graph, 5 processes', f'{figures["graph_processes_rtf"]:.2f}x real time'),
            ('graph, one process', f'{figures["graph_one_process_rtf"]:.2f}x real time'),
            ('DDS operations per sample', str(figures['dds_ops_per_sample'])),
            ('resident memory, 5 processes', f'{figures["rss_mb_total"]:.0f} MB')]
    if args.live_pairs:
        rows.append(('graph, 5 processes, --live + viewer',
                     f'{figures["graph_live_rtf"]:.2f}x real time, '
                     f'{100 * figures["live_slowdown"]:.1f} % slower than its plain pair '
                     f'(median of {args.live_pairs}; target <= 10 %)'))
        rows.append(('  the same, --live-states sample',
                     f'{figures["graph_live_sample_rtf"]:.2f}x real time, '
                     f'{100 * figures["live_sample_slowdown"]:.1f} % slower'))
    for layout, rate in figures.get('wall_miss_rate', {}).items():
        rows.append((f'wall clock, {layout}',
                     f'{100 * rate:.3f} % missed (worst axis), latency p99 '
                     f'{figures["wall_latency_p99_ms"][layout]:.3f} ms, '
                     f'{figures["cpu_ms_per_sample"][layout + "/wall"]:.3f} ms CPU/sample'))
    if args.monte_carlo:
        rows.append((f'Monte Carlo, {args.monte_carlo} plants x 10 trials',
                     f'{figures[f"monte_carlo_{args.monte_carlo}_s"]:.1f} s'))
    width = max(len(name) for name, _ in rows)
    print(f'{figures["machine"]}; load average {figures["load_average_at_start"]:.2f} at start')
    for name, value in rows:
        print(f'  {name:{width}s}  {value}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
