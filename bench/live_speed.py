"""
Benchmark: what the live view costs the lock-step, with a Foxglove viewer connected.

Runs the default experiment on the five-process graph in rounds, back to back: plain,
with the live view (``gantry-experiment --live``) and one WebSocket viewer subscribed to
every channel it advertises and reading all it gets, and the same with
``--live-states sample``. Prints the real-time factors (trials only, start-up excluded),
their ratios per round, the CPU time of the loop's five processes, and how many of the
states the viewer received live. Prints figures; asserts nothing.

    python bench/live_speed.py [--trials 8] [--pairs 2] [--json]
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import socket
import statistics
import struct
import sys
import tempfile
import threading
import time
from pathlib import Path

from gantry_common import interface as api
from gantry_experiments.live.node import SUBPROTOCOL
from ilc_core.scenario_file import default_scenario_path, load_scenario
from gantry_experiments.runner.supervisor import (LIVE_NODE, LiveOptions, graph_environment,
                                                  graph_nodes, live_node_spec, run_processes)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from graph_speed import elapsed_from, free_domain, proc_usage  # noqa: E402

PORT = 18765


class CountingViewer:
    """
    A viewer in a thread: subscribes to every advertised channel and reads all it gets.

    It speaks the WebSocket protocol itself on a plain socket (handshake, unmasked server
    frames, one masked client frame per subscribe), so that reading costs about as little
    as a native viewer's would: the figure is the live view's cost, not a Python parser's.
    """

    def __init__(self, port: int) -> None:
        """Start connecting (the server comes up with the graph)."""
        self.port = port
        self.counts: dict[str, int] = {}
        self.cpu = 0.0
        self.subscribed = threading.Event()
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._main, daemon=True)
        self.thread.start()

    def _connect(self) -> socket.socket:
        until = time.monotonic() + 60.0
        while True:
            try:
                sock = socket.create_connection(('127.0.0.1', self.port), timeout=1.0)
                break
            except OSError:
                if time.monotonic() > until or self._stop.is_set():
                    raise
                time.sleep(0.05)
        key = base64.b64encode(os.urandom(16)).decode()
        sock.sendall((f'GET / HTTP/1.1\r\nHost: 127.0.0.1:{self.port}\r\n'
                      'Upgrade: websocket\r\nConnection: Upgrade\r\n'
                      f'Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n'
                      f'Sec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n').encode())
        head = b''
        while b'\r\n\r\n' not in head:
            head += sock.recv(4096)
        if not head.startswith(b'HTTP/1.1 101'):
            raise RuntimeError(head.decode(errors='replace'))
        self._buffer = head.split(b'\r\n\r\n', 1)[1]
        return sock

    @staticmethod
    def _text_frame(text: str) -> bytes:
        payload = text.encode()
        mask = os.urandom(4)
        n = len(payload)
        header = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else
                                  bytes([0x80 | 126]) + struct.pack('>H', n) if n < 65536
                                  else bytes([0x80 | 127]) + struct.pack('>Q', n))
        return header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))

    def _main(self) -> None:
        try:
            sock = self._connect()
        except OSError:
            return
        start = time.thread_time()
        topics: dict[int, str] = {}
        buf = self._buffer
        try:
            while not self._stop.is_set():
                try:
                    chunk = sock.recv(1 << 20)
                except socket.timeout:
                    continue
                if not chunk:
                    break  # the run ended and stopped the server
                buf += chunk
                pos = 0
                while len(buf) - pos >= 2:
                    opcode, n = buf[pos] & 0x0F, buf[pos + 1] & 0x7F
                    at = pos + 2
                    if n == 126:
                        if len(buf) - at < 2:
                            break
                        n, at = struct.unpack_from('>H', buf, at)[0], at + 2
                    elif n == 127:
                        if len(buf) - at < 8:
                            break
                        n, at = struct.unpack_from('>Q', buf, at)[0], at + 8
                    if len(buf) - at < n:
                        break
                    if opcode == 2 and buf[at] == 1:
                        topic = topics[struct.unpack_from('<I', buf, at + 1)[0]]
                        self.counts[topic] = self.counts.get(topic, 0) + 1
                    elif opcode == 1:
                        message = json.loads(buf[at:at + n])
                        if message['op'] == 'advertise':
                            new = {c['id']: c['topic'] for c in message['channels']}
                            topics.update(new)
                            sock.sendall(self._text_frame(json.dumps({
                                'op': 'subscribe', 'subscriptions': [
                                    {'id': i, 'channelId': i} for i in new]})))
                            self.subscribed.set()
                    pos = at + n
                buf = buf[pos:]
        except OSError:
            pass
        finally:
            self.cpu = time.thread_time() - start
            sock.close()

    def close(self) -> None:
        """End the thread."""
        self._stop.set()
        self.thread.join(10.0)


def run_once(trials: int, domain: int, live: str | None) -> tuple[float, dict]:
    """
    Run the five-process graph, with the live view and a viewer unless ``live`` is None.

    ``live`` is the live view's ``states`` parameter (``trial`` or ``sample``).

    Returns the trials' wall time and a dict: the viewer's counts per topic (``counts``),
    its CPU seconds (``viewer_cpu``), and the CPU seconds of each process (``cpu``).
    """
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'run'
        manager_args = ['-p', f'trials:={trials}', '-p', f'output_dir:={out}']
        nodes = graph_nodes(default_scenario_path(), [], 'events', manager_args)
        viewer = None
        if live:
            nodes.insert(0, live_node_spec(LiveOptions(port=PORT, states=live), 'events'))
            viewer = CountingViewer(PORT)
        capture = Path(tmp) / 'stdout.txt'
        procs: dict = {}
        cpu: dict = {}
        done = threading.Event()

        def sample() -> None:
            while not done.is_set():
                for name, proc in list(procs.items()):
                    usage = proc_usage(proc.pid)
                    if usage is not None:
                        cpu[name] = usage[0]
                time.sleep(0.1)

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        try:
            with open(capture, 'w') as console:
                status = run_processes(nodes, graph_environment(domain), out / 'logs',
                                       3600.0, procs, console)
        finally:
            done.set()
            sampler.join()
            if viewer is not None:
                viewer.close()
        if status != 0:
            raise RuntimeError(f'graph failed with status {status}')
        if viewer is not None and not viewer.subscribed.is_set():
            raise RuntimeError('the viewer never subscribed')
        return elapsed_from(capture.read_text()), {
            'counts': dict(viewer.counts) if viewer else {},
            'viewer_cpu': viewer.cpu if viewer else 0.0, 'cpu': cpu}


def live_figures(trials: int, pairs: int) -> dict:
    """
    Return the live view's figures over ``pairs`` back-to-back rounds.

    Each round runs plain, then ``--live`` (states rebuilt per trial, the default), then
    ``--live --live-states sample`` (every state forwarded); each slowdown is the median
    over the rounds of 1 - live / plain.
    """
    timing = load_scenario().timing
    simulated = trials * timing.duration
    rounds, received = [], []
    for i in range(pairs):
        elapsed, plain = run_once(trials, free_domain(), None)
        row = {'plain_rtf': simulated / elapsed,
               'loop_cpu_s_plain': sum(plain['cpu'].values())}
        for j, states in enumerate(('trial', 'sample')):
            elapsed_live, live = run_once(trials, free_domain(), states)
            received.append(live['counts'].get(api.JOINT_STATES, 0)
                            / (trials * timing.samples_per_trial))
            suffix = '' if states == 'trial' else '_sample'
            row.update({
                f'live{suffix}_rtf': simulated / elapsed_live,
                # CPU of the five nodes of the loop (start-up included), and of the view
                f'loop_cpu_s_live{suffix}': sum(v for n, v in live['cpu'].items()
                                                if n != LIVE_NODE),
                f'live{suffix}_node_cpu_s': live['cpu'].get(LIVE_NODE, 0.0),
                f'viewer{suffix}_cpu_s': live['viewer_cpu']})
        rounds.append(row)

    def median(key: str) -> float:
        return statistics.median(r[key] for r in rounds)

    def slowdown(key: str) -> float:
        return 1.0 - statistics.median(r[key] / r['plain_rtf'] for r in rounds)

    return {'graph_live_rtf': median('live_rtf'), 'graph_live_plain_rtf': median('plain_rtf'),
            'live_slowdown': slowdown('live_rtf'),
            'graph_live_sample_rtf': median('live_sample_rtf'),
            'live_sample_slowdown': slowdown('live_sample_rtf'),
            'live_rounds': rounds, 'live_states_received': min(received)}


def main() -> int:
    """Measure and print."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--trials', type=int, default=8)
    parser.add_argument('--pairs', type=int, default=2)
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    figures = {'machine': f'{os.cpu_count()} cores, Python {sys.version.split()[0]}',
               'load_average_at_start': os.getloadavg()[0],
               **live_figures(args.trials, args.pairs)}
    if args.json:
        print(json.dumps(figures, indent=2))
        return 0
    print(f'{figures["machine"]}; load average {figures["load_average_at_start"]:.2f} at start')
    for r in figures['live_rounds']:
        print(f'  plain {r["plain_rtf"]:.2f}x; --live {r["live_rtf"]:.2f}x '
              f'({r["live_rtf"] / r["plain_rtf"]:.3f}); --live-states sample '
              f'{r["live_sample_rtf"]:.2f}x ({r["live_sample_rtf"] / r["plain_rtf"]:.3f}); '
              f'loop CPU {r["loop_cpu_s_plain"]:.1f} / {r["loop_cpu_s_live"]:.1f} / '
              f'{r["loop_cpu_s_live_sample"]:.1f} s')
    print(f'  median slowdown: --live {100 * figures["live_slowdown"]:.1f} %, --live-states '
          f'sample {100 * figures["live_sample_slowdown"]:.1f} %; the viewer received at '
          f'least {100 * figures["live_states_received"]:.1f} % of the states')
    return 0


if __name__ == '__main__':
    sys.exit(main())
