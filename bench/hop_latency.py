"""
Benchmark: the latency of two rclpy hops, the floor under a sample's round trip.

A thread publishes a stamped UInt64 at 1 kHz, paced to t0 + k * 1 ms as the wall-clock plant
is; an echo takes it and publishes it again on a second topic; a second subscription takes
the echo and keeps the latency. Three cases:

- ``typed``: both nodes on one EventsExecutor in one process, typed messages;
- ``raw``: the same with serialized bytes (raw subscriptions, bytes published), as the
  graph's per-sample topics are;
- ``raw_processes``: raw, with the echo in a process of its own (its own EventsExecutor), as
  in the layouts of several processes.

Prints p50, p99 and max (µs) per case and run; asserts nothing. The figures depend on the
machine and its load: say which.

    python bench/hop_latency.py [--samples 3000] [--runs 3] [--best-effort]
                                [--cases typed raw raw_processes]
"""

from __future__ import annotations

import argparse
import os
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt64

sys.path.insert(0, str(Path(__file__).resolve().parent))
from graph_speed import free_domain  # noqa: E402

PERIOD_NS = 1_000_000
CASES = ('typed', 'raw', 'raw_processes')
PING, PONG = 'hop_latency/ping', 'hop_latency/pong'
CDR_HEADER = b'\x00\x01\x00\x00'
"""Little-endian plain CDR: the serialized UInt64 is this header and 8 bytes."""
DISCOVERY_TIMEOUT = 20.0
"""Seconds to wait until the echo is matched both ways."""


def encode(value: int) -> bytes:
    """Return a std_msgs/UInt64 with ``value``, serialized."""
    return CDR_HEADER + struct.pack('<Q', value)


def decode(data: bytes) -> int:
    """Return the value of a serialized std_msgs/UInt64."""
    return struct.unpack_from('<Q', data, len(CDR_HEADER))[0]


def qos_of(best_effort: bool) -> QoSProfile:
    """Return the QoS of both topics."""
    reliability = ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE
    return QoSProfile(depth=100, reliability=reliability)


def add_echo(node, raw: bool, qos: QoSProfile) -> None:
    """Echo every ping as a pong on ``node``."""
    echo = node.create_publisher(UInt64, PONG, qos)
    node.create_subscription(UInt64, PING, echo.publish, qos, raw=raw)


def echo_child(domain: int, best_effort: bool) -> int:
    """Run a raw echo in this process until it is terminated."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('hop_latency_echo', context=context)
    add_echo(node, True, qos_of(best_effort))
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    try:
        while True:
            executor.spin_once(timeout_sec=0.05)
    except KeyboardInterrupt:
        return 0


def start_echo_process(domain: int, best_effort: bool) -> subprocess.Popen:
    """Start the echo of ``raw_processes`` in its own interpreter."""
    command = [sys.executable, __file__, '--echo-child', str(domain)]
    if best_effort:
        command.append('--best-effort')
    return subprocess.Popen(command, env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE=(
        os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'))))


def one_run(case: str, samples: int, best_effort: bool) -> np.ndarray:
    """Return the round-trip latencies (µs) of ``samples`` pings of ``case``."""
    raw = case != 'typed'
    qos = qos_of(best_effort)
    domain = free_domain()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    latencies: list[int] = []
    done = threading.Event()
    child = start_echo_process(domain, best_effort) if case == 'raw_processes' else None
    try:
        pinger = rclpy.create_node('hop_latency_ping', context=context)
        ping = pinger.create_publisher(UInt64, PING, qos)
        if raw:
            pong = pinger.create_subscription(
                UInt64, PONG, lambda data: latencies.append(time.monotonic_ns() - decode(data)),
                qos, raw=True)
        else:
            pong = pinger.create_subscription(
                UInt64, PONG, lambda msg: latencies.append(time.monotonic_ns() - msg.data), qos)
        executor = EventsExecutor(context=context)
        executor.add_node(pinger)
        if child is None:
            echoer = rclpy.create_node('hop_latency_echo', context=context)
            add_echo(echoer, raw, qos)
            executor.add_node(echoer)

        def pace() -> None:
            deadline = time.monotonic() + DISCOVERY_TIMEOUT
            while (ping.get_subscription_count() < 1 or pong.get_publisher_count() < 1) \
                    and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(0.5)  # the match settles both ways
            t0 = time.monotonic_ns()
            for k in range(samples):
                due = t0 + k * PERIOD_NS
                while (now := time.monotonic_ns()) < due:
                    time.sleep((due - now) * 1e-9)
                now = time.monotonic_ns()
                ping.publish(encode(now) if raw else UInt64(data=now))
            time.sleep(0.2)
            done.set()

        threading.Thread(target=pace, daemon=True).start()
        while not done.is_set():
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()
    finally:
        if child is not None:
            child.terminate()
            child.wait(10)
        rclpy.shutdown(context=context)
    return np.asarray(latencies, dtype=float) / 1e3


def main() -> int:
    """Measure and print."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--samples', type=int, default=3000)
    parser.add_argument('--runs', type=int, default=3)
    parser.add_argument('--best-effort', action='store_true', help='best-effort QoS')
    parser.add_argument('--cases', nargs='+', choices=CASES, default=list(CASES))
    parser.add_argument('--echo-child', type=int, metavar='DOMAIN', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.echo_child is not None:
        return echo_child(args.echo_child, args.best_effort)
    print(f'{os.cpu_count()} cores, Python {sys.version.split()[0]}, load average '
          f'{os.getloadavg()[0]:.2f}; {"best effort" if args.best_effort else "reliable"}')
    for case in args.cases:
        for run in range(1, args.runs + 1):
            lat = one_run(case, args.samples, args.best_effort)
            if not lat.size:
                print(f'  {case:13s} run {run}: no round trip completed')
                continue
            p50, p99, worst = np.percentile(lat, [50, 99, 100])
            print(f'  {case:13s} run {run}: {lat.size} of {args.samples} round trips, '
                  f'p50 {p50:.0f} µs, p99 {p99:.0f} µs, max {worst:.0f} µs')
    return 0


if __name__ == '__main__':
    sys.exit(main())
