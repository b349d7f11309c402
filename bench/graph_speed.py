"""
Benchmark: speed of the node graph, as samples per second and real-time factors.

Runs the default 8-trial experiment (12,000 samples at 1 kHz) on the multi-process
graph and on the one-process layout, for each executor, and prints samples/s over the
trials (start-up excluded), the real-time factor, and the CPU time and peak memory of
every process. Prints figures; asserts nothing.

    python bench/graph_speed.py [--trials 8] [--executors events single_threaded]
"""

import argparse
import contextlib
import io
import re
import resource
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Sequence

from gantry_common.domains import claim_domain
from ilc_core.scenario_file import default_scenario_path, load_scenario
from gantry_experiments.runner.supervisor import (graph_environment, graph_nodes, run_graph,
                                                  run_processes)

PROGRESS = re.compile(r'^trial (\d+)/(\d+): .*, elapsed ([0-9.]+) s$', re.MULTILINE)
"""A progress line of the console (ilc_core.results.progress_line)."""
CLOCK_TICKS = 100.0
FIRST_DOMAIN = 60
"""Where the search for a free ROS domain ID starts (each run claims its own)."""


def free_domain() -> int:
    """Claim a free ROS domain ID until this process ends; return it."""
    domain, handle = claim_domain(FIRST_DOMAIN)
    _CLAIMS.append(handle)
    return domain


_CLAIMS: list = []
"""The open claim handles: closing one would release its ID."""


def elapsed_from(text: str) -> float:
    """Return the elapsed seconds of the last progress line (first trial to last)."""
    times = [float(m.group(3)) for m in PROGRESS.finditer(text)]
    if not times:
        raise RuntimeError('no progress lines: the run failed\n' + text[-2000:])
    return times[-1]


def proc_usage(pid: int) -> tuple[float, float] | None:
    """Return (CPU seconds, peak RSS in MB) of a live process from /proc, or None."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        cpu = (int(stat[11]) + int(stat[12])) / CLOCK_TICKS
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmHWM:'):
                return cpu, int(line.split()[1]) / 1024.0
    except (OSError, IndexError, ValueError):
        return None
    return None


def run_sampled(nodes: list, domain: int, out: Path) -> tuple[int, str, dict]:
    """Run node processes, sampling their /proc; return (status, console, {node: (cpu, MB)})."""
    procs: dict = {}
    usage: dict = {}
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            for name, proc in list(procs.items()):
                value = proc_usage(proc.pid)
                if value is not None:
                    usage[name] = value
            time.sleep(0.1)

    watcher = threading.Thread(target=sample, daemon=True)
    watcher.start()
    capture = out.parent / 'stdout.txt'
    with open(capture, 'w') as console:
        status = run_processes(nodes, graph_environment(domain), out / 'logs', 3600.0,
                               procs, console)
    done.set()
    watcher.join()
    return status, capture.read_text(), usage


def run_multi(trials: int, executor: str, domain: int,
              overrides: Sequence[str] = ()) -> tuple[float, dict]:
    """Run the multi-process graph; return (elapsed, {node: (cpu, peak MB)})."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'run'
        manager_args = ['-p', f'trials:={trials}', '-p', f'output_dir:={out}']
        nodes = graph_nodes(default_scenario_path(), list(overrides), executor, manager_args)
        status, console, usage = run_sampled(nodes, domain, out)
        if status != 0:
            raise RuntimeError(f'graph failed with status {status}')
        return elapsed_from(console), usage


def run_single(trials: int, executor: str, domain: int,
               overrides: Sequence[str] = ()) -> tuple[float, float, float]:
    """Run the one-process layout; return (elapsed, CPU seconds, peak RSS MB)."""
    with tempfile.TemporaryDirectory() as tmp:
        before = resource.getrusage(resource.RUSAGE_SELF)
        text = io.StringIO()
        with contextlib.redirect_stdout(text):
            status = run_graph(default_scenario_path(), list(overrides), trials,
                               Path(tmp) / 'run',
                               'one_process', executor, domain)
        after = resource.getrusage(resource.RUSAGE_SELF)
        if status != 0:
            raise RuntimeError(f'one-process graph failed with status {status}')
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        return elapsed_from(text.getvalue()), cpu, after.ru_maxrss / 1024.0


def main() -> int:
    """Run every layout and executor; print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--trials', type=int, default=8)
    parser.add_argument('--executors', nargs='+', default=['events', 'single_threaded'])
    args = parser.parse_args()
    timing = load_scenario().timing
    samples = args.trials * timing.samples_per_trial
    simulated = args.trials * timing.duration
    print(f'node graph, {args.trials} trials = {samples} samples at '
          f'{1.0 / timing.sample_time:.0f} Hz ({simulated:.1f} s simulated), with bags')
    for executor in args.executors:
        elapsed, usage = run_multi(args.trials, executor, free_domain())
        print(f'  processes   {executor:16s} {samples / elapsed:7.0f} samples/s = '
              f'{simulated / elapsed:4.2f}x real time')
        for name, (cpu, peak) in sorted(usage.items()):
            print(f'      {name:20s} CPU {cpu:6.2f} s   peak RSS {peak:6.1f} MB')
        elapsed, cpu, peak = run_single(args.trials, executor, free_domain())
        print(f'  one_process {executor:16s} {samples / elapsed:7.0f} samples/s = '
              f'{simulated / elapsed:4.2f}x real time  (CPU {cpu:.2f} s, '
              f'peak RSS {peak:.1f} MB)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
