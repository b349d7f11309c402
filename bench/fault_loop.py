"""
Fault loop: run the graph, fault and soak tests N times in a row and tally each test.

A timing-sensitive test can pass one run and fail the next, so one run proves little.
Each run is one pytest process over the files; its JUnit XML gives every test's outcome.
Prints, per test, how many runs it passed and the first line of each failure, and the
wall time of every run. Exits 0 only if every test passed in every run (skips are
listed, not counted as failures, as pytest does). Each run's output and XML stay in a
folder whose path is printed, with the run's temporary folders (the graph's node logs and
consoles), so a failure's traceback, logs (and a hypothesis blob) can be read later.

With ``--load N``, N CPU-bound busy processes run beside the tests for the whole loop
(stopped with it, on every way out), so that a test that depends on timing fails here,
under load, and not in CI.

Ctrl-C, SIGTERM or SIGHUP stop the loop: pytest gets SIGINT (its fixtures stop their
graphs), and every process a run started that is still there after is killed (each carries
``GANTRY_FAULT_LOOP_RUN`` in its environment).

    python bench/fault_loop.py [--runs 5] [--load 2] [-k EXPR] [--marks EXPR] [--files FILE ...]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_FILES = ('tests/test_graph.py', 'tests/test_faults.py', 'tests/test_recovery.py',
                 'tests/test_soak.py', 'tests/test_integrity.py', 'tests/test_stall_window.py',
                 'tests/test_stall_matrix.py')
MARKS = ''
"""Each run's marker expression: none, so that the stall matrix, which ``make test`` leaves
out (marker ``stall_matrix`` in pytest.ini), runs here; ``--marks`` narrows it."""
BUSY = 'while True: pass'
"""What each load process runs: one core's worth of pure CPU."""
MESSAGE_WIDTH = 160
RUN_MARK = 'GANTRY_FAULT_LOOP_RUN'
"""The environment variable that marks every process of a run (its value: the loop's folder)."""
PYTEST_STOP_GRACE = 120.0
"""How long a pytest run has to stop its graphs after SIGINT before it is killed [s]."""


@dataclass
class Run:
    """The result of one pytest process: outcomes by test id, exit code, wall time."""

    index: int
    returncode: int
    seconds: float
    log: Path
    # test id -> 'passed', 'failed' or 'skipped'; failures keep their first message line.
    outcomes: dict[str, str] = field(default_factory=dict)
    messages: dict[str, str] = field(default_factory=dict)
    broken: str = ''


def dotted(path: str) -> str:
    """Return the JUnit classname of a test file, as pytest writes it (a/b/t.py -> a.b.t)."""
    return path.removesuffix('.py').replace('/', '.')


def node_id(classname: str, name: str, files: list[str]) -> str:
    """
    Return the pytest node id of a JUnit testcase.

    pytest writes ``path/to/test_x.py::Class::test[p]`` as classname ``path.to.test_x.Class``
    and name ``test[p]``; the file is found by its dotted form, so dots in parameters or
    class names are not mistaken for path separators.
    """
    for path in sorted(files, key=len, reverse=True):
        head = dotted(path)
        if classname == head or classname.startswith(head + '.'):
            classes = classname[len(head) + 1:].split('.') if classname != head else []
            return '::'.join([path, *classes, name])
    # A collection error has no classname and the module as its name.
    return f'{classname}::{name}' if classname else name


def first_line(element: ET.Element) -> str:
    """Return the first non-empty line of a failure's message (or of its text)."""
    for text in (element.get('message'), element.text):
        for line in (text or '').splitlines():
            if line.strip():
                return line.strip()[:MESSAGE_WIDTH]
    return element.tag


def read_junit(path: Path, files: list[str], run: Run) -> None:
    """Fill ``run`` with the outcome of every testcase in a JUnit XML file."""
    for case in ET.parse(path).getroot().iter('testcase'):
        key = node_id(case.get('classname', ''), case.get('name', ''), files)
        bad = [child for child in case if child.tag in ('failure', 'error')]
        if bad:
            # A test that fails and then errors in teardown is one failure, first reason.
            run.messages.setdefault(key, first_line(bad[0]))
            run.outcomes[key] = 'failed'
        elif case.find('skipped') is not None:
            run.outcomes.setdefault(key, 'skipped')
        else:
            run.outcomes.setdefault(key, 'passed')


def repo_relative(name: str) -> str:
    """
    Return a test file's path relative to the repository root (pytest's rootdir).

    A path that exists from the current folder is taken from there; any other is taken
    as already relative to the repository.
    """
    path = Path(name)
    if not (path.is_absolute() or path.exists()):
        return path.as_posix()
    try:
        return path.resolve().relative_to(REPO).as_posix()
    except ValueError:
        raise SystemExit(f'error: {name} is outside the repository {REPO}') from None


def run_once(index: int, files: list[str], keyword: str | None, folder: Path,
             marks: str = MARKS) -> Run:
    """Run pytest once over ``files``; return its outcomes and wall time."""
    junit = folder / f'run_{index:03d}.xml'
    log = folder / f'run_{index:03d}.log'
    # Each run's temporary folders (node logs, consoles, results) stay in its own folder:
    # pytest would delete them three sessions later, before a failure could be read.
    command = [sys.executable, '-m', 'pytest', *files, '-q', '-p', 'no:cacheprovider',
               '-m', marks, '--junitxml', str(junit),
               '--basetemp', str(folder / f'tmp_{index:03d}')]
    if keyword is not None:
        command += ['-k', keyword]
    start = time.monotonic()
    # The mark is inherited by every process the tests start, so that none outlives the loop.
    env = dict(os.environ, **{RUN_MARK: str(folder)})
    with log.open('w') as out:
        proc = subprocess.Popen(command, cwd=REPO, stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, env=env, start_new_session=True)
        try:
            returncode = proc.wait()
        except BaseException:
            stop_pytest(proc)
            raise
        finally:
            kill_marked(str(folder))
    run = Run(index, returncode, time.monotonic() - start, log)
    try:
        read_junit(junit, files, run)
    except (OSError, ET.ParseError) as exc:
        # pytest died before writing its report (or a usage error): the run counts as failed.
        run.broken = f'no JUnit report ({exc})'
    if not run.outcomes and not run.broken:
        run.broken = 'no tests ran'
    return run


def summarize(run: Run) -> str:
    """Return a one-line account of a run."""
    counts = {state: 0 for state in ('passed', 'failed', 'skipped')}
    for state in run.outcomes.values():
        counts[state] += 1
    text = (f'run {run.index}: {counts["passed"]} passed, {counts["failed"]} failed, '
            f'{counts["skipped"]} skipped in {run.seconds:.1f} s (pytest exit {run.returncode})')
    return f'{text}: {run.broken}' if run.broken else text


def report(runs: list[Run], planned: int) -> bool:
    """Print the table of outcomes per test and the time of each run; return all-passed."""
    # In pytest's order of collection, as first seen.
    ids = list(dict.fromkeys(key for run in runs for key in run.outcomes))
    width = max([len('test id'), *(len(key) for key in ids)])
    print(f'\n{"test id":{width}s}  passed')
    ok = len(runs) == planned and all(r.returncode == 0 and not r.broken for r in runs)
    for key in ids:
        passed = sum(r.outcomes.get(key) == 'passed' for r in runs)
        skipped = sum(r.outcomes.get(key) == 'skipped' for r in runs)
        missing = sum(key not in r.outcomes for r in runs)
        notes = ''.join([f'  ({skipped} skipped)' if skipped else '',
                         f'  (absent from {missing} of {len(runs)} runs)' if missing else ''])
        print(f'{key:{width}s}  {passed}/{planned}{notes}')
        for run in runs:
            if key in run.messages:
                print(f'    run {run.index}: {run.messages[key]}')
        # A test absent from a run (crash, collection error) did not pass it.
        ok = ok and passed + skipped == planned
    print('\nwall time per run: '
          + ', '.join(f'{r.index}: {r.seconds:.1f} s' for r in runs)
          + f' (total {sum(r.seconds for r in runs):.1f} s)')
    for run in runs:
        if run.broken or run.returncode != 0:
            print(f'run {run.index}: {run.broken or f"pytest exit {run.returncode}"}; '
                  f'output in {run.log}')
    return ok


def stop_pytest(proc: subprocess.Popen) -> None:
    """
    Stop a pytest run as Ctrl-C would: SIGINT, so that its fixtures stop the graphs they
    started; SIGKILL only if it has not ended within :data:`PYTEST_STOP_GRACE`.
    """
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(PYTEST_STOP_GRACE)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def marked_processes(mark: str) -> list[int]:
    """Return the PIDs of the processes whose environment carries ``RUN_MARK=mark``."""
    wanted = f'{RUN_MARK}={mark}'.encode()
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            if wanted in (entry / 'environ').read_bytes().split(b'\0'):
                found.append(int(entry.name))
        except OSError:  # gone meanwhile, or not ours to read
            continue
    return found


def kill_marked(mark: str) -> None:
    """SIGKILL every process a run left behind (a node of a graph whose test was killed)."""
    for pid in marked_processes(mark):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


def terminate_as_interrupt(signum: int, frame: object) -> None:
    """Stop on SIGTERM or SIGHUP as on Ctrl-C."""
    raise KeyboardInterrupt


@contextlib.contextmanager
def cpu_load(count: int):
    """Run ``count`` busy processes for the duration of the block; stop them all after."""
    procs = [subprocess.Popen([sys.executable, '-c', BUSY], stdin=subprocess.DEVNULL,
                              start_new_session=True) for _ in range(count)]
    try:
        yield procs
    finally:
        for proc in procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def main() -> int:
    """Run the test files ``--runs`` times; print the tally; return 0 if all passed."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--runs', type=int, default=5, help='runs in a row (default 5)')
    parser.add_argument('--load', type=int, default=0,
                        help='CPU-bound busy processes beside the tests (default 0)')
    parser.add_argument('-k', dest='keyword', default=None,
                        help="passed to pytest's -k to select tests")
    parser.add_argument('--marks', default=MARKS,
                        help="passed to pytest's -m (default: every test, the stall matrix too; "
                        "'not stall_matrix' leaves it out)")
    parser.add_argument('--files', nargs='+', default=None,
                        help='test files, relative to the repository root (default: '
                        + ', '.join(DEFAULT_FILES) + ', those that exist)')
    args = parser.parse_args()
    if args.runs < 1:
        parser.error('--runs must be at least 1')
    if args.load < 0:
        parser.error('--load must be at least 0')
    if args.files is None:
        files = [name for name in DEFAULT_FILES if (REPO / name).is_file()]
    else:
        files = [repo_relative(name) for name in args.files]
        missing = [name for name in files if not (REPO / name).is_file()]
        if missing:
            parser.error('no such test file: ' + ', '.join(missing))
    if not files:
        parser.error('none of the default test files exists')
    folder = Path(tempfile.mkdtemp(prefix='fault_loop-'))
    print(f'{args.runs} runs of: {" ".join(files)}'
          + (f' -k {args.keyword!r}' if args.keyword else '')
          + (f' -m {args.marks!r}' if args.marks else '')
          + (f', with {args.load} busy processes beside them' if args.load else '')
          + f' (load average at the start: {os.getloadavg()[0]:.2f})\noutput in {folder}')
    runs: list[Run] = []
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, terminate_as_interrupt)
    try:
        with cpu_load(args.load):
            for index in range(1, args.runs + 1):
                runs.append(run_once(index, files, args.keyword, folder, args.marks))
                print(summarize(runs[-1]) + f' (load average {os.getloadavg()[0]:.2f})',
                      flush=True)
    except KeyboardInterrupt:
        print(f'\ninterrupted after {len(runs)} of {args.runs} runs')
    return 0 if report(runs, args.runs) else 1


if __name__ == '__main__':
    sys.exit(main())
