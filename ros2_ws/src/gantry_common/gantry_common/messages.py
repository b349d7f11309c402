"""Build and read the graph's DiagnosticStatus messages (the plant's trial status)."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue


def status_message(node: str, level: bytes, message: str,
                   values: dict[str, object]) -> DiagnosticStatus:
    """Return a DiagnosticStatus with string key-values."""
    return DiagnosticStatus(level=level, name=node, message=message, hardware_id=node,
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


def status_values(msg: DiagnosticStatus) -> dict[str, str]:
    """Return the key-values of a DiagnosticStatus as a dict."""
    return {kv.key: kv.value for kv in msg.values}
