"""
Run many independent offline runs as Dask tasks: cluster, client, batching and progress.

Used by ``gantry-sweep`` and ``gantry-compare``. :func:`connect` opens a
:class:`Runner`: by default on a ``distributed.LocalCluster`` of ``--jobs`` worker processes
(one thread each, scheduler and workers on 127.0.0.1 only, no dashboard, no logs), or,
with ``--scheduler tcp://HOST:8786``, a client of an existing cluster (which is left
running; its workers must have these packages installed). ``--jobs 0`` runs everything in
this process, without Dask. :meth:`Runner.map` groups the jobs into batches (one task
each; by default at least TASKS_PER_WORKER tasks per worker and at most MAX_BATCH runs per
task, so a Monte Carlo of 1000 plants is 63 tasks, not 1000) and returns the results in the
order of the jobs: neither the number of workers nor the batching changes a number. The
LocalCluster is closed on every exit, Ctrl-C included (busy workers are stopped at once).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import dataclasses
import logging
import math
import os
import signal
import sys
import threading
from typing import Any, Callable, Iterator, Sequence, TextIO

TASKS_PER_WORKER = 8
"""Default batching: at least about this many tasks per worker, to balance the load."""
MAX_BATCH = 16
"""Default batching: at most this many runs per task, so the last task ends soon after the
others and the progress bar moves; a task of 16 runs costs far more than its ~ms of
scheduling."""


def default_jobs() -> int:
    """Return the number of cores this process may run on."""
    if hasattr(os, 'sched_getaffinity'):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


@dataclasses.dataclass(frozen=True)
class Plan:
    """Where and how to run: the command-line options of the parallel tools."""

    jobs: int = dataclasses.field(default_factory=default_jobs)
    """Workers (processes) of the LocalCluster; 0 = serially in this process, no Dask."""
    scheduler: str | None = None
    """Address of an existing scheduler; ``jobs`` is then ignored."""
    batch_size: int | None = None
    """Runs per task; None = :func:`batch_size_for`'s default."""
    quiet: bool = False
    """No progress bar."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--jobs``, ``--scheduler``, ``--batch-size`` and ``--quiet`` to ``parser``."""
    parser.add_argument('--jobs', type=int, default=default_jobs(),
                        help='worker processes of the local Dask cluster (default: one per '
                        f'core, {default_jobs()}); 0 = run serially in this process')
    parser.add_argument('--scheduler', default=None, metavar='tcp://HOST:8786',
                        help='run on this existing Dask scheduler instead (--jobs ignored)')
    parser.add_argument('--batch-size', type=int, default=None, metavar='B',
                        help=f'runs per Dask task (default: {TASKS_PER_WORKER} tasks per '
                        f'worker or more, at most {MAX_BATCH} runs each)')
    parser.add_argument('--quiet', action='store_true', help='no progress bar or lines')


def plan_from(args: argparse.Namespace) -> Plan:
    """Return the plan of parsed arguments (see :func:`add_arguments`)."""
    return Plan(args.jobs, args.scheduler, args.batch_size, args.quiet)


def plan_error(plan: Plan) -> str | None:
    """Return what is wrong with ``plan``, or None."""
    if plan.jobs < 0:
        return 'need --jobs >= 0'
    if plan.batch_size is not None and plan.batch_size < 1:
        return 'need --batch-size >= 1'
    return None


def batches(count: int, size: int) -> list[range]:
    """Return consecutive index ranges of at most ``size`` covering ``range(count)``."""
    return [range(start, min(start + size, count)) for start in range(0, count, size)]


def batch_size_for(count: int, workers: int, size: int | None = None) -> int:
    """Return ``size``, or about TASKS_PER_WORKER tasks per worker of at most MAX_BATCH."""
    if size is not None:
        return size
    return min(MAX_BATCH, max(1, math.ceil(count / (TASKS_PER_WORKER * max(1, workers)))))


def run_batch(fn: Callable[..., Any], jobs: Sequence[tuple[Any, ...]]) -> list[Any]:
    """Return ``[fn(*job) for job in jobs]``: the body of one Dask task."""
    return [fn(*job) for job in jobs]


BAR_FORMAT = '{desc} |{bar:30}| {n_fmt}/{total_fmt} tasks{postfix}, elapsed {elapsed_s:.1f} s'
"""The progress bar: the tasks, the runs (tqdm's postfix) and the labelled elapsed time."""


class _Lines:
    """A log file's view of a tqdm bar: each redraw is a line, a repeated one is dropped."""

    def __init__(self, stream: TextIO) -> None:
        """Write the lines to ``stream``."""
        self.stream, self.last = stream, ''

    def write(self, text: str) -> None:
        """Write each non-empty redraw of ``text`` (tqdm starts each with a carriage return)."""
        for line in text.replace('\n', '\r').split('\r'):
            if line.strip() and line != self.last:
                self.stream.write(line.rstrip() + '\n')
                self.last = line

    def flush(self) -> None:
        """Flush the stream."""
        self.stream.flush()


class Progress:
    """
    A tqdm bar over the tasks on ``stream`` (stderr), with the runs done and the elapsed time.

    On a terminal it is redrawn at most ~10 times a second; a log file gets a line at the
    start and one per tenth of the tasks, not one per task.
    """

    def __init__(self, tasks: int, runs: int, label: str, enabled: bool = True,
                 stream: TextIO | None = None) -> None:
        """Start the clock; draw nothing when ``enabled`` is false."""
        from tqdm import tqdm
        stream = stream if stream is not None else sys.stderr
        self.tty, self.runs, self.decile = stream.isatty(), runs, 0
        self.bar = tqdm(total=tasks, desc=label, disable=not enabled, leave=True,
                        file=stream if self.tty else _Lines(stream), bar_format=BAR_FORMAT,
                        ascii=not self.tty, mininterval=0.1 if self.tty else math.inf)

    def update(self, tasks_done: int, runs_done: int) -> None:
        """Show ``tasks_done`` of the tasks (``runs_done`` runs) as finished."""
        if self.bar.disable:
            return
        self.bar.set_postfix_str(f'{runs_done}/{self.runs} runs', refresh=False)
        self.bar.update(tasks_done - self.bar.n)
        decile = 10 * tasks_done // max(1, self.bar.total)
        if not self.tty and decile > self.decile:
            self.bar.refresh()
            self.decile = decile

    def close(self) -> None:
        """End the bar (also one left unfinished by an error or Ctrl-C) on its own line."""
        self.bar.close()


@dataclasses.dataclass
class Runner:
    """Runs batched jobs on a Dask client, or serially in this process (``client=None``)."""

    client: Any = None
    """A ``distributed.Client``, or None."""
    batch_size: int | None = None
    quiet: bool = True
    description: str = 'serial, in this process'
    """What runs the tasks, for the reports."""

    def workers(self) -> int:
        """Return the number of worker threads (1 when serial)."""
        if self.client is None:
            return 1
        return max(1, sum(self.client.nthreads().values()))

    def map(self, fn: Callable[..., Any], jobs: Sequence[tuple[Any, ...]],
            label: str = 'runs') -> list[Any]:
        """
        Return ``[fn(*job) for job in jobs]``, computed in batches (one Dask task each).

        ``fn`` must be a module-level function (workers import it by name). The first
        exception of a task is raised here, after the remaining tasks are cancelled.
        """
        size = batch_size_for(len(jobs), self.workers(), self.batch_size)
        groups = batches(len(jobs), size)
        bar = Progress(len(groups), len(jobs), label, not self.quiet)
        results: list[Any] = [None] * len(jobs)
        if self.client is None:
            try:
                done = 0
                for n, group in enumerate(groups, 1):
                    for i, value in zip(group, run_batch(fn, [jobs[i] for i in group])):
                        results[i] = value
                    done += len(group)
                    bar.update(n, done)
            finally:
                bar.close()
            return results
        from distributed import as_completed
        futures = {self.client.submit(run_batch, fn, [jobs[i] for i in group], pure=False):
                   group for group in groups}
        try:
            done = 0
            for n, future in enumerate(as_completed(futures), 1):
                group = futures[future]
                for i, value in zip(group, future.result()):
                    results[i] = value
                done += len(group)
                bar.update(n, done)
        finally:
            bar.close()
            # After an error or Ctrl-C nothing should keep computing (on a shared cluster).
            self.client.cancel([f for f in futures if not f.done()])
        return results


def dask_setup(worker: Any) -> None:
    """
    Ignore Ctrl-C in a LocalCluster worker (run there as its preload).

    The terminal sends SIGINT to the whole process group; the client process then closes
    the cluster, which stops the workers. A worker that took it would print a traceback and
    its nanny would restart it meanwhile. (A Ctrl-C in the second or so in which a worker
    is still importing, before its preload, still shows that worker's traceback.)
    """
    with contextlib.suppress(ValueError):  # only the main thread may set handlers
        signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[None]:
    """
    Let the cluster start whole; raise a Ctrl-C pressed meanwhile as KeyboardInterrupt after.

    A KeyboardInterrupt raised inside ``LocalCluster()`` leaves it half built (and its
    internals fail with other errors); recorded here instead, it is raised once the
    cluster exists and can be closed, or, if the start failed meanwhile, instead of
    that failure. (The signal is not blocked or ignored instead: numpy's BLAS threads
    would take and drop it.)
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pressed: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda number, frame: pressed.append(number))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler if previous is None
                      else previous)
        if pressed:
            raise KeyboardInterrupt


@contextlib.contextmanager
def connect(plan: Plan) -> Iterator[Runner]:
    """Yield the :class:`Runner` of ``plan``; close its client and LocalCluster on exit."""
    if plan.scheduler is None and plan.jobs == 0:
        yield Runner(None, plan.batch_size, plan.quiet)
        return
    from distributed import Client, LocalCluster
    if plan.scheduler is not None:
        with Client(plan.scheduler) as client:
            yield Runner(client, plan.batch_size, plan.quiet, f'scheduler {plan.scheduler}')
        return
    cluster = None
    try:
        with _sigint_deferred():
            # Without a dashboard the scheduler still serves its HTTP routes (health,
            # metrics), by default on 8787: a free port does not clash with another cluster.
            cluster = LocalCluster(n_workers=plan.jobs, threads_per_worker=1, processes=True,
                                   host='127.0.0.1', dashboard_address=None,
                                   scheduler_kwargs={'dashboard_address': '127.0.0.1:0'},
                                   silence_logs=logging.CRITICAL, preload=[__name__])
        with Client(cluster) as client:
            yield Runner(client, plan.batch_size, plan.quiet,
                         f'local Dask cluster, {plan.jobs} worker process(es)')
    except BaseException:
        if cluster is not None:
            stop_workers_now(cluster)
        raise
    finally:
        if cluster is not None:
            cluster.close()


def stop_workers_now(cluster: Any, timeout: float = 0.5) -> None:
    """
    Close the workers of a LocalCluster within about ``timeout`` s, busy or not.

    A plain close lets a busy worker finish its task for up to 4 s before it is killed;
    after an error or Ctrl-C its result is not wanted, so it is killed after 0.8 timeout.
    """
    async def close_all() -> None:
        await asyncio.gather(*(w.close(timeout=timeout) for w in list(cluster.workers.values())),
                             return_exceptions=True)

    # Best effort: the cluster.close() that follows closes whatever is left.
    with contextlib.suppress(Exception):
        cluster.sync(close_all)
