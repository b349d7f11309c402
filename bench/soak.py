"""
Soak: many back-to-back trials on the multi-process graph.

Checks that every trial has no missed or duplicated sample, a complete summary entry
and a complete bag, and follows each process's resident memory (VmRSS from /proc,
sampled every 0.2 s). Prints the figures. The stated bound: after the first trial no
process grows by more than RSS_GROWTH_BOUND_MB.

    python bench/soak.py [--trials 100] [--set NAME:=VALUE ...]

``soak()`` is also called by the test suite with a shortened run.
"""

import argparse
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

from gantry_experiments.bags.read import bag_info
from ilc_core import results
from ilc_core.scenario_file import default_scenario_path, load_scenario
from gantry_experiments.runner.supervisor import graph_environment, graph_nodes, run_processes

RSS_GROWTH_BOUND_MB = 30.0


def rss_mb(pid: int) -> float | None:
    """Return the resident memory of a live process in MB, or None."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def soak(trials: int, out: Path, overrides=(), domain: int = 77) -> dict:
    """Run the graph for ``trials`` trials into ``out``; return the soak report."""
    args = ['-p', f'trials:={trials}', '-p', f'output_dir:={out}']
    nodes = graph_nodes(default_scenario_path(), list(overrides), 'events', args)
    procs: dict = {}
    samples: dict[str, list[tuple[int, float]]] = {}
    done = threading.Event()

    def watch() -> None:
        while not done.is_set():
            summary = out / results.SUMMARY
            finished = 0
            if summary.exists():
                try:
                    finished = len(json.loads(summary.read_text())['iterations'])
                except ValueError:
                    pass
            for name, proc in list(procs.items()):
                value = rss_mb(proc.pid)
                if value is not None:
                    samples.setdefault(name, []).append((finished, value))
            time.sleep(0.2)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    start = time.monotonic()
    with open(out.parent / f'{out.name}.console.txt', 'w') as console:
        status = run_processes(nodes, graph_environment(domain), out / 'logs', 24 * 3600.0,
                               procs, console)
    elapsed = time.monotonic() - start
    done.set()
    watcher.join()
    summary = results.load_summary(out)
    n = load_scenario(overrides=overrides).timing.samples_per_trial
    bad_entries = [e['iteration'] for e in summary['iterations']
                   if e['missed_samples'] or e['duplicated_samples']]
    incomplete_bags = []
    for trial in range(1, trials + 1):
        bag = out / results.BAGS_DIR / results.bag_name(trial)
        try:
            counts = {t: v['count'] for t, v in bag_info(bag)['topics'].items()}
        except Exception:
            incomplete_bags.append(trial)
            continue
        if counts.get('/gantry/joint_states') != n or counts.get('/gantry/command') != 3 * n:
            incomplete_bags.append(trial)
    growth = {}
    for name, series in samples.items():
        after_first = [mb for finished, mb in series if finished >= 1]
        if after_first:
            growth[name] = (after_first[0], max(after_first), max(after_first) - after_first[0])
    return {
        'status': status, 'trials': trials, 'completed': len(summary['iterations']),
        'elapsed_s': elapsed, 'bad_entries': bad_entries, 'incomplete_bags': incomplete_bags,
        'rss_mb': growth, 'summary_status': summary['status'],
        'aborted_attempts': summary.get('aborted_attempts', []),
    }


def main() -> int:
    """Run the soak and print the report."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--trials', type=int, default=100)
    parser.add_argument('--set', dest='overrides', action='append', default=[])
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        report = soak(args.trials, Path(tmp) / 'soak', args.overrides)
    print(f'soak: {report["completed"]}/{report["trials"]} trials, status '
          f'{report["summary_status"]}, {report["elapsed_s"]:.1f} s')
    print(f'  trials with missed or duplicated samples: {report["bad_entries"] or "none"}')
    print(f'  incomplete bags: {report["incomplete_bags"] or "none"}')
    print(f'  aborted attempts (each run again): {len(report["aborted_attempts"])}')
    for attempt in report['aborted_attempts']:
        print(f'    trial {attempt["trial"]}: {attempt["reason"]}')
    print(f'  resident memory after trial 1 -> peak (growth), bound {RSS_GROWTH_BOUND_MB} MB:')
    for name, (first, peak, growth) in sorted(report['rss_mb'].items()):
        print(f'    {name:20s} {first:6.1f} -> {peak:6.1f} MB ({growth:+5.1f} MB)')
    ok = (report['status'] == 0 and not report['bad_entries'] and not report['incomplete_bags']
          and all(g <= RSS_GROWTH_BOUND_MB for _, _, g in report['rss_mb'].values()))
    print('soak: OK' if ok else 'soak: FAILED')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
