"""
The live view: a Foxglove WebSocket viewer of a running graph, and what it must not do.

A client of the Foxglove protocol (``websockets``, subprotocol ``foxglove.sdk.v1``) reads
the advertisement, subscribes and decodes the CDR messages with ``rclpy.serialization``:
they must equal the trial's series. A client that stops reading must not change the run.
The layout file may only name what the live view advertises.
"""

from __future__ import annotations

import asyncio
import json
import re
import socket
import struct
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from gantry_common import interface as api
from gantry_experiments.live import channels as live_channels
from gantry_experiments.live.channels import FORWARDED, LIVE_TABLE2, LIVE_TRIAL
from gantry_experiments.live.node import SUBPROTOCOL
from gantry_experiments.live.scene import SCENE, SCENE_TYPE, frame_samples
from gantry_experiments.runner.supervisor import LiveOptions, live_node_spec
from ilc_core import results
from ilc_core.metrics import METRIC_KEYS
from ilc_core.results import read_series

import graph_harness
from graph_harness import START_WALL, GraphRun, deadline

LAYOUT = (Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src' / 'gantry_experiments'
          / 'config' / 'foxglove_layout.json')
SHORT = ['samples_per_trial:=300', 'timing.allow_short_trial:=true']
"""A short trial (0.3 s simulated): enough samples to compare, quick to run."""
SAMPLES = 300
MESSAGE_DATA = 1
"""Opcode of a server's binary message-data frame: u32 subscription, u64 log time, payload."""


def free_port() -> int:
    """Return a TCP port that is free on localhost now."""
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


class Viewer:
    """
    A Foxglove WebSocket client in a thread of its own.

    It connects, waits for the advertisement of ``expected`` topics, subscribes to
    ``subscribe``, then reads (or, with ``read=False``, never reads again: a lost viewer).
    """

    def __init__(self, port: int, expected, subscribe, read: bool = True) -> None:
        """Start connecting to ws://127.0.0.1:``port``."""
        self.port = port
        self.expected = set(expected)
        self.wanted = list(subscribe)
        self.read = read
        self.channels: dict[str, dict] = {}
        self.messages: dict[str, list[tuple[int, bytes]]] = {t: [] for t in self.wanted}
        self.subscribed = threading.Event()
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self.thread = threading.Thread(target=lambda: asyncio.run(self._main()), daemon=True)
        self.thread.start()

    async def _connect(self):
        import websockets
        until = time.monotonic() + deadline(2 * START_WALL)
        while True:
            try:
                # max_queue 1: a client that does not read stops taking bytes off the socket.
                return await websockets.connect(f'ws://127.0.0.1:{self.port}',
                                                subprotocols=[SUBPROTOCOL], max_queue=1,
                                                open_timeout=deadline(2.0))
            except OSError:
                if time.monotonic() > until:
                    raise
                await asyncio.sleep(0.05)

    async def _main(self) -> None:
        from websockets.exceptions import ConnectionClosed
        try:
            ws = await self._connect()
            try:
                await self._session(ws)
            finally:
                await ws.close()
        except ConnectionClosed:
            if not self.subscribed.is_set():  # else: the run ended and stopped the server
                self.error = RuntimeError('the server closed before the subscription')
        except BaseException as exc:  # reported by the test
            self.error = exc

    async def _session(self, ws) -> None:
        assert ws.subprotocol == SUBPROTOCOL
        until = time.monotonic() + deadline(START_WALL)
        while not self.expected <= set(self.channels):
            frame = await asyncio.wait_for(ws.recv(), max(0.1, until - time.monotonic()))
            if isinstance(frame, str):
                message = json.loads(frame)
                if message['op'] == 'advertise':
                    self.channels.update({c['topic']: c for c in message['channels']})
        ids = {i + 1: topic for i, topic in enumerate(self.wanted)}
        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': i, 'channelId': self.channels[t]['id']} for i, t in ids.items()]}))
        self.subscribed.set()
        while not self._stop.is_set():
            if not self.read:
                await asyncio.sleep(0.05)
                continue
            try:
                frame = await asyncio.wait_for(ws.recv(), 0.1)
            except asyncio.TimeoutError:
                continue
            if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                sub, log_time = struct.unpack_from('<IQ', frame, 1)
                self.messages[ids[sub]].append((log_time, frame[13:]))

    def close(self) -> None:
        """Disconnect and end the thread."""
        self._stop.set()
        self.thread.join(deadline(5.0))


def with_live(monkeypatch, live: LiveOptions) -> None:
    """Make the next GraphRun start the live view too (first, as gantry-experiment does)."""
    plain = graph_harness.graph_nodes

    def nodes(*args, **kwargs):
        return [live_node_spec(live, 'events'), *plain(*args, **kwargs)]

    monkeypatch.setattr(graph_harness, 'graph_nodes', nodes)


def wait_for(condition, timeout: float, what: str) -> None:
    """Wait until ``condition()`` holds; fail after ``timeout`` seconds."""
    until = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > until:
            pytest.fail(f'timed out after {timeout:.1f} s waiting for {what}')
        time.sleep(0.02)


def split_trials(messages: list[tuple[int, bytes]]) -> list[list[tuple[int, bytes]]]:
    """Split per-sample messages into trials: the sim time starts at 0 again each trial."""
    trials: list[list[tuple[int, bytes]]] = []
    for stamp, payload in messages:
        if not trials or stamp < trials[-1][-1][0]:
            trials.append([])
        trials[-1].append((stamp, payload))
    return trials


def trial_of(samples: list[tuple[int, bytes]], runs: dict[int, dict]) -> int:
    """Return the trial whose series holds the last of these states (stamps repeat)."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    stamp, payload = samples[-1]
    position = deserialize_message(payload, JointState).position[0]
    k = stamp // 10**6  # Ts = 1 ms
    return next(n for n, series in runs.items() if series['pos_x1'][k] == position)


def check_states(samples: list[tuple[int, bytes]], series: dict) -> None:
    """Each state decodes to its sample's row of the series; stamps rise, none twice."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    stamps = np.round(series['t'] * 1e9).astype(np.int64)
    index = {int(s): k for k, s in enumerate(stamps)}
    assert all(a[0] < b[0] for a, b in zip(samples, samples[1:]))
    for stamp, payload in samples:
        k = index[stamp]
        msg = deserialize_message(payload, JointState)
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
        assert list(msg.name) == list(api.AXES)
        for j, axis in enumerate(api.AXES):
            assert msg.position[j] == series[f'pos_{axis}'][k]
            assert msg.velocity[j] == series[f'vel_{axis}'][k]


def metrics(summary: dict) -> list[dict]:
    """Return the Table II numbers of every iteration of a summary."""
    assert summary['status'] == 'complete', summary.get('reason')
    return [{k: e[k] for k in ('iteration', *METRIC_KEYS)} for e in summary['iterations']]


@pytest.mark.graph
@pytest.mark.parametrize('states', ['trial', 'sample'])
def test_a_viewer_gets_the_topics_and_the_trials_samples(tmp_path, domain_id, monkeypatch,
                                                         states):
    """Advertised topics and schemas; the states received equal the trials' series."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    port = free_port()
    with_live(monkeypatch, LiveOptions(port=port, states=states))
    trials = 2
    out = tmp_path / 'run'
    topics = [api.JOINT_STATES, api.COMMAND, LIVE_TRIAL, LIVE_TABLE2, SCENE]
    expected = {f.topic for f in FORWARDED} | {LIVE_TRIAL, LIVE_TABLE2, SCENE}
    with GraphRun(out, domain_id, trials, bags='mcap', overrides=SHORT) as run:
        viewer = Viewer(port, expected, topics)
        try:
            assert run.join() == 0, run.report.failure
            assert viewer.error is None, repr(viewer.error)
        finally:
            viewer.close()
    for spec in FORWARDED:
        channel = viewer.channels[spec.topic]
        assert (channel['encoding'], channel['schemaName'], channel['schemaEncoding']) == \
            ('cdr', spec.msgtype, 'ros2msg')
    assert 'MSG: std_msgs/Header' in viewer.channels[api.JOINT_STATES]['schema']
    assert viewer.channels[LIVE_TRIAL]['encoding'] == 'json'
    assert (viewer.channels[SCENE]['encoding'], viewer.channels[SCENE]['schemaName']) == \
        ('cdr', SCENE_TYPE)
    # Every state message decodes and equals the series of its trial, in sample order.
    # Best effort at idle priority: on a loaded machine the view may drop samples (that is
    # what keeps the loop's speed), so what arrived is checked, not that all did.
    runs = {n: read_series(out / results.SERIES_DIR / results.series_file_name(n))
            for n in range(1, trials + 1)}
    received = split_trials(viewer.messages[api.JOINT_STATES])
    assert received, 'no state received'
    for samples in received:
        check_states(samples, runs[trial_of(samples, runs)])
    # Commands: u of each axis, as the series holds it (a trial told by its values).
    for commands in split_trials(viewer.messages[api.COMMAND]):
        u = [(stamp, deserialize_message(p, JointState)) for stamp, p in commands]
        number = next((n for n, series in runs.items() if all(
            m.effort[0] == series[f'{m.name[0]}_u'][stamp // 10**6] for stamp, m in u)), None)
        assert number is not None, "commands that are no trial's series"

    # The derived channels, when they arrived before the run stopped the server (the
    # view is last in line for the CPU): a trial's arrays and every iteration's Table II.
    for _, payload in viewer.messages[LIVE_TRIAL]:
        trial = json.loads(payload)
        number = trial['trial']
        series = read_series(out / results.SERIES_DIR / results.series_file_name(number))
        assert np.allclose(trial['t'], series['t'], rtol=0, atol=1e-12)
        exported = json.loads(json.dumps(live_channels.series_message(number, series)))
        del exported['t'], trial['t']  # k * Ts from the trajectory, or the series' own t
        assert trial == exported  # the export derives the same from the series
    rows = [json.loads(p) for _, p in viewer.messages[LIVE_TABLE2]]
    assert rows == [metrics(run.summary())[row['iteration'] - 1] for row in rows]
    for frames in split_trials(viewer.messages[SCENE]):  # the stage in 3D, frame by frame
        check_scene(frames, runs)
    check_export(out, trials)


@pytest.mark.graph
def test_a_viewer_that_stops_reading_does_not_stall_the_trial(tmp_path, domain_id,
                                                              monkeypatch):
    """A viewer subscribed to everything that never reads: same run, same numbers."""
    trials = 2
    plain = tmp_path / 'plain'
    with GraphRun(plain, domain_id, trials, overrides=SHORT) as run:
        assert run.join() == 0, run.report.failure
        reference = metrics(run.summary())
    port = free_port()
    with_live(monkeypatch, LiveOptions(port=port))
    expected = {f.topic for f in FORWARDED} | {LIVE_TRIAL, LIVE_TABLE2}
    out = tmp_path / 'stalled'
    with GraphRun(out, domain_id, trials, overrides=SHORT) as run:
        viewer = Viewer(port, expected, sorted(expected), read=False)
        try:
            wait_for(viewer.subscribed.is_set, deadline(2 * START_WALL),
                     'the viewer to subscribe')
            assert run.join() == 0, run.report.failure  # within the run's deadline
            assert viewer.error is None, repr(viewer.error)
        finally:
            viewer.close()
        assert metrics(run.summary()) == reference  # bit for bit
        entries = run.summary()['iterations']
        assert all(e['missed_samples'] == 0 and e['duplicated_samples'] == 0 for e in entries)


def layout_paths(node) -> list[str]:
    """Return every message path a layout names (series, x axes, topic paths)."""
    found = []
    if isinstance(node, dict):
        for key, value in node.items():
            if key in ('value', 'xValuePath', 'topicPath') and isinstance(value, str):
                found.append(value)
            else:
                found += layout_paths(value)
    elif isinstance(node, list):
        for item in node:
            found += layout_paths(item)
    return found


def test_the_layout_names_only_what_the_live_view_serves():
    """Valid JSON, the generated one, and every topic and field in it is served."""
    from gantry_experiments.live.layout import layout_text
    text = LAYOUT.read_text()
    layout = json.loads(text)
    assert text == layout_text(), 'regenerate: python -m gantry_experiments.live.layout'
    fields = {LIVE_TRIAL: {'trial', *live_channels.TRIAL_FIELDS},
              LIVE_TABLE2: set(live_channels.TABLE2_FIELDS)}
    for spec in FORWARDED:
        definition = live_channels.ros2msg_definition(spec.msgtype).decode()
        main = definition.split('=' * 80)[0]
        fields[spec.topic] = set(re.findall(r'^\S+\s+(\w+)\s*$', main, re.M))
    paths = layout_paths(layout)
    assert len(paths) > 20
    topics = sorted(fields, key=len, reverse=True)
    for path in paths:
        topic = next((t for t in topics if path == t or path.startswith(t + '.')), None)
        assert topic is not None, f'{path}: not a topic of the live view'
        if path != topic:
            field = re.match(r'\.(\w+)', path[len(topic):]).group(1)
            assert field in fields[topic], f'{path}: {topic} has no field {field}'
    # Everything the "Samples" tab reads is also in a trial's bag, under the same name.
    from ilc_manager.graph_backend import BAG_TOPICS
    bag_topics = {t for t, _, _ in BAG_TOPICS}
    samples = layout['content']['tabs'][1]
    for path in layout_paths(samples):
        assert next(t for t in topics if path.startswith(t)) in bag_topics, path
    # The "Stage 3D" tab: Foxglove's 3D panel on the scene, served live and exported.
    stage = layout['content']['tabs'][2]['content']
    assert (stage['panelType'], set(stage['config']['topics'])) == ('ThreeDee', {SCENE})


@pytest.mark.graph
def test_a_live_view_that_cannot_start_stops_the_run(tmp_path, domain_id):
    """Its port taken, the live view exits at once; the run fails naming it and its log."""
    from ilc_core.scenario_file import default_scenario_path
    from gantry_experiments.runner.supervisor import (GraphError, graph_environment, graph_nodes,
                                                      run_processes)
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        nodes = [live_node_spec(LiveOptions(port=port), 'events'),
                 *graph_nodes(default_scenario_path(), SHORT, 'events',
                              ['-p', 'trials:=1', '-p', f'output_dir:={tmp_path / "out"}'])]
        procs = {}
        with pytest.raises(GraphError, match='gantry_live exited'):
            run_processes(nodes, graph_environment(domain_id), tmp_path / 'logs',
                          graph_harness.run_deadline(1), procs)
    assert all(p.poll() is not None for p in procs.values())
    log = (tmp_path / 'logs' / 'gantry_live.log').read_text()
    assert f'cannot listen on 127.0.0.1:{port}' in log


@pytest.mark.graph
def test_the_live_view_joins_the_one_process_layout(tmp_path, domain_id):
    """In one process the live view serves the same states, on an executor of its own."""
    from ilc_core.scenario_file import default_scenario_path
    from gantry_experiments.runner.supervisor import run_graph
    port = free_port()
    out = tmp_path / 'one'
    viewer = Viewer(port, {api.JOINT_STATES, LIVE_TABLE2}, [api.JOINT_STATES])
    try:
        assert run_graph(default_scenario_path(), SHORT, 2, out, 'one_process',
                         domain_id=domain_id, bag_storage='none',
                         live=LiveOptions(port=port)) == 0
        assert viewer.error is None, repr(viewer.error)
    finally:
        viewer.close()
    runs = {n: read_series(out / results.SERIES_DIR / results.series_file_name(n)) for n in (1, 2)}
    received = split_trials(viewer.messages[api.JOINT_STATES])
    assert received, 'no state received'
    for samples in received:
        check_states(samples, runs[trial_of(samples, runs)])


def mcap_messages(path: Path, metadata: dict | None = None
                  ) -> dict[str, list[tuple[int, bytes]]]:
    """
    Return {topic: [(log time, data)]} of an unchunked, uncompressed MCAP file.

    ``metadata``, if given, receives each channel's metadata by topic.
    """
    metadata = {} if metadata is None else metadata
    data = path.read_bytes()
    assert data[:8] == b'\x89MCAP0\r\n' and data[-8:] == b'\x89MCAP0\r\n'
    pos, topics, out = 8, {}, {}

    def string(at: int) -> tuple[str, int]:
        n = struct.unpack_from('<I', data, at)[0]
        return data[at + 4:at + 4 + n].decode(), at + 4 + n

    while pos < len(data) - 8:
        opcode, length = struct.unpack_from('<BQ', data, pos)
        body = pos + 9
        if opcode == 0x04:  # Channel: id, schema id, topic, encoding, metadata
            channel = struct.unpack_from('<H', data, body)[0]
            topics[channel], at = string(body + 4)
            _, at = string(at)
            end = at + 4 + struct.unpack_from('<I', data, at)[0]
            at, pairs = at + 4, []
            while at < end:
                key, at = string(at)
                value, at = string(at)
                pairs.append((key, value))
            metadata[topics[channel]] = dict(pairs)
        elif opcode == 0x05:  # Message: channel, sequence, log time, publish time, data
            channel, _, log_time, _ = struct.unpack_from('<HIQQ', data, body)
            out.setdefault(topics[channel], []).append(
                (log_time, data[body + 22:body + length]))
        assert opcode != 0x06, 'a chunk: the export writes none'
        pos = body + length
    return out


def check_scene(frames: list[tuple[int, bytes]], runs: dict[int, dict]) -> None:
    """A trial's scene: each frame's carriages at its sample of one trial's series."""
    from rclpy.serialization import deserialize_message
    from visualization_msgs.msg import MarkerArray
    decoded = [(stamp, {(m.ns, m.id): m for m in deserialize_message(p, MarkerArray).markers})
               for stamp, p in frames]
    number = next((n for n, series in runs.items() if all(
        m[('carriage', 0)].pose.position.x == series['pos_x1'][stamp // 10**6]
        and m[('carriage', 1)].pose.position.x == series['pos_x2'][stamp // 10**6]
        for stamp, m in decoded)), None)
    assert number is not None, "a scene that is no trial's series"
    # The path holds every frame up to this one (frames may have been dropped on the way).
    order = frame_samples(len(runs[number]['k']), 1e-3).tolist()
    assert [len(m[('path', 0)].points) for _, m in decoded] == \
        [order.index(stamp // 10**6) + 1 for stamp, _ in decoded]


def check_export(run_dir: Path, trials: int) -> None:
    """The exported trials hold their bag's messages and the two derived channels."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from gantry_experiments.live.export import main as export_main
    assert export_main([str(run_dir)]) == 0
    summary = results.load_summary(run_dir)
    for trial in range(1, trials + 1):
        channels: dict[str, dict] = {}
        messages = mcap_messages(run_dir / 'foxglove' / f'trial_{trial:04d}.mcap', channels)
        # What effort holds: A on the commands, N on the states; in the bag and the export.
        bag = run_dir / results.BAGS_DIR / results.bag_name(trial)
        bag_info = yaml.safe_load((bag / 'metadata.yaml')
                                  .read_text())['rosbag2_bagfile_information']
        for topic, meaning in api.EFFORT_MEANING.items():
            assert bag_info['custom_data'][f'{topic}.effort'] == meaning
            assert channels[topic] == {'effort': meaning}
        assert api.EFFORT_MEANING[api.COMMAND].startswith('A: the motor current')
        series = read_series(run_dir / results.SERIES_DIR / results.series_file_name(trial))
        states = messages[api.JOINT_STATES]
        assert [deserialize_message(p, JointState).position[0] for _, p in states] == \
            series['pos_x1'].tolist()
        assert len(messages[api.REFERENCE]) == SAMPLES
        derived = json.loads(messages[LIVE_TRIAL][0][1])
        assert derived['u_x2'] == series['x2_u'].tolist()
        assert np.isclose(np.sqrt(np.mean(np.square(derived['e_d']))),
                          summary['iterations'][trial - 1]['rmse'], rtol=1e-12)
        rows = [json.loads(p) for _, p in messages[LIVE_TABLE2]]
        assert rows == metrics(summary)[:trial]
        scene = messages[SCENE]
        assert [stamp for stamp, _ in scene] == [k * 10**6 for k in (*range(0, SAMPLES, 10),
                                                                     SAMPLES - 1)]
        check_scene(scene, {trial: series})
