"""
Run the five-node graph: as separate processes from the colcon install, or in one.

``processes``: the executables that ``ros2 run`` starts (gantry_sim/plant, three
gist_controller/controller, ilc_manager/manager), each with the scenario as
``--params-file``; the run ends when the manager exits, and every process is stopped,
also on Ctrl-C or a failure. ``composed``: the same, with the three controllers in one
process (gist_controller/controllers, one executor). ``one_process``: the same five nodes
on one executor.
Each run gets its own ROS_DOMAIN_ID and, unless the caller set one, localhost-only
discovery. With :class:`LiveOptions` the live view (gantry_experiments/live) runs beside
them: its own process, or its own executor thread in the one-process layout; it is
stopped with them, and its early exit fails the run like any node's.
"""

from __future__ import annotations

import contextlib
import gc
import os
import queue
import signal
import subprocess
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from gantry_common import interface as api
from gantry_experiments.runner.graph import (DEFAULT_EXECUTOR, LAYOUTS, LIVE_NODE, LOG_DIR,
                                             MAX_RESPAWNS, STOP_GRACE, GraphError, LiveOptions,
                                             NodeSpec, default_domain_id, executable_path,
                                             graph_environment, graph_nodes, live_node_spec,
                                             params_file_args, parse_stall)
from ilc_core.results import load_summary

__all__ = ['DEFAULT_EXECUTOR', 'LAYOUTS', 'LOG_DIR', 'MAX_RESPAWNS', 'GraphError',
           'LiveOptions', 'RunReport', 'failure_reason', 'graph_nodes', 'run_graph']


@dataclass
class RunReport:
    """What a graph run leaves for its caller beside the exit status."""

    failure: str = ''
    """The manager's reason when it failed (its ``ilc_manager failed:`` line)."""
    node_exit_seen_at: float | None = None
    """When (time.monotonic) the supervisor saw a node exit before the manager."""
    stalls: queue.SimpleQueue = field(default_factory=queue.SimpleQueue)
    """``(node, instance, seconds silent)`` of every ``ilc_manager stalled:`` line."""
    restarted: list[str] = field(default_factory=list)
    """The nodes restarted, once per restart, with why (exited, or stalled and killed)."""


def stop_processes(procs: dict[str, subprocess.Popen], grace: float = STOP_GRACE) -> None:
    """
    Stop every process: SIGINT, then SIGTERM, then SIGKILL, each with a deadline.

    Each signal goes with a SIGCONT, so that a stopped (stalled) process handles it too.
    """
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        alive = {n: p for n, p in procs.items() if p.poll() is None}
        if not alive:
            return
        for proc in alive.values():
            for each in (sig, signal.SIGCONT):
                try:
                    os.killpg(proc.pid, each)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + grace
        while time.monotonic() < deadline and any(p.poll() is None for p in alive.values()):
            time.sleep(0.02)
    for proc in procs.values():
        proc.wait()


def relay_manager_output(stream, console, report: RunReport) -> threading.Thread:
    """Copy the manager's stdout to ``console`` line by line, noting its failure line."""
    def relay() -> None:
        for line in iter(stream.readline, ''):
            if line.startswith(api.MANAGER_FAILURE_PREFIX):
                report.failure = line[len(api.MANAGER_FAILURE_PREFIX):].strip()
            stall = parse_stall(line)
            if stall is not None:
                report.stalls.put(stall)
            try:
                console.write(line)
                console.flush()
            except OSError:  # a console on a full disk: the run goes on, the reason stays
                pass
        stream.close()

    thread = threading.Thread(target=relay, name='manager-output', daemon=True)
    thread.start()
    return thread


def note(log, text: str) -> None:
    """Append a supervisor's line to a node's log; a full disk must not stop the run."""
    try:
        log.write(text)
        log.flush()
    except OSError:
        pass


def run_processes(nodes: list[NodeSpec], env: dict[str, str], log_dir: Path,
                  timeout: float, procs: dict[str, subprocess.Popen] | None = None,
                  console=None, respawn: bool = False, report: RunReport | None = None,
                  should_stop: Callable[[], bool] = lambda: False,
                  max_respawns: int = MAX_RESPAWNS) -> int:
    """
    Start every node as its own process group; return the manager's exit status.

    Another node exiting before the manager is a failure: everything is stopped and a
    GraphError names the node and its log, unless ``respawn`` is set: then the node is
    started again (at most ``max_respawns`` times each), as launch's ``respawn=True``
    would, and the manager runs the aborted trial again. With ``respawn``, a node that the
    manager reports stalled (an ``ilc_manager stalled:`` line) is killed (SIGKILL) and so
    restarted, unless the report is about the process it replaced: the line names the
    instance the manager last heard from, and each process is started with an instance id
    of its own (``-p instance:=...``). ``procs``, if given, receives the
    processes (so a caller can watch or check them). The manager's progress lines go to
    ``console`` (a file), by default to this process's stdout; ``report`` receives its
    failure reason. Once ``should_stop()`` is true every process is stopped and a
    GraphError says so. Every process is stopped on every way out, exceptions included.
    """
    log_dir.mkdir(mode=0o750, parents=True, exist_ok=True)
    procs = {} if procs is None else procs
    report = RunReport() if report is None else report
    console = sys.stdout if console is None else console
    logs = {}
    relays = []
    specs = {spec.node: spec for spec in nodes}
    process_of = {name: spec.node for spec in nodes for name in spec.nodes}
    respawns = {spec.node: 0 for spec in nodes}
    started_at: dict[str, float] = {}
    instances: dict[str, str] = {}

    def start(spec: NodeSpec) -> None:
        exe = executable_path(spec.package, spec.executable)
        instances[spec.node] = uuid.uuid4().hex[:12]
        log = logs.get(spec.node) or open(log_dir / f'{spec.node}.log', 'a')
        logs[spec.node] = log
        # The manager's progress lines go to the console; all ROS logs to the files.
        is_manager = spec.node == api.MANAGER_NODE
        procs[spec.node] = subprocess.Popen(
            [str(exe), '--ros-args', *spec.ros_args, '-p', f"instance:='{instances[spec.node]}'"],
            env=env,
            stdout=subprocess.PIPE if is_manager else log, stderr=log,
            stdin=subprocess.DEVNULL, start_new_session=True, text=is_manager or None)
        started_at[spec.node] = time.monotonic()
        if is_manager:
            relays.append(relay_manager_output(procs[spec.node].stdout, console, report))

    try:
        for spec in nodes:
            start(spec)
        manager = procs[api.MANAGER_NODE]
        deadline = time.monotonic() + timeout
        while manager.poll() is None:
            if should_stop():
                raise GraphError('the run was stopped')
            while respawn and not report.stalls.empty():
                name, instance, silent = report.stalls.get()
                name = process_of.get(name, name)  # a composed node: its process
                proc = procs.get(name)
                if proc is None or proc.poll() is not None or name == api.MANAGER_NODE:
                    continue
                if instance == '-':  # never answered: this one, if it was there all along
                    replaced = time.monotonic() - started_at[name] < silent
                else:
                    replaced = instance != instances[name]
                if replaced:
                    continue  # about the process this one replaced, not about this one
                note(logs[name], f'\n--- did not answer for {silent:.1f} s (stalled): killed '
                     '---\n')
                print(f'gantry-experiment: node {name} did not answer for {silent:.1f} s '
                      '(stalled or overloaded); killing and restarting it', file=sys.stderr,
                      flush=True)
                report.restarted.append(f'{name}: stalled')
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            for name, proc in list(procs.items()):
                if name == api.MANAGER_NODE or proc.poll() is None:
                    continue
                report.node_exit_seen_at = time.monotonic()
                if respawn and respawns[name] < max_respawns:
                    respawns[name] += 1
                    note(logs[name], f'\n--- exited with status {proc.returncode}; respawn '
                         f'{respawns[name]} of {max_respawns} ---\n')
                    print(f'gantry-experiment: node {name} exited with status '
                          f'{proc.returncode}; restarting it', file=sys.stderr, flush=True)
                    report.restarted.append(f'{name}: exited with status {proc.returncode}')
                    start(specs[name])
                    continue
                raise GraphError(f'node {name} exited with status {proc.returncode} '
                                 f'before the experiment ended; see {log_dir / name}.log')
            if time.monotonic() > deadline:
                raise GraphError(f'the experiment did not finish within {timeout} s')
            time.sleep(0.05)
        return manager.returncode
    finally:
        stop_processes(procs)
        for relay in relays:
            relay.join(STOP_GRACE)
        for log in logs.values():
            log.close()


def run_one_process(params_file: Path | Sequence[Path], overrides: Sequence[str],
                    executor_kind: str, manager_args: Sequence[str], domain_id: int,
                    report: RunReport | None = None, live_diagnostics: bool = False,
                    live: LiveOptions | None = None) -> int:
    """
    Run all five nodes in this process on one executor; return the manager's status.

    The live view, if asked for, spins on an executor of its own in a thread at lowered
    priority, so its callbacks never run on the lock-step's executor.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from gantry_common.collector import TRIALS, freeze_startup
    from gantry_common.node_main import StopSignals, init_without_signal_handlers, make_executor
    from gantry_sim.plant_node import PlantNode
    from gist_controller.controller_node import ControllerNode
    from ilc_manager.manager_node import ManagerNode, run_manager

    os.environ.update(graph_environment(domain_id))
    args = ['--ros-args', *params_file_args(params_file), '-p', f'executor:={executor_kind}']
    for text in overrides:
        args += ['-p', text]
    context = Context()
    init_without_signal_handlers(args, context=context, domain_id=domain_id)
    nodes = []
    viewer = None
    stop = StopSignals()
    previous = {sig: signal.getsignal(sig) for sig in StopSignals.SIGNALS}
    try:
        if live is not None:
            from gantry_experiments.live.node import LiveThread
            viewer = LiveThread(context, [Parameter(name, value=value)
                                          for name, value in live.parameters().items()],
                                executor_kind)
        executor = make_executor(executor_kind, context)
        for spec in api.expected_graph():
            if spec.name == api.PLANT_NODE:
                nodes.append(PlantNode(context=context))
            elif spec.axis is not None:
                # The executor thread is also the manager's: it keeps normal priority.
                nodes.append(ControllerNode(spec.name, realtime_thread=False, context=context,
                                            parameter_overrides=[
                                                Parameter('live_diagnostics',
                                                          value=live_diagnostics)]))
        manager = ManagerNode(context=context, cli_args=['--ros-args', *manager_args])
        nodes.append(manager)
        stop.attach(manager)
        for node in nodes:
            executor.add_node(node)
        stop.install()
        freeze_startup()
        status = run_manager(manager, executor,
                             stop_requested=lambda: stop.requested or viewer_died(viewer))
        if report is not None:
            report.failure = manager.failure
        if viewer_died(viewer):
            raise GraphError(f'node {LIVE_NODE} stopped before the experiment ended')
        return status
    finally:
        TRIALS.clear()  # a trial its nodes left open holds the collector off no more
        gc.unfreeze()  # this process goes on: what the run froze may be collected again
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if viewer is not None:
            viewer.close()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def viewer_died(viewer) -> bool:
    """Return True if the live view's thread (one-process layout) has ended on its own."""
    return viewer is not None and not viewer.thread.is_alive()


def run_graph(params_file: Path | Sequence[Path], overrides: Sequence[str], trials: int, out: Path,
              layout: str = 'processes', executor: str = DEFAULT_EXECUTOR,
              domain_id: int | None = None, bag_storage: str = 'mcap',
              timeout: float = 3600.0, resume: bool = False, respawn: bool = False,
              report: RunReport | None = None, live_diagnostics: bool = False,
              live: LiveOptions | None = None, max_respawns: int = MAX_RESPAWNS) -> int:
    """Run the experiment on the node graph (and the live view); return the manager's status."""
    if layout not in LAYOUTS:
        raise GraphError(f'layout {layout!r}: must be one of {", ".join(LAYOUTS)}')
    domain_id = default_domain_id() if domain_id is None else domain_id
    # Only the layouts of several processes restart nodes; the manager waits for them there.
    respawn = respawn and layout != 'one_process'
    manager_args = ['-p', f'trials:={trials}', '-p', f'output_dir:={Path(out).resolve()}',
                    '-p', f'bag_storage:={bag_storage}', '-p', f'resume:={str(resume).lower()}',
                    '-p', f'respawn:={str(respawn).lower()}']
    if layout == 'one_process':
        return run_one_process(params_file, overrides, executor, manager_args, domain_id,
                               report, live_diagnostics, live)
    nodes = graph_nodes(params_file, overrides, executor, manager_args,
                        ['-p', 'live_diagnostics:=true'] if live_diagnostics else [],
                        composed=layout == 'composed')
    if live is not None:  # first, so that it listens before the first trial starts
        nodes.insert(0, live_node_spec(live, executor))
    log_dir = Path(out).resolve() / LOG_DIR
    return run_processes(nodes, graph_environment(domain_id), log_dir, timeout,
                         respawn=respawn, report=report, max_respawns=max_respawns)


def failure_reason(status: int, report: RunReport, out: Path) -> str:
    """
    Return why the manager ended with ``status``, as the console says it.

    Its failure line, else the summary's reason, else the last line of its log, else how it
    ended.
    """
    if report.failure:
        return report.failure
    try:
        reason = load_summary(out).get('reason', '')
    except (OSError, ValueError):
        reason = ''
    if reason:
        return reason
    try:
        log = out / LOG_DIR / f'{api.MANAGER_NODE}.log'
        lines = log.read_text(errors='replace').splitlines()
    except OSError:
        lines = []
    last = next((line.strip() for line in reversed(lines) if line.strip()), '')
    if last:
        return f'the manager gave no reason; its log ends: {last}'
    if status < 0:
        return f'the manager was killed by {signal.Signals(-status).name}'
    return f'the manager exited with status {status} and left no reason, no log line'
