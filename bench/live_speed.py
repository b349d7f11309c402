"""
Benchmark: what the live view costs the lock-step, with a Foxglove viewer connected.

Runs the default experiment on the five-process graph in pairs, back to back: once
plain, once with the live view (``gantry-experiment --live``) and one WebSocket viewer
subscribed to every channel it advertises and reading all it gets. Prints the
real-time factors (trials only, start-up excluded), their ratio per pair, and how many
of the per-sample states the viewer received. Prints figures; asserts nothing.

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
from gantry_experiments.live_node import SUBPROTOCOL
from gantry_experiments.scenario_file import default_scenario_path, load_scenario
from gantry_experiments.supervisor import (LiveOptions, graph_environment, graph_nodes,
                                           live_node_spec, run_processes)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from graph_speed import elapsed_from  # noqa: E402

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


def run_once(trials: int, domain: int, live: bool) -> tuple[float, dict]:
    """Run the five-process graph (and the live view with a viewer); return (s, counts)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'run'
        manager_args = ['-p', f'trials:={trials}', '-p', f'output_dir:={out}']
        nodes = graph_nodes(default_scenario_path(), [], 'events', manager_args)
        viewer = None
        if live:
            nodes.insert(0, live_node_spec(LiveOptions(port=PORT), 'events'))
            viewer = CountingViewer(PORT)
        capture = Path(tmp) / 'stdout.txt'
        try:
            with open(capture, 'w') as console:
                status = run_processes(nodes, graph_environment(domain), out / 'logs',
                                       3600.0, None, console)
        finally:
            if viewer is not None:
                viewer.close()
        if status != 0:
            raise RuntimeError(f'graph failed with status {status}')
        if viewer is not None and not viewer.subscribed.is_set():
            raise RuntimeError('the viewer never subscribed')
        return elapsed_from(capture.read_text()), dict(viewer.counts) if viewer else {}


def live_figures(trials: int, pairs: int, domain: int = 70) -> dict:
    """Return the live view's figures over ``pairs`` back-to-back plain/live runs."""
    timing = load_scenario().timing
    simulated = trials * timing.duration
    plain, live, received = [], [], []
    for i in range(pairs):
        elapsed, _ = run_once(trials, domain + 2 * i, False)
        plain.append(simulated / elapsed)
        elapsed, counts = run_once(trials, domain + 2 * i + 1, True)
        live.append(simulated / elapsed)
        received.append(counts.get(api.JOINT_STATES, 0) / (trials * timing.samples_per_trial))
    ratios = [b / a for a, b in zip(plain, live)]
    return {'graph_live_rtf': statistics.median(live),
            'graph_live_plain_rtf': statistics.median(plain),
            'live_slowdown': 1.0 - statistics.median(ratios),
            'live_pairs': [{'plain_rtf': a, 'live_rtf': b} for a, b in zip(plain, live)],
            'live_states_received': min(received)}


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
    for pair in figures['live_pairs']:
        print(f'  plain {pair["plain_rtf"]:.2f}x   with --live and a viewer '
              f'{pair["live_rtf"]:.2f}x   ({pair["live_rtf"] / pair["plain_rtf"]:.3f})')
    print(f'  median slowdown {100 * figures["live_slowdown"]:.1f} %; the viewer received '
          f'at least {100 * figures["live_states_received"]:.1f} % of the states')
    return 0


if __name__ == '__main__':
    sys.exit(main())
