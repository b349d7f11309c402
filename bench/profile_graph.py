"""
Benchmark: where the CPU of the running graph goes, per process and per kind of work.

Starts ``gantry-experiment`` (default scenario, no bags), waits for its first progress line
(start-up, imports and the first trial's warm-up are over), samples every node process with
py-spy (``py-spy record``, which attaches to a running process) for ``--seconds``, stops the
run and prints, per process, the share of its samples in each kind of work, sorted; each
sample goes to the innermost frame that names one (py-spy leaves idle waiting out).

Prints figures; asserts nothing. py-spy is on PyPI, not in the lock (``pip install py-spy``).

    python bench/profile_graph.py [--layout processes|composed|one_process]
                                  [--clock lockstep|wall] [--seconds 8] [--py-spy PATH]
"""

from __future__ import annotations

import argparse
import collections
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

KINDS = (
    ('compiled kernels (plant RK4, law step)', ('/kernels.py',)),
    ('CDR encode and decode', ('gantry_common/cdr.py', 'sample_messages.py')),
    ('rclpy publish (into Fast DDS)', ('rclpy/publisher.py',)),
    ('executor: take, deserialize, dispatch (C++ under the spin call)',
     ('rclpy/executors.py', 'rclpy/experimental', 'rclpy/task.py', 'rclpy/timer.py',
      'spin_until_future_complete', 'spin_once', 'spin_until (', 'node_main.py')),
    ('plant session, gate, ledger, records', ('gantry_sim/session.py', 'lockstep.py',
                                              'wall_clock.py', 'wall_session.py',
                                              'integrity.py', 'records.py', 'plant.py')),
    ('controller runtime and law', ('gist_controller/runtime.py', 'gist_controller/laws')),
    ('node callbacks (their own lines, and the C they call)', ('_node.py',)),
    ('manager loop and checks', ('ilc_manager/',)),
    ('scoring, learning, results', ('ilc_core/',)),
    ('imports and start-up', ('importlib', '<frozen')),
)
"""Kinds of work, each with the file names of its frames, innermost kinds first."""


def kind_of(stack: str) -> str:
    """Return the kind of the innermost frame of a py-spy raw stack that names one."""
    for frame in reversed(stack.split(';')):
        for kind, names in KINDS:
            if any(name in frame for name in names):
                return kind
    return 'other (Python, numpy, rclpy internals)'


def breakdown(raw: Path) -> tuple[int, collections.Counter]:
    """Return (samples, samples per kind) of a py-spy raw (collapsed stacks) file."""
    counts: collections.Counter = collections.Counter()
    total = 0
    for line in raw.read_text().splitlines():
        stack, _, n = line.rpartition(' ')
        if stack:
            counts[kind_of(stack)] += int(n)
            total += int(n)
    return total, counts


def node_processes(run_mark: str) -> dict[int, str]:
    """Return {pid: node name} of the Python processes started for this run."""
    found = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            args = (entry / 'cmdline').read_bytes().split(b'\0')
            env = (entry / 'environ').read_bytes()
        except OSError:
            continue
        if run_mark.encode() not in env or not args or b'python' not in args[0]:
            continue
        text = [a.decode(errors='replace') for a in args if a]
        name = next((a.split(':=', 1)[1] for a in text if a.startswith('__node:=')), None)
        script = Path(text[1]).name if len(text) > 1 else 'python'
        found[int(entry.name)] = name or script
    return found


def main() -> int:
    """Run, sample, print."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--layout', default='processes',
                        choices=('processes', 'composed', 'one_process'))
    parser.add_argument('--clock', default='lockstep', choices=('lockstep', 'wall'))
    parser.add_argument('--seconds', type=int, default=8)
    parser.add_argument('--py-spy', default=shutil.which('py-spy') or 'py-spy')
    args = parser.parse_args()
    mark = f'GANTRY_PROFILE_{os.getpid()}'
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'run'
        command = [str(Path(sys.prefix) / 'bin' / 'gantry-experiment'), '--layout',
                   args.layout, '--clock', args.clock, '--trials', '30', '--bag-storage',
                   'none', '--out', str(out)]
        run = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                               text=True, env=dict(os.environ, **{mark: '1'}))
        try:
            for line in run.stdout:  # the first trial's line: past start-up
                if line.startswith('trial 1/'):
                    break
            processes = node_processes(mark)
            samplers = {}
            for pid, name in processes.items():
                raw = Path(tmp) / f'{pid}.txt'
                samplers[pid] = (name, raw, subprocess.Popen(
                    [args.py_spy, 'record', '-p', str(pid), '-d', str(args.seconds), '-r',
                     '200', '-f', 'raw', '-o', str(raw), '--nonblocking'],
                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
            for _, _, sampler in samplers.values():
                sampler.wait(timeout=args.seconds + 60)
        finally:
            run.send_signal(signal.SIGINT)
            try:
                run.wait(timeout=30)
            except subprocess.TimeoutExpired:
                run.kill()
        print(f'{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; '
              f'{args.layout} layout, {args.clock} clock, {args.seconds:g} s of samples at '
              '200 Hz per process after trial 1')
        for pid, (name, raw, _) in sorted(samplers.items(), key=lambda item: item[1][0]):
            if not raw.exists():
                print(f'  {name} (pid {pid}): no samples')
                continue
            total, counts = breakdown(raw)
            busy = total / (200 * args.seconds)
            print(f'  {name}: {total} samples, busy {100 * busy:.0f} % of the time')
            for kind, n in counts.most_common():
                print(f'    {100 * n / total:5.1f} %  {kind}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
