"""
Tests of the trial bags: write with rclpy-serialized messages, read back bit for bit.

Messages are built and serialized with rclpy (as the nodes do), written with TrialBagWriter
in both storages, and checked against the originals: through ilc_manager.bag_writer and
gantry_experiments.bags.read (rosbags), and
through rclpy's own deserializer on the raw stored bytes (as ``ros2 bag play`` subscribers
would see them). The metadata is checked against what the installed Jazzy interface packages
declare (type hashes, message definitions) and what rclpy accepts as QoS policies.
"""

from __future__ import annotations

import ast
import csv
import hashlib
import io
import json
import math
import os
import random
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSLivelinessPolicy
from rclpy.qos import QoSReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from gantry_experiments.cli import bag as bag_cli
from gantry_experiments.bags.read import bag_info, export_csv, EXPORTERS, read_topic
from ilc_manager.bag_writer import (BagError, canonical_cdr, IncompleteBagError, partial_path,
                                    TrialBagWriter)

STORAGES = ['mcap', 'sqlite3']
SUFFIX = {'mcap': '.mcap', 'sqlite3': '.db3'}
JS, CLOCK, STATUS, DIAG = '/joint_states', '/clock', '/trial/status', '/trial/diagnostic'
TYPES = {
    JS: 'sensor_msgs/msg/JointState',
    CLOCK: 'rosgraph_msgs/msg/Clock',
    STATUS: 'std_msgs/msg/String',
    DIAG: 'diagnostic_msgs/msg/DiagnosticStatus',
}
QOS = {JS: 'reliable', CLOCK: 'reliable', STATUS: 'transient_local', DIAG: 'reliable'}
# Doubles that a lossy path (text, float32, rounding) would change: subnormals, -0.0, the
# extremes, non-terminating binary fractions, infinities and NaN.
SPECIAL = [0.1, -0.0, 5e-324, 1.0 / 3.0, -1.7976931348623157e308, math.pi, math.inf,
           -math.inf, 2.2250738585072014e-308, math.nan, 1e-300, -123456.789]
RECEIVE_LAG = 437_001  # ns between a message's own stamp and its bag stamp


def ns(time: Time) -> int:
    """Return a builtin_interfaces/Time in nanoseconds."""
    return time.sec * 1_000_000_000 + time.nanosec


def joint_states() -> list[JointState]:
    """Return JointState messages with special and random values; one lacks efforts."""
    rng = random.Random(20240523)
    messages = []
    for k in range(4):
        msg = JointState()
        msg.header.stamp.sec = 1_700_000_000 + k
        msg.header.stamp.nanosec = 999_999_999 - 250_000_000 * k
        msg.header.frame_id = 'gantry' if k % 2 else ''
        names = ['x1', 'x2', 'y'] if k < 3 else ['y', 'x1']  # a subset, in another order
        msg.name = names
        msg.position = [SPECIAL[(3 * k + i) % len(SPECIAL)] for i in range(len(names))]
        msg.velocity = [rng.uniform(-1e-3, 1e-3) for _ in names]
        msg.effort = [] if k == 2 else [rng.gauss(0.0, 10.0) for _ in names]
        messages.append(msg)
    return messages


def write_trial_bag(path: Path, storage: str) -> dict[str, list[tuple[int, object]]]:
    """Write a bag of the four supported types; return {topic: [(bag stamp, message)]}."""
    states = joint_states()
    # The bag (receive) stamps lag the message stamps, so the two cannot be confused.
    expected: dict[str, list[tuple[int, object]]] = {
        JS: [(ns(m.header.stamp) + RECEIVE_LAG, m) for m in states],
        CLOCK: [(ns(m.header.stamp) + 2 * RECEIVE_LAG, Clock(clock=m.header.stamp))
                for m in states],
    }
    start = expected[JS][0][0]
    texts = ['trial 1 started', 'comma, "quotes"\nand a new line \u2713', '']
    expected[STATUS] = [(start + 7 + i, String(data=text)) for i, text in enumerate(texts)]
    expected[DIAG] = [
        (start + 11, DiagnosticStatus(level=DiagnosticStatus.OK, name='ilc/trial 1',
                                      message='converging', values=[
                                          KeyValue(key='rmse', value=repr(1.601e-03)),
                                          KeyValue(key='maxae', value=repr(3.276e-03))])),
        (start + 2_500_000_013, DiagnosticStatus(
            level=DiagnosticStatus.WARN, name='ilc/trial 2', message='tv_u grows',
            hardware_id='gantry', values=[KeyValue(key='rmse', value='3.288e-04'),
                                          KeyValue(key='tv_u', value='12.5')])),
    ]
    with TrialBagWriter(path, storage=storage) as bag:
        for topic, msgtype in TYPES.items():
            bag.add_topic(topic, msgtype, qos=QOS[topic])
        bag.note(f'{JS}.effort', 'N: a force')
        # Interleave the topics in time order, as a recorder would receive them.
        events = sorted((stamp, topic, i) for topic, items in expected.items()
                        for i, (stamp, _) in enumerate(items))
        for stamp, topic, i in events:
            bag.write(topic, stamp, serialize_message(expected[topic][i][1]))
        assert bag.message_counts == {t: len(v) for t, v in expected.items()}
    return expected


@pytest.fixture(params=STORAGES)
def trial_bag(request, tmp_path):
    """Return (path, storage, expected) of a freshly written bag."""
    path = tmp_path / 'bags' / 'trial_0001'
    return path, request.param, write_trial_bag(path, request.param)


def bits(values) -> bytes:
    """Return the IEEE-754 bytes of a sequence of doubles."""
    return np.asarray(values, dtype='<f8').tobytes()


def assert_same_message(topic: str, got, want) -> None:
    """Assert a read-back message (rosbags or rclpy object) equals the original, bit exact."""
    if topic == JS:
        assert ns(got.header.stamp) == ns(want.header.stamp)
        assert got.header.frame_id == want.header.frame_id
        assert list(got.name) == list(want.name)
        for field in ('position', 'velocity', 'effort'):
            assert bits(getattr(got, field)) == bits(getattr(want, field)), field
    elif topic == CLOCK:
        assert ns(got.clock) == ns(want.clock)
    elif topic == STATUS:
        assert got.data == want.data
    else:
        level = got.level if isinstance(got.level, int) else ord(got.level)
        assert level == ord(want.level)
        assert (got.name, got.message, got.hardware_id) == (
            want.name, want.message, want.hardware_id)
        assert [(kv.key, kv.value) for kv in got.values] == [
            (kv.key, kv.value) for kv in want.values]


def installed(msgtype: str, suffix: str) -> Path:
    """Return a file of the installed Jazzy interface package of msgtype, or skip."""
    package, _, name = msgtype.split('/')
    path = Path(sys.prefix, 'share', package, 'msg', name + suffix)
    if not path.is_file():
        pytest.skip(f'{path} is not installed')
    return path


def test_round_trip_is_bit_exact(trial_bag):
    """Every stamp and field read back with read_topic equals what was serialized."""
    path, _, expected = trial_bag
    for topic, items in expected.items():
        got = read_topic(path, topic)
        assert [stamp for stamp, _ in got] == [stamp for stamp, _ in items]
        for (_, message), (_, original) in zip(got, items):
            assert_same_message(topic, message, original)


def test_stored_bytes_are_canonical_and_rclpy_reads_them(trial_bag):
    """The stored CDR is canonical and rclpy (Fast-CDR) deserializes it to the original."""
    path, _, expected = trial_bag
    classes = {JS: JointState, CLOCK: Clock, STATUS: String, DIAG: DiagnosticStatus}
    with Reader(path) as reader:
        for topic, items in expected.items():
            connections = [c for c in reader.connections if c.topic == topic]
            raws = [raw for _, _, raw in reader.messages(connections=connections)]
            assert len(raws) == len(items)
            for raw, (_, original) in zip(raws, items):
                assert raw[:4] == b'\x00\x01\x00\x00'
                assert bytes(raw) == canonical_cdr(TYPES[topic], serialize_message(original))
                assert_same_message(topic, deserialize_message(bytes(raw), classes[topic]),
                                    original)


def test_trailing_bytes_and_padding_do_not_reach_the_bag(tmp_path):
    """Bytes past the message (rmw_fastrtps over-sizes its buffer) are dropped."""
    msg = joint_states()[0]
    cdr = serialize_message(msg)
    exact = canonical_cdr('sensor_msgs/msg/JointState', cdr)
    assert len(exact) <= len(cdr)
    path = tmp_path / 'padded'
    with TrialBagWriter(path) as bag:
        bag.add_topic(JS, 'sensor_msgs/msg/JointState')
        bag.write(JS, 1, cdr)
        bag.write(JS, 2, cdr + b'\xaa' * 8)
        bag.write(JS, 3, bytearray(cdr) + b'\x55' * 3)
    with Reader(path) as reader:
        stored = [bytes(raw) for _, _, raw in reader.messages()]
    assert stored == [exact] * 3
    for _, message in read_topic(path, JS):
        assert_same_message(JS, message, msg)


@pytest.mark.parametrize('storage', STORAGES)
def test_the_graph_bags_record_the_qos_the_publishers_offer(tmp_path, storage):
    """Each topic's offered QoS is its publisher's profile: depth 2000 samples, latched 1."""
    from gantry_common import interface as api
    from gantry_common.qos import SAMPLE_DEPTH, latched_qos, sample_qos
    from ilc_manager.graph_backend import BAG_TOPICS
    path = tmp_path / 'graph_bag'
    with TrialBagWriter(path, storage) as bag:
        for topic, msgtype, qos in BAG_TOPICS:
            bag.add_topic(topic, msgtype, qos)
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    recorded = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles'][0]
                for t in info['topics_with_message_count']}
    publishers = {topic: qos for topic, _, qos in BAG_TOPICS}
    assert set(recorded) == set(publishers)
    for topic, profile in publishers.items():
        offered = recorded[topic]
        assert (offered['depth'],
                QoSHistoryPolicy.get_from_short_key(offered['history']),
                QoSReliabilityPolicy.get_from_short_key(offered['reliability']),
                QoSDurabilityPolicy.get_from_short_key(offered['durability'])) == (
            profile.depth, profile.history, profile.reliability, profile.durability), topic
    # The nodes publish the samples and the latched topics with these very profiles.
    assert publishers[api.JOINT_STATES] == sample_qos() and SAMPLE_DEPTH == 2000
    assert recorded[api.JOINT_STATES]['depth'] == SAMPLE_DEPTH
    assert publishers[api.TRIAL_STATUS] == latched_qos()


def test_metadata_yaml(trial_bag):
    """metadata.yaml: version 9, storage id, counts, times, type hashes and QoS as Jazzy reads."""
    path, storage, expected = trial_bag
    assert not partial_path(path).exists()
    assert sorted(p.name for p in path.iterdir()) == sorted(
        ['metadata.yaml', path.name + SUFFIX[storage]])
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == storage
    assert info['relative_file_paths'] == [path.name + SUFFIX[storage]]
    stamps = [stamp for items in expected.values() for stamp, _ in items]
    assert info['message_count'] == len(stamps)
    assert info['starting_time']['nanoseconds_since_epoch'] == min(stamps)
    assert info['duration']['nanoseconds'] == max(stamps) - min(stamps)
    assert info['files'][0]['message_count'] == len(stamps)
    assert info['custom_data'] == {f'{JS}.effort': 'N: a force'}  # the bag's conventions
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert set(topics) == set(expected)
    for name, entry in topics.items():
        meta = entry['topic_metadata']
        assert entry['message_count'] == len(expected[name])
        assert meta['type'] == TYPES[name]
        assert meta['serialization_format'] == 'cdr'
        hashes = json.loads(installed(TYPES[name], '.json').read_text())['type_hashes']
        assert meta['type_description_hash'] == next(
            h['hash_string'] for h in hashes if h['type_name'] == TYPES[name])
        (profile,) = meta['offered_qos_profiles']  # version 9: a YAML list, names not ints
        # Each policy must be a name rmw (and so rosbag2 and rclpy) parses.
        assert QoSHistoryPolicy.get_from_short_key(profile['history']) == \
            QoSHistoryPolicy.KEEP_LAST
        assert QoSReliabilityPolicy.get_from_short_key(profile['reliability']) == \
            QoSReliabilityPolicy.RELIABLE
        durability = QoSDurabilityPolicy.get_from_short_key(profile['durability'])
        assert durability == (QoSDurabilityPolicy.TRANSIENT_LOCAL if QOS[name] ==
                              'transient_local' else QoSDurabilityPolicy.VOLATILE)
        QoSLivelinessPolicy.get_from_short_key(profile['liveliness'])
        assert profile['depth'] >= 1
        for key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
            assert set(profile[key]) == {'sec', 'nsec'}
        assert profile['avoid_ros_namespace_conventions'] is False


def definition_lines(msg_file: Path) -> list[str]:
    """Return the field lines of a .msg file, without comments."""
    lines = (line.split('#', 1)[0].strip() for line in msg_file.read_text().splitlines())
    return [line for line in lines if line]


def test_message_definitions_are_recorded(trial_bag):
    """The full JointState definition (with Header and Time) is in the bag's storage."""
    path, storage, _ = trial_bag
    msgtype = 'sensor_msgs/msg/JointState'
    with Reader(path) as reader:
        (connection,) = [c for c in reader.connections if c.msgtype == msgtype]
        msgdef = connection.msgdef.data
    fields = definition_lines(installed(msgtype, '.msg'))
    assert fields and all(line in msgdef.splitlines() for line in fields)
    assert 'MSG: std_msgs/Header' in msgdef and 'MSG: builtin_interfaces/Time' in msgdef
    storage_file = path / (path.name + SUFFIX[storage])
    if storage == 'sqlite3':
        with sqlite3.connect(f'file:{storage_file}?mode=ro', uri=True) as db:
            rows = db.execute(
                'SELECT encoding, encoded_message_definition, type_description_hash '
                'FROM message_definitions WHERE topic_type = ?', (msgtype,)).fetchall()
        assert len(rows) == 1
        encoding, text, digest = rows[0]
        assert encoding == 'ros2msg' and text == msgdef and digest == connection.digest
    else:  # the mcap Schema record holds the name, 'ros2msg' and the text verbatim
        data = storage_file.read_bytes()
        assert msgtype.encode() in data and b'ros2msg' in data
        assert msgdef.encode() in data


def test_bag_info(trial_bag):
    """bag_info: storage id, topics with types and counts, first and last stamp, duration."""
    path, storage, expected = trial_bag
    info = bag_info(path)
    stamps = [stamp for items in expected.values() for stamp, _ in items]
    assert info['storage_id'] == storage
    assert info['version'] == 9
    assert info['message_count'] == len(stamps)
    assert (info['start_ns'], info['end_ns']) == (min(stamps), max(stamps))
    assert info['duration_ns'] == max(stamps) - min(stamps)
    assert info['topics'] == {t: {'type': TYPES[t], 'count': len(v)}
                              for t, v in expected.items()}


def export_rows(path: Path, topic: str) -> list[list[str]]:
    """Export a topic to an in-memory CSV and parse it back."""
    buffer = io.StringIO()
    rows = export_csv(path, topic, buffer)
    table = list(csv.reader(io.StringIO(buffer.getvalue())))
    assert rows == len(table) - 1
    return table


def test_export_joint_states(trial_bag):
    """JointState: stamp_ns, then <name>.position/velocity/effort per joint, repr floats."""
    path, _, expected = trial_bag
    table = export_rows(path, JS)
    names = ['x1', 'x2', 'y']  # first appearance order
    assert table[0] == ['stamp_ns'] + [f'{n}.{f}' for n in names
                                       for f in ('position', 'velocity', 'effort')]
    assert len(table) == 1 + len(expected[JS])
    for row, (_, msg) in zip(table[1:], expected[JS]):
        assert row[0] == str(ns(msg.header.stamp))
        cells = dict(zip(table[0], row))
        for field in ('position', 'velocity', 'effort'):
            values = dict(zip(msg.name, getattr(msg, field)))
            for name in names:
                cell = cells[f'{name}.{field}']
                if name not in values:  # joint absent, or no efforts in this message
                    assert cell == ''
                    continue
                assert cell == repr(values[name])
                if math.isnan(values[name]):
                    assert math.isnan(float(cell))
                else:
                    assert bits([float(cell)]) == bits([values[name]])


def test_export_clock_string_diagnostics(trial_bag):
    """Clock: stamp_ns; String: stamp_ns, data; DiagnosticStatus: fixed columns + keys."""
    path, _, expected = trial_bag
    assert export_rows(path, CLOCK) == [['stamp_ns']] + [
        [str(ns(m.clock))] for _, m in expected[CLOCK]]
    assert export_rows(path, STATUS) == [['stamp_ns', 'data']] + [
        [str(stamp), m.data] for stamp, m in expected[STATUS]]
    table = export_rows(path, DIAG)
    assert table[0] == ['stamp_ns', 'level', 'name', 'message', 'rmse', 'maxae', 'tv_u']
    for row, (stamp, m) in zip(table[1:], expected[DIAG]):
        values = {kv.key: kv.value for kv in m.values}
        assert row == [str(stamp), str(ord(m.level)), m.name, m.message] + [
            values.get(key, '') for key in table[0][4:]]
    assert len(table) == 1 + len(expected[DIAG])


def test_export_to_file_and_unsupported_type(tmp_path):
    """A CSV file is written once (never overwritten); other types name the supported ones."""
    path = tmp_path / 'twist'
    with TrialBagWriter(path, storage='sqlite3') as bag:
        bag.add_topic('/cmd', 'geometry_msgs/msg/Twist')
        bag.add_topic(STATUS, 'std_msgs/msg/String', qos='transient_local')
        bag.write('/cmd', 5, serialize_message(Twist()))
        bag.write(STATUS, 6, serialize_message(String(data='a,b')))
    with pytest.raises(BagError) as error:
        export_csv(path, '/cmd', io.StringIO())
    assert 'geometry_msgs/msg/Twist' in str(error.value)
    assert all(msgtype in str(error.value) for msgtype in EXPORTERS)
    out = tmp_path / 'status.csv'
    assert export_csv(path, STATUS, out) == 1
    assert list(csv.reader(out.open(newline=''))) == [['stamp_ns', 'data'], ['6', 'a,b']]
    with pytest.raises(BagError, match='exists already'):
        export_csv(path, STATUS, out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['status.csv', 'twist']
    with pytest.raises(BagError, match="no topic '/nope'.*/cmd"):
        read_topic(path, '/nope')


def tree_digest(folder: Path) -> dict[str, str]:
    """Return the SHA-256 of every file below a folder."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob('*')) if p.is_file()}


@pytest.mark.parametrize('storage', STORAGES)
def test_interrupted_writer_leaves_only_partial(tmp_path, storage, capsys):
    """An exception in the with block leaves <path>.partial only, refused by every reader."""
    done = tmp_path / 'trial_0001'
    expected = write_trial_bag(done, storage)
    before = tree_digest(done)
    crashed = tmp_path / 'trial_0002'
    with pytest.raises(RuntimeError, match='simulated crash'):
        with TrialBagWriter(crashed, storage=storage) as bag:
            bag.add_topic(JS, 'sensor_msgs/msg/JointState')
            for stamp, msg in expected[JS]:
                bag.write(JS, stamp, serialize_message(msg))
            raise RuntimeError('simulated crash')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['trial_0001', 'trial_0002.partial']
    assert not list(partial_path(crashed).rglob('metadata.yaml'))
    assert tree_digest(done) == before  # the earlier bag is untouched and still reads
    assert bag_info(done)['message_count'] == sum(len(v) for v in expected.values())
    for target in (crashed, partial_path(crashed), partial_path(crashed) / crashed.name):
        with pytest.raises(IncompleteBagError, match='incomplete'):
            bag_info(target)
        with pytest.raises(IncompleteBagError):
            read_topic(target, JS)
        capsys.readouterr()
        assert bag_cli.main(['info', str(target)]) == 2
        assert bag_cli.main(['export', str(target), JS]) == 2
        captured = capsys.readouterr()
        assert captured.out == ''
        assert captured.err.count('gantry-bag: error:') == 2
        assert 'incomplete' in captured.err and '.partial' in captured.err
    with pytest.raises(BagError, match='incomplete bag of an interrupted run'):
        TrialBagWriter(crashed, storage=storage)


def test_writer_refuses_bad_use(tmp_path):
    """Existing paths, unknown options, types and topics, and non-CDR data are refused."""
    existing = tmp_path / 'existing'
    existing.mkdir()
    with pytest.raises(BagError, match='exists already'):
        TrialBagWriter(existing)
    with pytest.raises(ValueError, match="'rosbag'.*mcap.*sqlite3"):
        TrialBagWriter(tmp_path / 'a', storage='rosbag')
    with pytest.raises(ValueError, match='partial'):
        TrialBagWriter(tmp_path / 'b.partial')
    writer = TrialBagWriter(tmp_path / 'c')
    with pytest.raises(BagError, match='not open'):
        writer.add_topic(JS, 'sensor_msgs/msg/JointState')
    with writer as bag:
        with pytest.raises(ValueError, match="'best_effort'.*reliable.*transient_local"):
            bag.add_topic(JS, 'sensor_msgs/msg/JointState', qos='best_effort')
        with pytest.raises(ValueError, match='not a ROS 2 Jazzy message type'):
            bag.add_topic(JS, 'sensor_msgs/JointState')
        bag.add_topic(JS, 'sensor_msgs/msg/JointState')
        with pytest.raises(ValueError, match='added already'):
            bag.add_topic(JS, 'sensor_msgs/msg/JointState')
        cdr = serialize_message(joint_states()[0])
        with pytest.raises(ValueError, match='not added'):
            bag.write('/other', 1, cdr)
        with pytest.raises(ValueError, match='encapsulation header'):
            bag.write(JS, 1, b'\x07' + cdr[1:])
        with pytest.raises(ValueError, match='not a serialized sensor_msgs/msg/JointState'):
            bag.write(JS, 1, cdr[:30])
        for stamp in (-1, 2**63, 1.5, True):
            with pytest.raises(ValueError, match='stamp_ns'):
                bag.write(JS, stamp, cdr)
        bag.write(JS, 1, cdr)
        assert bag.message_counts == {JS: 1}
    with pytest.raises(BagError, match='closed'):
        writer.write(JS, 2, cdr)
    assert read_topic(tmp_path / 'c', JS)[0][0] == 1
    with pytest.raises(BagError, match='no such bag'):
        bag_info(tmp_path / 'missing')


def test_cli_info_and_export(trial_bag, capsys, tmp_path):
    """gantry-bag info prints topics, types, counts, duration, storage; export writes CSV."""
    path, storage, expected = trial_bag
    assert bag_cli.main(['info', str(path)]) == 0
    out = capsys.readouterr().out
    stamps = [stamp for items in expected.values() for stamp, _ in items]
    duration = max(stamps) - min(stamps)
    assert f'Storage id:   {storage}\n' in out
    assert f'{bag_cli.format_ns(duration)} ({duration} ns)' in out
    assert f'Messages:     {len(stamps)}\n' in out
    for topic, items in expected.items():
        line = next(line for line in out.splitlines() if line.split()[:1] == [topic])
        assert line.split() == [topic, TYPES[topic], str(len(items)), 'msgs']

    assert bag_cli.main(['export', str(path), JS]) == 0
    reference = io.StringIO()
    export_csv(path, JS, reference)
    assert capsys.readouterr().out == reference.getvalue()

    out_file = tmp_path / 'js.csv'
    assert bag_cli.main(['export', str(path), JS, '--out', str(out_file)]) == 0
    assert out_file.read_text() == reference.getvalue()
    assert out_file.stat().st_mode & 0o777 == 0o600  # as every file the tools write
    assert f'{len(expected[JS])} rows' in capsys.readouterr().err
    assert bag_cli.main(['export', str(path), JS, '--out', str(out_file)]) == 2
    assert 'exists already' in capsys.readouterr().err

    assert bag_cli.main(['export', str(path), '/nope']) == 2
    err = capsys.readouterr().err
    assert "no topic '/nope'" in err and all(topic in err for topic in expected)
    assert bag_cli.main(['info', str(tmp_path / 'missing')]) == 2
    assert 'no such bag' in capsys.readouterr().err
    assert bag_cli.main(['--help']) == 0
    assert 'no ROS install' in capsys.readouterr().out
    assert bag_cli.main(['info']) == 2


def test_bag_module_is_ros_free():
    """bag.py imports only rosbags, numpy and the standard library; importing it loads no rclpy."""
    import ilc_manager.bag_writer as bag_module
    tree = ast.parse(Path(bag_module.__file__).read_text())
    imported = {alias.name.split('.')[0] for node in ast.walk(tree)
                if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module.split('.')[0] for node in ast.walk(tree)
                 if isinstance(node, ast.ImportFrom) and node.module}
    allowed = set(sys.stdlib_module_names) | {'rosbags', 'numpy', '__future__'}
    assert imported and imported <= allowed, imported - allowed
    probe = ('import sys, ilc_manager.bag_writer, gantry_experiments.bags.read, '
             'gantry_experiments.cli.bag; '
             "print(sorted(m for m in sys.modules if m.split('.')[0] in "
             "{'rclpy', 'rosidl_runtime_py', 'sensor_msgs', 'std_msgs', 'rpyutils'}))")
    result = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                            check=True)
    assert result.stdout.strip() == '[]'


@pytest.mark.parametrize('storage', STORAGES)
def test_gantry_types_are_written_read_and_exported(tmp_path, storage):
    """AxisDiagnostics and TrialStatus: in the bag with their definitions, back, and as CSV."""
    from gantry_common.interface import DIAGNOSTIC_FIELDS
    from gantry_common.messages import status_to_message
    from gantry_common.sample_messages import AXIS_DIAGNOSTICS, encode_axis_diagnostics
    from gantry_common.status import TrialStatus
    from ilc_manager.bag_writer import typestore
    path = tmp_path / 'typed'
    diagnostics = [(k * 1_000_000, [SPECIAL[(k + i) % len(SPECIAL)]
                                    for i in range(len(DIAGNOSTIC_FIELDS))]) for k in range(4)]
    statuses = [TrialStatus(state='running', trial=3, attempt=2, samples_done=7,
                            instance='p1', rejected={'conflict': 2}, reason=''),
                TrialStatus(state='aborted', trial=3, attempt=2, samples_done=9,
                            instance='p1', rejected={'non_finite': 1, 'conflict': 2},
                            redelivered_commands=4, reason='command rejected, a, b')]
    with TrialBagWriter(path, storage=storage) as bag:
        bag.add_topic('/x1/diagnostics', AXIS_DIAGNOSTICS)
        bag.add_topic('/trial_status', 'gantry_interfaces/msg/TrialStatus', 'transient_local')
        for stamp, values in diagnostics:
            bag.write('/x1/diagnostics', stamp, encode_axis_diagnostics(stamp, 'x1', values))
        for k, status in enumerate(statuses):
            bag.write('/trial_status', 10_000_000 + k,
                      serialize_message(status_to_message(status, 5_000_000 + k)))
    store = typestore()
    with Reader(path) as reader:
        connections = {c.topic: c for c in reader.connections}
    for topic, msgtype in (('/x1/diagnostics', AXIS_DIAGNOSTICS),
                           ('/trial_status', 'gantry_interfaces/msg/TrialStatus')):
        assert connections[topic].msgtype == msgtype
        assert connections[topic].digest == store.hash_rihs01(msgtype)
        assert connections[topic].msgdef.data == store.generate_msgdef(msgtype,
                                                                        ros_version=2)[0]
    read = [m for _, m in read_topic(path, '/x1/diagnostics')]
    assert [bits([getattr(m, f) for f in DIAGNOSTIC_FIELDS]) for m in read] == \
        [bits(values) for _, values in diagnostics]
    table = export_rows(path, '/x1/diagnostics')
    assert table[0] == ['stamp_ns', 'axis', *DIAGNOSTIC_FIELDS]
    assert [row[:2] for row in table[1:]] == [[str(s), 'x1'] for s, _ in diagnostics]
    assert [row[2:] for row in table[1:]] == [[repr(v) for v in values]
                                              for _, values in diagnostics]
    table = export_rows(path, '/trial_status')
    header = table[0]
    assert header[:8] == ['stamp_ns', 'state', 'trial', 'attempt', 'instance', 'samples_done',
                          'reason', 'redelivered_commands']
    assert header[8:10] == ['rejected.conflict', 'rejected.non_finite']
    rows = [dict(zip(header, row)) for row in table[1:]]
    assert [r['state'] for r in rows] == ['running', 'aborted']
    assert [r['stamp_ns'] for r in rows] == ['5000000', '5000001']
    assert [(r['rejected.conflict'], r['rejected.non_finite']) for r in rows] == \
        [('2', '0'), ('2', '1')]
    assert rows[1]['reason'] == 'command rejected, a, b' and rows[1]['samples_done'] == '9'
    assert rows[0]['wall.mode'] == 'lockstep' and rows[0]['wall.samples'] == '7'


def write_command_bag(path: Path, samples: int = 3) -> None:
    """Write /gantry/command as the graph does: one JointState per axis and sample."""
    with TrialBagWriter(path, storage='mcap') as bag:
        bag.add_topic('/gantry/command', 'sensor_msgs/msg/JointState')
        for k in range(samples):
            for j, axis in enumerate(('x1', 'x2', 'y')):
                msg = JointState(name=[axis], effort=[0.5 * k + j])
                msg.header.stamp.nanosec = 1_000_000 * k
                bag.write('/gantry/command', 1_000_000 * k + j, serialize_message(msg))
        again = JointState(name=['x1'], effort=[9.0])  # the same axis and stamp again
        again.header.stamp.nanosec = 0
        bag.write('/gantry/command', 5_000_000, serialize_message(again))


def test_the_command_exports_one_row_per_sample_with_a_column_per_axis(tmp_path):
    """Three one-axis messages of a stamp are one row; a repeated axis starts a new row."""
    path = tmp_path / 'trial_0001'
    write_command_bag(path)
    table = export_rows(path, '/gantry/command')
    assert table[0] == ['stamp_ns', 'x1.effort', 'x2.effort', 'y.effort']  # no empty columns
    assert table[1:] == [['0', '0.0', '1.0', '2.0'], ['1000000', '0.5', '1.5', '2.5'],
                         ['2000000', '1.0', '2.0', '3.0'], ['0', '9.0', '', '']]


def test_info_on_a_folder_of_bags_lists_them_and_export_names_one(tmp_path, capsys):
    """bags/ is not a bag: info lists its bags, export names the bag to give instead."""
    for name in ('trial_0001', 'trial_0002'):
        write_command_bag(tmp_path / 'bags' / name, samples=1)
    folder = tmp_path / 'bags'
    assert bag_cli.main(['info', str(folder)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == (f'Folder:       {folder} (2 bags; gantry-bag info '
                      f'{folder / "trial_0001"} for one)')
    assert out[1:] == ['  trial_0001  4 msgs, 1 topics, 0.005000000 s',
                       '  trial_0002  4 msgs, 1 topics, 0.005000000 s']
    assert bag_cli.main(['export', str(folder), '/gantry/command']) == 2
    assert capsys.readouterr().err == (
        f'gantry-bag: error: {folder}: a folder of 2 bags, not a bag; name one: '
        f'{folder / "trial_0001"} ... trial_0002\n')


def test_a_closed_pipe_ends_the_export_quietly(tmp_path):
    """gantry-bag export ... | head: no traceback when the reader has gone (status 141)."""
    path = tmp_path / 'trial_0001'
    write_command_bag(path)
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before the first row is written
    done = subprocess.run([sys.executable, '-m', 'gantry_experiments.cli.bag', 'export',
                           str(path), '/gantry/command'], stdout=write_end,
                          stderr=subprocess.PIPE, text=True, timeout=120)
    os.close(write_end)
    assert done.stderr == '' and done.returncode == 141


def test_the_export_help_names_the_bags_own_topics_and_types(capsys):
    """gantry-bag export --help: every topic a trial bag holds, with its type; examples too."""
    from gantry_common import interface as api
    from ilc_manager.graph_backend import BAG_TOPICS
    with pytest.raises(SystemExit):
        bag_cli.build_parser().parse_args(['export', '--help'])
    text = ' '.join(capsys.readouterr().out.split())
    for topic, msgtype, _ in BAG_TOPICS:
        shown = topic.replace('/x1/', '/<axis>/').replace('/x2/', '/<axis>/').replace(
            '/y/', '/<axis>/')
        assert shown in text, topic
        assert msgtype in text, msgtype
    assert '/joint_states' not in text.replace(api.JOINT_STATES, '')
    assert all(word.startswith(('/gantry/', '/clock')) for word in bag_cli.__doc__.split()
               if word.startswith('/'))
