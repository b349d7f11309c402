"""
Property-based tests of the hand-written CDR codec in gantry_common.cdr.

The reference is ``rclpy.serialization``: every message the codec writes must deserialize
with rclpy to the same fields, and every message rclpy writes must decode to the same
fields. rclpy leaves garbage in padding bytes and appends trailing bytes, so bytes are
never compared against rclpy's output; decoded fields are, doubles by their bit patterns.
"""

from array import array
import struct

from builtin_interfaces.msg import Time
from hypothesis import assume, given, HealthCheck, settings
import hypothesis.strategies as st
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from gantry_common.cdr import (
    CdrError, decode_joint_state, encode_clock, encode_joint_state, ENCAPSULATION,
    JointStateLayout)

SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
FEW = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

NS = 1_000_000_000

# Strategies ---------------------------------------------------------------------------

TEXT = st.text(st.characters(exclude_characters='\x00', exclude_categories=('Cs',)),
               max_size=12)
NAMES = st.lists(TEXT, max_size=5)
# Every double: hypothesis' floats (with nan, inf, -0.0, subnormals) and raw 64-bit patterns,
# which cover NaN payloads, signalling NaNs and negative NaNs.
DOUBLE = st.one_of(
    st.floats(width=64),
    st.integers(0, 2 ** 64 - 1).map(lambda bits: struct.unpack('<d', struct.pack('<Q', bits))[0]),
    st.sampled_from([0.0, -0.0, float('inf'), float('-inf'), float('nan')]))
DOUBLES = st.lists(DOUBLE, max_size=8)
SEC = st.integers(0, 2 ** 31 - 1)
NANOSEC = st.integers(0, NS - 1)


def bits(values):
    """
    Return the IEEE-754 bit patterns of a sequence of doubles (so NaN equals NaN).
    """
    values = list(values)
    return struct.unpack(f'<{len(values)}Q', struct.pack(f'<{len(values)}d', *values))


def make_msg(sec, nanosec, frame_id, names, position, velocity, effort):
    """
    Return an rclpy JointState with these fields (arrays as array('d'), bits untouched).
    """
    msg = JointState()
    msg.header.stamp = Time(sec=sec, nanosec=nanosec)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position = array('d', position)
    msg.velocity = array('d', velocity)
    msg.effort = array('d', effort)
    return msg


def assert_msg_fields(msg, sec, nanosec, frame_id, names, position, velocity, effort):
    """
    Assert that an rclpy JointState holds exactly these fields.
    """
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (sec, nanosec)
    assert msg.header.frame_id == frame_id
    assert list(msg.name) == list(names)
    assert bits(msg.position) == bits(position)
    assert bits(msg.velocity) == bits(velocity)
    assert bits(msg.effort) == bits(effort)


def assert_decoded(decoded, stamp_ns, names, position, velocity, effort):
    """
    Assert that a decode_joint_state result holds exactly these fields.
    """
    got_stamp, got_names, got_pos, got_vel, got_eff = decoded
    assert got_stamp == stamp_ns
    assert tuple(got_names) == tuple(names)
    assert bits(got_pos) == bits(position)
    assert bits(got_vel) == bits(velocity)
    assert bits(got_eff) == bits(effort)


@st.composite
def joint_states(draw, frame_ids=TEXT):
    """
    Draw the fields of an arbitrary JointState.
    """
    return (draw(SEC), draw(NANOSEC), draw(frame_ids), draw(NAMES), draw(DOUBLES),
            draw(DOUBLES), draw(DOUBLES))


@st.composite
def shaped(draw):
    """
    Draw a JointStateLayout shape and a stamp plus arrays of exactly that shape.
    """
    names = draw(NAMES)
    lengths = [draw(st.integers(0, 5)) for _ in range(3)]
    arrays = [draw(st.lists(DOUBLE, min_size=n, max_size=n)) for n in lengths]
    return names, lengths, draw(SEC), draw(NANOSEC), arrays


# (a) encode_joint_state -> rclpy --------------------------------------------------------

@SETTINGS
@given(joint_states())
def test_encode_joint_state_deserializes_in_rclpy(fields):
    """
    Bytes from encode_joint_state deserialize with rclpy to the same fields.
    """
    sec, nanosec, frame_id, names, pos, vel, eff = fields
    data = encode_joint_state(sec * NS + nanosec, names, pos, vel, eff, frame_id=frame_id)
    assert data[:4] == b'\x00\x01\x00\x00'
    msg = deserialize_message(data, JointState)
    assert_msg_fields(msg, sec, nanosec, frame_id, names, pos, vel, eff)


def test_encode_joint_state_defaults_are_empty():
    """
    Without arrays or frame_id, the message has empty arrays and an empty frame_id.
    """
    msg = deserialize_message(encode_joint_state(2 * NS + 5, ['a', 'b']), JointState)
    assert_msg_fields(msg, 2, 5, '', ['a', 'b'], [], [], [])


# (b) rclpy -> decode_joint_state --------------------------------------------------------

@SETTINGS
@given(joint_states())
def test_decode_joint_state_reads_rclpy_messages(fields):
    """
    decode_joint_state of rclpy's serialization gives the same fields.
    """
    sec, nanosec, frame_id, names, pos, vel, eff = fields
    data = serialize_message(make_msg(sec, nanosec, frame_id, names, pos, vel, eff))
    assert_decoded(decode_joint_state(data), sec * NS + nanosec, names, pos, vel, eff)


@SETTINGS
@given(joint_states())
def test_decode_joint_state_inverts_encode(fields):
    """
    decode_joint_state(encode_joint_state(...)) gives back the fields, bit for bit.
    """
    sec, nanosec, frame_id, names, pos, vel, eff = fields
    stamp_ns = sec * NS + nanosec
    data = encode_joint_state(stamp_ns, names, pos, vel, eff, frame_id=frame_id)
    assert_decoded(decode_joint_state(data), stamp_ns, names, pos, vel, eff)


# (c) JointStateLayout -----------------------------------------------------------------

@SETTINGS
@given(shaped())
def test_layout_encode_deserializes_in_rclpy(case):
    """
    JointStateLayout.encode gives a JointState with the layout's names and an empty frame_id.
    """
    names, lengths, sec, nanosec, (pos, vel, eff) = case
    layout = JointStateLayout(names, *lengths)
    data = layout.encode(sec * NS + nanosec, pos, vel, eff)
    assert len(data) == layout.size
    msg = deserialize_message(data, JointState)
    assert_msg_fields(msg, sec, nanosec, '', names, pos, vel, eff)
    # The precompiled encoder writes what the general encoder writes (both zero padding).
    assert data == encode_joint_state(sec * NS + nanosec, names, pos, vel, eff)


@SETTINGS
@given(shaped())
def test_layout_decode_reads_rclpy_messages_of_its_shape(case):
    """
    JointStateLayout.decode of rclpy's serialization of a same-shape message gives its fields.
    """
    names, lengths, sec, nanosec, (pos, vel, eff) = case
    layout = JointStateLayout(names, *lengths)
    data = serialize_message(make_msg(sec, nanosec, '', names, pos, vel, eff))
    decoded = layout.decode(data)
    assert decoded is not None
    stamp_ns, got_pos, got_vel, got_eff = decoded
    assert stamp_ns == sec * NS + nanosec
    assert (bits(got_pos), bits(got_vel), bits(got_eff)) == (bits(pos), bits(vel), bits(eff))
    # And its own encoding.
    decoded = layout.decode(layout.encode(sec * NS + nanosec, pos, vel, eff))
    assert decoded is not None
    assert decoded[0] == sec * NS + nanosec
    assert [bits(a) for a in decoded[1:]] == [bits(pos), bits(vel), bits(eff)]


@st.composite
def other_shapes(draw):
    """
    Draw a layout shape plus a message of another shape (names, a length, or a frame_id).
    """
    names, lengths, sec, nanosec, arrays = draw(shaped())
    frame_id = ''
    change = draw(st.sampled_from(['names', 'position', 'velocity', 'effort', 'frame_id']))
    msg_names = list(names)
    if change == 'names':
        msg_names = draw(NAMES.filter(lambda other: other != list(names)))
    elif change == 'frame_id':
        frame_id = draw(TEXT.filter(bool))
    else:
        i = ['position', 'velocity', 'effort'].index(change)
        n = draw(st.integers(0, 6).filter(lambda n: n != lengths[i]))
        arrays[i] = draw(st.lists(DOUBLE, min_size=n, max_size=n))
    return names, lengths, (sec, nanosec, frame_id, msg_names, *arrays)


@SETTINGS
@given(other_shapes())
def test_layout_decode_refuses_other_shapes(case):
    """
    JointStateLayout.decode returns None for a message of another shape, rclpy's or ours.
    """
    names, lengths, fields = case
    layout = JointStateLayout(names, *lengths)
    assert layout.decode(serialize_message(make_msg(*fields))) is None
    sec, nanosec, frame_id, msg_names, pos, vel, eff = fields
    ours = encode_joint_state(sec * NS + nanosec, msg_names, pos, vel, eff, frame_id=frame_id)
    assert layout.decode(ours) is None
    # The general decoder still reads it, so the caller can say what is wrong.
    assert_decoded(decode_joint_state(ours), sec * NS + nanosec, msg_names, pos, vel, eff)


def padding_positions(data):
    """
    Return the byte offsets whose value decode_joint_state ignores (alignment padding).

    Found by experiment: a byte is padding if setting it to 0xff leaves every decoded field
    unchanged. Payload bytes (stamp, lengths, characters, terminators, doubles) all matter.
    """
    reference = decode_joint_state(data)
    out = []
    for i in range(4, len(data)):
        if data[i] == 0xff:
            continue
        corrupt = data[:i] + b'\xff' + data[i + 1:]
        try:
            decoded = decode_joint_state(corrupt)
        except CdrError:
            continue
        if (decoded[:2] == reference[:2]
                and [bits(a) for a in decoded[2:]] == [bits(a) for a in reference[2:]]):
            out.append(i)
    return out


@FEW
@given(shaped())
def test_layout_decode_ignores_garbage_padding(case):
    """
    JointStateLayout.decode reads a buffer whose padding bytes are all 0xff.
    """
    names, lengths, sec, nanosec, (pos, vel, eff) = case
    layout = JointStateLayout(names, *lengths)
    data = bytearray(layout.encode(sec * NS + nanosec, pos, vel, eff))
    pads = padding_positions(bytes(data))
    for i in pads:
        data[i] = 0xff
    decoded = layout.decode(bytes(data))
    assert decoded is not None
    assert decoded[0] == sec * NS + nanosec
    assert [bits(a) for a in decoded[1:]] == [bits(pos), bits(vel), bits(eff)]


def test_layout_garbage_padding_example_has_padding():
    """
    The padding experiment finds the known padding of a hand-checked shape.

    names ['abcd'] with one position, offsets in the buffer: header 0-3, stamp 4-11,
    frame_id length 12-15 and NUL 16 (pad 17-19), name count 20-23, 'abcd' length 24-27 and
    text 28-32 (pad 33-35), position count 36-39 (pad 40-43 to 8 after the header), the
    double 44-51, velocity count 52-55, effort count 56-59.
    """
    data = JointStateLayout(['abcd'], 1).encode(0, [1.5])
    assert len(data) == 60
    assert padding_positions(data) == [17, 18, 19, 33, 34, 35, 40, 41, 42, 43]


def test_layout_decode_refuses_short_buffers_and_bad_header():
    """
    JointStateLayout.decode returns None for truncated buffers and a foreign header.
    """
    layout = JointStateLayout(['x1', 'x2', 'y'], 3, 3)
    data = layout.encode(NS, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
    for end in range(len(data)):
        assert layout.decode(data[:end]) is None
    assert layout.decode(b'\x00\x00\x00\x00' + data[4:]) is None
    assert layout.decode(data) is not None


@FEW
@given(st.binary(max_size=160))
def test_layout_decode_never_raises_on_random_bytes(tail):
    """
    JointStateLayout.decode of arbitrary bytes is None or a 4-tuple, never an exception.
    """
    layout = JointStateLayout(['x1', 'x2', 'y'], 3, 3, 3)
    for data in (tail, ENCAPSULATION + tail):
        decoded = layout.decode(data)
        assert decoded is None or len(decoded) == 4


# (d) encode_clock ---------------------------------------------------------------------

@SETTINGS
@given(SEC, NANOSEC)
def test_encode_clock_deserializes_in_rclpy(sec, nanosec):
    """
    Bytes from encode_clock deserialize with rclpy to the same rosgraph_msgs/Clock.
    """
    msg = deserialize_message(encode_clock(sec * NS + nanosec), Clock)
    assert (msg.clock.sec, msg.clock.nanosec) == (sec, nanosec)


# (e) malformed buffers ----------------------------------------------------------------

def decode_or_error(data):
    """
    Return decode_joint_state(data), or the CdrError it raised; any other error escapes.
    """
    try:
        return decode_joint_state(data)
    except CdrError as exc:
        return exc


@SETTINGS
@given(joint_states())
def test_every_truncation_of_an_exact_buffer_is_a_cdr_error(fields):
    """
    Every strict prefix of an encode_joint_state buffer raises CdrError.
    """
    sec, nanosec, frame_id, names, pos, vel, eff = fields
    data = encode_joint_state(sec * NS + nanosec, names, pos, vel, eff, frame_id=frame_id)
    for end in range(len(data)):
        with pytest.raises(CdrError):
            decode_joint_state(data[:end])


@FEW
@given(joint_states())
def test_truncations_of_rclpy_buffers_decode_fully_or_fail(fields):
    """
    A prefix of rclpy's buffer (which has trailing bytes) gives the fields or CdrError.
    """
    sec, nanosec, frame_id, names, pos, vel, eff = fields
    data = serialize_message(make_msg(sec, nanosec, frame_id, names, pos, vel, eff))
    for end in range(len(data) + 1):
        result = decode_or_error(data[:end])
        if not isinstance(result, CdrError):
            assert_decoded(result, sec * NS + nanosec, names, pos, vel, eff)
    assert not isinstance(decode_or_error(data), CdrError)


@SETTINGS
@given(st.binary(max_size=200), st.booleans())
def test_random_bytes_decode_or_raise_cdr_error(tail, with_header):
    """
    decode_joint_state of arbitrary bytes is a well-typed result or CdrError, nothing else.
    """
    data = ENCAPSULATION + tail if with_header else tail
    result = decode_or_error(data)
    if not isinstance(result, CdrError):
        stamp_ns, names, pos, vel, eff = result
        assert isinstance(stamp_ns, int)
        assert all(isinstance(n, str) for n in names)
        assert all(isinstance(v, float) for a in (pos, vel, eff) for v in a)


@SETTINGS
@given(joint_states(), st.data())
def test_corrupted_buffers_decode_or_raise_cdr_error(fields, data):
    """
    A valid buffer with a few bytes overwritten decodes to something or raises CdrError.
    """
    sec, nanosec, frame_id, names, pos, vel, eff = fields
    buf = bytearray(encode_joint_state(sec * NS + nanosec, names, pos, vel, eff,
                                       frame_id=frame_id))
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(4, len(buf) - 1))
        buf[i] = data.draw(st.integers(0, 255))
    decode_or_error(bytes(buf))


@pytest.mark.parametrize('data', [b'', b'\x00', b'\x00\x01', b'\x00\x01\x00'])
def test_buffer_shorter_than_the_header_is_a_cdr_error(data):
    """
    A buffer too short to hold the encapsulation header is refused with CdrError.
    """
    with pytest.raises(CdrError, match='encapsulation'):
        decode_joint_state(data)


@pytest.mark.parametrize('header', [
    b'\x00\x00\x00\x00',  # big-endian CDR
    b'\x00\x03\x00\x00',  # PL_CDR little-endian
    b'\x00\x07\x00\x00',  # XCDR2 little-endian
    b'\x01\x00\x00\x00',  # byte-swapped
])
def test_wrong_encapsulation_header_is_a_cdr_error(header):
    """
    A buffer whose first four bytes are not 00 01 00 00 is refused with CdrError.
    """
    body = encode_joint_state(NS, ['x1'], [1.0])[4:]
    with pytest.raises(CdrError, match='encapsulation'):
        decode_joint_state(header + body)


@SETTINGS
@given(st.binary(min_size=4, max_size=4).filter(lambda h: h != ENCAPSULATION))
def test_any_other_header_is_a_cdr_error(header):
    """
    Any 4-byte header other than little-endian CDR is refused.
    """
    with pytest.raises(CdrError):
        decode_joint_state(header + encode_joint_state(0, ['a'], [0.5])[4:])


def u32(value):
    """
    Return a little-endian uint32.
    """
    return struct.pack('<I', value)


STAMP = struct.pack('<iI', 1, 2)
EMPTY_STRING = u32(1) + b'\x00\x00\x00\x00'  # length 1, NUL, 3 bytes of padding


@pytest.mark.parametrize('body', [
    STAMP + u32(0xffffffff),                                   # frame_id length
    STAMP + u32(0x7fffffff) + b'\x00' * 64,                    # frame_id length
    STAMP + u32(0) + u32(0),                                   # string without its NUL
    STAMP + u32(4) + b'abcd' + u32(0),                         # not NUL-terminated
    STAMP + EMPTY_STRING + u32(0xffffffff),                    # name count
    STAMP + EMPTY_STRING + u32(1000) + u32(1) + b'\x00' * 3,   # more names than bytes
    STAMP + EMPTY_STRING + u32(1) + u32(0xffffffff),           # name length
    STAMP + EMPTY_STRING + u32(0) + u32(0xffffffff),           # position count
    STAMP + EMPTY_STRING + u32(0) + u32(0x20000000) + b'\x00' * 12,  # 8 * count = 2^32
    STAMP + EMPTY_STRING + u32(0) + u32(0) + u32(0xffffffff),  # velocity count
    STAMP + EMPTY_STRING + u32(0) + u32(0) + u32(0) + u32(0x10000000),  # effort count
    STAMP + EMPTY_STRING + u32(0) + u32(0) + u32(0),           # no effort count
    STAMP + EMPTY_STRING + u32(0) + u32(2) + b'\x00' * 12,     # one double too few
    struct.pack('<iI', 0, NS) + EMPTY_STRING + u32(0) * 4,     # nanosec out of range
    struct.pack('<iI', 0, 0xffffffff) + EMPTY_STRING + u32(0) * 4,
    b'\x00' * 7,                                               # inside the stamp
])
def test_absurd_fields_are_cdr_errors(body):
    """
    Absurd lengths, missing terminators and out-of-range stamps raise CdrError.
    """
    with pytest.raises(CdrError):
        decode_joint_state(ENCAPSULATION + body)


def test_hand_built_minimal_buffer_decodes():
    """
    The minimal well-formed body that the absurd cases are built from decodes.
    """
    body = STAMP + EMPTY_STRING + u32(0) + u32(0) + u32(0) + u32(0)
    assert decode_joint_state(ENCAPSULATION + body) == (NS + 2, (), (), (), ())


def test_decode_joint_state_reads_a_hand_built_buffer():
    """
    A buffer laid out by hand (XCDR1 alignment from after the header) decodes as expected.
    """
    body = (struct.pack('<iI', 3, 4)                     # stamp, offsets 0-7
            + u32(3) + b'fr\x00' + b'\x00'                # frame_id 'fr', offsets 8-15
            + u32(1) + u32(3) + b'x1\x00' + b'\x00'        # name count, 'x1', offsets 16-27
            + u32(1) + struct.pack('<d', -2.5)           # position count at 28, double at 32
            + u32(0)                                     # velocity count at 40
            + u32(1) + struct.pack('<d', 7.0))           # effort count at 44, double at 48
    assert decode_joint_state(ENCAPSULATION + body) == (3 * NS + 4, ('x1',), (-2.5,), (),
                                                        (7.0,))
    assert encode_joint_state(3 * NS + 4, ['x1'], [-2.5], [], [7.0], frame_id='fr') == (
        ENCAPSULATION + body)


@FEW
@given(joint_states(), st.integers(1, 64))
def test_trailing_bytes_are_ignored(fields, extra):
    """
    Bytes after the last field (as rclpy appends) do not change the decoded fields.
    """
    sec, nanosec, frame_id, names, pos, vel, eff = fields
    data = encode_joint_state(sec * NS + nanosec, names, pos, vel, eff, frame_id=frame_id)
    assume(len(data) > 4)
    assert_decoded(decode_joint_state(data + b'\xa5' * extra), sec * NS + nanosec, names,
                   pos, vel, eff)
