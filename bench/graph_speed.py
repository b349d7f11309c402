"""
Benchmark: speed of the node graph, as samples per second and real-time factors.

Every run is one ``gantry-experiment`` (its own process, as a user starts it), watched from
outside: at each progress line the bench reads the CPU time of the node processes from
/proc, and at the last one their memory (PSS and RSS, from /proc/PID/smaps_rollup). So

- the real-time factor is the simulated time of the trials over the elapsed time the last
  progress line gives (from the first trial's start; start-up excluded);
- the CPU per sample is the CPU the node processes spent between the end of the first trial
  and the end of the last, over the samples of the trials in between (start-up, discovery
  and the first trial excluded; the work between trials included);
- the memory is the PSS of the node processes at the end of the last trial (shared pages
  split between the processes that map them), with their RSS beside it (shared pages counted
  in every process).

The node processes are the children of the ``gantry-experiment`` process in the layouts of
several processes, and that process itself in the one-process layout. Prints figures;
asserts nothing.

    python bench/graph_speed.py [--trials 8] [--executors events single_threaded]
                                [--bags mcap | none]
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Sequence

from gantry_common.domains import claim_domain
from ilc_core.results import load_summary
from ilc_core.scenario_file import load_scenario

PROGRESS = re.compile(r'^trial (\d+)/(\d+): .*, elapsed since the first trial ([0-9.]+) s$',
                      re.MULTILINE)
"""A progress line of the console (ilc_core.results.progress_line)."""
CLOCK_TICKS = 100.0
FIRST_DOMAIN = 60
"""Where the search for a free ROS domain ID starts (each run claims its own)."""
MEASURE_EVERY_MISS = 1.0
"""The overrun limit of a wall-clock run: no attempt is aborted for its misses, so a layout
that misses more than the default limit (``timing.max_overrun_fraction``) is measured, not
retried."""
BAG_STORAGES = ('mcap', 'none')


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
        cpu = proc_cpu(pid)
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmHWM:'):
                return cpu, int(line.split()[1]) / 1024.0
    except (OSError, IndexError, ValueError):
        return None
    return None


def proc_cpu(pid: int) -> float:
    """Return the CPU seconds (user and system) a live process has used."""
    stat = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(stat[11]) + int(stat[12])) / CLOCK_TICKS


def proc_memory(pid: int) -> tuple[float, float]:
    """Return (PSS, RSS) of a live process in MB, from /proc/PID/smaps_rollup."""
    fields = {}
    for line in Path(f'/proc/{pid}/smaps_rollup').read_text().splitlines():
        name, _, rest = line.partition(':')
        if name in ('Pss', 'Rss'):
            fields[name] = int(rest.split()[0]) / 1024.0
    return fields['Pss'], fields['Rss']


def children_of(pid: int) -> list[int]:
    """Return the live child processes of ``pid``."""
    found = []
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / 'stat').read_text().rsplit(')', 1)[1].split()
            except OSError:
                continue
            if int(stat[1]) == pid:
                found.append(int(entry.name))
    return found


def node_processes(root: int) -> list[int]:
    """Return the node processes of a ``gantry-experiment`` run (see the module docstring)."""
    return children_of(root) or [root]


def process_label(pid: int) -> str:
    """Return a node process's name: its ``__node:=`` remapping, or its executable's name."""
    args = Path(f'/proc/{pid}/cmdline').read_bytes().decode(errors='replace').split('\0')
    if not args[0]:
        return f'process {pid}'  # no command line (yet): a process still starting, or gone
    for arg in args:
        if arg.startswith('__node:='):
            return arg.split(':=', 1)[1]
    script = next((a for a in args[1:] if a and not a.startswith('-')), args[0])
    return f'{Path(script).parent.name}/{Path(script).name}'


def mapped_libraries(pid: int, markers: Sequence[str]) -> list[str]:
    """Return which of ``markers`` (path fragments) a live process has mapped."""
    maps = Path(f'/proc/{pid}/maps').read_text()
    return [m for m in markers if m in maps]


LIBRARY_MARKERS = ('scipy/linalg', 'scipy/signal', 'scipy/stats', 'llvmlite')
"""What :func:`measure` notes of every node process: the heavy libraries it has loaded."""


def cpu_of(pids: Sequence[int]) -> float:
    """Return the CPU seconds of ``pids`` together (a process gone counts nothing)."""
    total = 0.0
    for pid in pids:
        try:
            total += proc_cpu(pid)
        except (OSError, IndexError, ValueError):
            pass
    return total


def experiment_command(layout: str, clock: str, trials: int, out: Path, domain: int,
                       overrides: Sequence[str], bags: str, executor: str) -> list[str]:
    """Return the ``gantry-experiment`` command of one measured run."""
    command = [str(Path(sys.prefix) / 'bin' / 'gantry-experiment'), '--backend', 'graph',
               '--layout', layout, '--clock', clock, '--executor', executor,
               '--bag-storage', bags, '--trials', str(trials), '--domain-id', str(domain),
               '--out', str(out)]
    extra = list(overrides)
    if clock == 'wall':
        extra.append(f'timing.max_overrun_fraction:={MEASURE_EVERY_MISS}')
    for text in extra:
        command += ['--set', text]
    return command


def measure(layout: str, clock: str, trials: int, overrides: Sequence[str] = (),
            bags: str = 'mcap', executor: str = 'events', domain: int | None = None) -> dict:
    """
    Run one layout on one clock; return its figures (module docstring) and summary.

    Keys: ``rtf``, ``cpu_ms_per_sample`` (None with one trial), ``pss_mb``, ``rss_mb``,
    ``by_process`` (each node process's ``pss_mb``, ``rss_mb`` and the heavy ``libraries``
    it has mapped, :data:`LIBRARY_MARKERS`), ``summary`` (the run's summary.json) and
    ``console``.
    """
    if bags not in BAG_STORAGES:
        raise ValueError(f'bags = {bags!r}: must be one of {", ".join(BAG_STORAGES)}')
    timing = load_scenario(overrides=overrides).timing
    domain = free_domain() if domain is None else domain
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'run'
        command = experiment_command(layout, clock, trials, out, domain, overrides, bags,
                                     executor)
        snapshots: list[float] = []
        memory: list[tuple[float, float]] = []
        by_process: dict[str, dict] = {}
        lines: list[str] = []
        with subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True, bufsize=1) as proc:
            for line in proc.stdout:
                lines.append(line)
                match = PROGRESS.match(line.rstrip('\n'))
                if match is None:
                    continue
                pids = node_processes(proc.pid)
                snapshots.append(cpu_of(pids))
                if int(match.group(1)) == int(match.group(2)):
                    for pid in pids:
                        pss, rss = proc_memory(pid)
                        label = process_label(pid)
                        label += f' ({pid})' if label in by_process else ''
                        by_process[label] = {
                            'pss_mb': pss, 'rss_mb': rss,
                            'libraries': mapped_libraries(pid, LIBRARY_MARKERS)}
                    memory.append((sum(v['pss_mb'] for v in by_process.values()),
                                   sum(v['rss_mb'] for v in by_process.values())))
            status = proc.wait()
        console = ''.join(lines)
        if status != 0:
            raise RuntimeError(f'{layout}, {clock}: status {status}\n{console[-3000:]}')
        if len(snapshots) != trials or not memory:
            raise RuntimeError(f'{layout}, {clock}: {len(snapshots)} progress lines for '
                               f'{trials} trials\n{console[-3000:]}')
        summary = load_summary(out)
    samples_between = (trials - 1) * timing.samples_per_trial
    return {'rtf': trials * timing.duration / elapsed_from(console),
            'cpu_ms_per_sample': (1e3 * (snapshots[-1] - snapshots[0]) / samples_between
                                  if samples_between else None),
            'pss_mb': memory[0][0], 'rss_mb': memory[0][1], 'by_process': by_process,
            'summary': summary,
            'console': console}


def main() -> int:
    """Run both layouts of the lock-step graph for each executor; print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--trials', type=int, default=8)
    parser.add_argument('--executors', nargs='+', default=['events', 'single_threaded'])
    parser.add_argument('--bags', choices=BAG_STORAGES, default='mcap')
    args = parser.parse_args()
    timing = load_scenario().timing
    samples = args.trials * timing.samples_per_trial
    simulated = args.trials * timing.duration
    print(f'node graph, {args.trials} trials = {samples} samples at '
          f'{1.0 / timing.sample_time:.0f} Hz ({simulated:.1f} s simulated), bags {args.bags}')
    for executor in args.executors:
        for layout in ('processes', 'one_process'):
            run = measure(layout, 'lockstep', args.trials, bags=args.bags, executor=executor)
            print(f'  {layout:11s} {executor:16s} {samples * run["rtf"] / simulated:7.0f} '
                  f'samples/s = {run["rtf"]:4.2f}x real time, CPU '
                  f'{run["cpu_ms_per_sample"]:.3f} ms/sample, PSS {run["pss_mb"]:.0f} MB '
                  f'(RSS {run["rss_mb"]:.0f} MB)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
