"""Translate between the graph's messages and plain numbers (stamps, arrays)."""

from __future__ import annotations

from typing import Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from sensor_msgs.msg import JointState

from gantry_sim.timing import NANOSECONDS_PER_SECOND


def stamp_from_ns(ns: int) -> Time:
    """Return a builtin_interfaces/Time for an integer nanosecond stamp."""
    sec, nanosec = divmod(ns, NANOSECONDS_PER_SECOND)
    return Time(sec=sec, nanosec=nanosec)


def ns_from_stamp(stamp: Time) -> int:
    """Return the integer nanoseconds of a builtin_interfaces/Time."""
    return stamp.sec * NANOSECONDS_PER_SECOND + stamp.nanosec


def joint_state(stamp_ns: int, names: Sequence[str], position: Sequence[float] = (),
                velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> JointState:
    """Return a stamped JointState."""
    msg = JointState()
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.name = list(names)
    msg.position = list(position)
    msg.velocity = list(velocity)
    msg.effort = list(effort)
    return msg


def status_message(node: str, level: bytes, message: str,
                   values: dict[str, object]) -> DiagnosticStatus:
    """Return a DiagnosticStatus with string key-values."""
    return DiagnosticStatus(level=level, name=node, message=message, hardware_id=node,
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


def status_values(msg: DiagnosticStatus) -> dict[str, str]:
    """Return the key-values of a DiagnosticStatus as a dict."""
    return {kv.key: kv.value for kv in msg.values}
