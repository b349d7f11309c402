"""
A fast codec for the graph's per-sample messages in their wire form (CDR), free of ROS.

rclpy turns every received message into Python objects (a JointState costs three
nested constructors) and back on publish. On the lock-step hot path that dominates the
cost of a sample, so the nodes subscribe with ``raw=True`` and publish bytes, and this
module reads and writes the few message types involved directly with :mod:`struct`.
Doubles travel as their exact IEEE-754 bits, so the numbers are the same as through
rclpy; the tests check every function against ``rclpy.serialization``.

Format: XCDR1 little-endian (encapsulation header ``00 01 00 00``), each primitive
aligned to its size relative to the end of that header, strings as a uint32 length
that counts a trailing NUL.
"""

from __future__ import annotations

import struct
from typing import Sequence

ENCAPSULATION = b'\x00\x01\x00\x00'
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')


class CdrError(ValueError):
    """A buffer is not a well-formed message of the expected type."""


class _Writer:
    __slots__ = ('parts', 'size')

    def __init__(self) -> None:
        self.parts: list[bytes] = [ENCAPSULATION]
        self.size = 0  # bytes after the encapsulation header

    def align(self, n: int) -> None:
        pad = -self.size % n
        if pad:
            self.parts.append(b'\x00' * pad)
            self.size += pad

    def raw(self, data: bytes) -> None:
        self.parts.append(data)
        self.size += len(data)

    def u32(self, value: int) -> None:
        self.align(4)
        self.raw(_U32.pack(value))

    def string(self, text: str) -> None:
        data = text.encode() + b'\x00'
        self.u32(len(data))
        self.raw(data)

    def doubles(self, values: Sequence[float]) -> None:
        self.u32(len(values))
        if values:
            self.align(8)
            self.raw(struct.pack(f'<{len(values)}d', *values))

    def bytes(self) -> bytes:
        return b''.join(self.parts)


class _Reader:
    __slots__ = ('data', 'pos')

    def __init__(self, data: bytes) -> None:
        if len(data) < 4 or data[:4] != ENCAPSULATION:
            raise CdrError('not little-endian CDR (bad encapsulation header)')
        self.data = data
        self.pos = 4

    def align(self, n: int) -> None:
        self.pos += -(self.pos - 4) % n

    def u32(self) -> int:
        self.align(4)
        end = self.pos + 4
        if end > len(self.data):
            raise CdrError('buffer ends inside a length field')
        (value,) = _U32.unpack_from(self.data, self.pos)
        self.pos = end
        return value

    def string(self) -> str:
        length = self.u32()
        end = self.pos + length
        if length < 1 or end > len(self.data) or self.data[end - 1] != 0:
            raise CdrError('malformed string')
        text = self.data[self.pos:end - 1].decode(errors='replace')
        self.pos = end
        return text

    def doubles(self) -> tuple[float, ...]:
        count = self.u32()
        if count == 0:
            return ()
        self.align(8)
        end = self.pos + 8 * count
        if end > len(self.data):
            raise CdrError(f'buffer too short for {count} doubles')
        values = struct.unpack_from(f'<{count}d', self.data, self.pos)
        self.pos = end
        return values

    def fixed_doubles(self, count: int) -> tuple[float, ...]:
        # A fixed run of float64 fields (no length prefix), as in a message of scalars.
        self.align(8)
        end = self.pos + 8 * count
        if end > len(self.data):
            raise CdrError(f'buffer too short for {count} doubles')
        values = struct.unpack_from(f'<{count}d', self.data, self.pos)
        self.pos = end
        return values

    def stamp(self) -> int:
        self.align(4)
        if self.pos + 8 > len(self.data):
            raise CdrError('buffer ends inside the stamp')
        sec, nanosec = _STAMP.unpack_from(self.data, self.pos)
        self.pos += 8
        if nanosec >= 1_000_000_000:
            raise CdrError(f'stamp nanosec {nanosec} out of range')
        return sec * 1_000_000_000 + nanosec


def _stamp_fields(stamp_ns: int) -> tuple[int, int]:
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    return sec, nanosec


def encode_joint_state(stamp_ns: int, names: Sequence[str], position: Sequence[float] = (),
                       velocity: Sequence[float] = (), effort: Sequence[float] = (),
                       frame_id: str = '') -> bytes:
    """Return the CDR bytes of a sensor_msgs/JointState."""
    w = _Writer()
    w.raw(_STAMP.pack(*_stamp_fields(stamp_ns)))
    w.string(frame_id)
    w.u32(len(names))
    for name in names:
        w.string(name)
    w.doubles(position)
    w.doubles(velocity)
    w.doubles(effort)
    return w.bytes()


def decode_joint_state(data: bytes) -> tuple[int, tuple[str, ...], tuple[float, ...],
                                             tuple[float, ...], tuple[float, ...]]:
    """Return ``(stamp_ns, names, position, velocity, effort)`` of a JointState buffer."""
    r = _Reader(bytes(data))
    stamp_ns = r.stamp()
    r.string()  # frame_id
    count = r.u32()
    if count > len(r.data):
        raise CdrError(f'implausible name count {count}')
    names = tuple(r.string() for _ in range(count))
    return stamp_ns, names, r.doubles(), r.doubles(), r.doubles()


def stamp_of(data: bytes) -> int:
    """Return the header stamp (ns) of a message that starts with a std_msgs/Header."""
    if len(data) < 12 or data[:4] != ENCAPSULATION:
        raise CdrError('not little-endian CDR with a header stamp')
    sec, nanosec = _STAMP.unpack_from(data, 4)
    if nanosec >= 1_000_000_000:
        raise CdrError(f'stamp nanosec {nanosec} out of range')
    return sec * 1_000_000_000 + nanosec


def encode_clock(stamp_ns: int) -> bytes:
    """Return the CDR bytes of a rosgraph_msgs/Clock."""
    return ENCAPSULATION + _STAMP.pack(*_stamp_fields(stamp_ns))


class JointStateLayout:
    """
    A precompiled JointState shape: fixed names and array lengths, empty frame_id.

    The per-sample messages always have the same shape, so one ``struct`` call encodes
    or decodes the whole message. :meth:`decode` returns None when a buffer has another
    shape; the caller then uses :func:`decode_joint_state` to say what is wrong.
    """

    def __init__(self, names: Sequence[str], n_position: int, n_velocity: int = 0,
                 n_effort: int = 0) -> None:
        """Precompute the byte layout for these names and lengths."""
        self.names = tuple(names)
        self.lengths = (n_position, n_velocity, n_effort)
        probe = encode_joint_state(0, self.names, [0.0] * n_position, [0.0] * n_velocity,
                                   [0.0] * n_effort)
        # The same bytes as one struct format: the stamp, then the constant part (frame_id
        # and names, kept as byte segments because a sender's padding may be garbage),
        # then the three arrays.
        w = _Writer()
        w.raw(b'\x00' * 8)
        segments: list[tuple[int, bytes]] = []

        def constant(data: bytes) -> None:
            w.align(4)
            segments.append((4 + w.size, data))
            w.raw(data)

        constant(_U32.pack(1) + b'\x00')  # empty frame_id
        constant(_U32.pack(len(self.names)))
        for name in self.names:
            data = name.encode() + b'\x00'
            constant(_U32.pack(len(data)) + data)
        self._segments = tuple(segments)
        constant_end = 4 + w.size
        fmt = ['<iI', f'{constant_end - 12}x']
        pos = constant_end
        for count in self.lengths:
            pad = -(pos - 4) % 4
            fmt.append(f'{pad}xI')
            pos += pad + 4
            if count:
                pad = -(pos - 4) % 8
                fmt.append(f'{pad}x{count}d')
                pos += pad + 8 * count
        self._struct = struct.Struct(''.join(fmt))
        self._constant = b''.join(w.parts)[4 + 8:]
        if len(probe) != 4 + self._struct.size:
            raise AssertionError('JointStateLayout out of step with encode_joint_state')
        self.size = len(probe)
        self._pack = struct.Struct(''.join(['<iI'] + fmt[2:])).pack

    def encode(self, stamp_ns: int, position: Sequence[float] = (),
               velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> bytes:
        """Return the CDR bytes of a JointState of this shape."""
        sec, nanosec = _stamp_fields(stamp_ns)
        n_pos, n_vel, n_eff = self.lengths
        head = self._pack(sec, nanosec, n_pos, *position, n_vel, *velocity, n_eff, *effort)
        # The stamp, the constant part, then the arrays.
        return ENCAPSULATION + head[:8] + self._constant + head[8:]

    def decode(self, data: bytes) -> tuple[int, tuple, tuple, tuple] | None:
        """Return ``(stamp_ns, position, velocity, effort)``, or None for another shape."""
        if len(data) < self.size or data[:4] != ENCAPSULATION:
            return None
        for start, segment in self._segments:
            if data[start:start + len(segment)] != segment:
                return None
        values = self._struct.unpack_from(data, 4)
        sec, nanosec = values[0], values[1]
        if nanosec >= 1_000_000_000:
            return None
        n_pos, n_vel, n_eff = self.lengths
        i = 2
        if values[i] != n_pos:
            return None
        position = values[i + 1:i + 1 + n_pos]
        i += 1 + n_pos
        if values[i] != n_vel:
            return None
        velocity = values[i + 1:i + 1 + n_vel]
        i += 1 + n_vel
        if values[i] != n_eff:
            return None
        effort = values[i + 1:i + 1 + n_eff]
        return sec * 1_000_000_000 + nanosec, position, velocity, effort
