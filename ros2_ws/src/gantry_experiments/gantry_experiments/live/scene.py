"""
The gantry in 3D: carriages, cross-arm and the path so far, as visualization_msgs/MarkerArray.

One :data:`SCENE` message per :data:`SCENE_PERIOD` of sim time (and the trial's last sample),
stamped with its sample's time, in the frame :data:`FRAME_ID` (x along the X rails, y along
the cross-arm, z up; m), which Foxglove's 3D panel and RViz draw without a transform:

- ``rails``: the two X rails, L apart (L = ``plant.cross_arm_length``), at y = -L/2 (X1) and
  y = +L/2 (X2);
- ``carriage`` 0, 1, 2: X1 at (x1, -L/2), X2 at (x2, L/2), and Y on the cross-arm, y from its
  middle along it;
- ``cross_arm``: from X1 to X2, turned by the cross-arm angle Theta = atan((x1 - x2) / L) of
  the plant model;
- ``path``: where the Y carriage (the tool) has been, every frame so far;
- ``reference``: the tool's desired path, the diagonal from (r_0, r_0) to (r_N-1, r_N-1).

:func:`stage_points` is the geometry (numpy, no ROS); :func:`scene_messages` the messages.
"""

from __future__ import annotations

import math

import numpy as np

SCENE = '/gantry/scene'
SCENE_TYPE = 'visualization_msgs/msg/MarkerArray'
FRAME_ID = 'gantry'
SCENE_PERIOD = 0.01
"""Sim time between two frames of the scene [s]: 100 frames per simulated second."""
CARRIAGE_SIZE = (0.06, 0.08, 0.04)
"""Drawn size of a carriage (x, y, z) [m]."""
ARM_SECTION = (0.03, 0.02)
"""Drawn width (x) and height (z) of the cross-arm [m]."""
ARM_HEIGHT = 0.04
"""Height of the cross-arm's and the Y carriage's centres above the X carriages' [m]."""
RAIL_MARGIN = 0.1
"""How far the rails reach beyond the positions of the trial [m]."""
COLORS = {'rails': (0.5, 0.5, 0.5), 'carriage': (0.2, 0.4, 0.9), 'cross_arm': (0.8, 0.8, 0.8),
          'path': (0.9, 0.2, 0.2), 'reference': (0.2, 0.7, 0.2)}


def frame_samples(samples: int, sample_time: float) -> np.ndarray:
    """Return the samples that get a frame: every SCENE_PERIOD, and the last one."""
    if samples < 1:
        return np.zeros(0, dtype=np.int64)
    stride = max(1, round(SCENE_PERIOD / sample_time))
    frames = np.arange(0, samples, stride, dtype=np.int64)
    return frames if frames[-1] == samples - 1 else np.append(frames, samples - 1)


def stage_points(x1: np.ndarray, x2: np.ndarray, y: np.ndarray,
                 cross_arm_length: float) -> dict[str, np.ndarray]:
    """
    Return the drawn geometry of every sample given: where each part is, in FRAME_ID.

    Keys: ``x1``, ``x2``, ``tool`` (the Y carriage), ``arm`` (the cross-arm's middle), each
    (n, 2) of (x, y) in m; ``theta`` (rad) and ``arm_length`` (m), each (n,).
    """
    x1, x2, y = (np.asarray(v, dtype=float) for v in (x1, x2, y))
    half = cross_arm_length / 2.0
    theta = np.arctan((x1 - x2) / cross_arm_length)
    middle = (x1 + x2) / 2.0
    # Along the arm, from its middle: the arm's direction is (-sin theta, cos theta).
    tool = np.stack([middle - y * np.sin(theta), y * np.cos(theta)], axis=1)
    return {'x1': np.stack([x1, np.full_like(x1, -half)], axis=1),
            'x2': np.stack([x2, np.full_like(x2, half)], axis=1), 'tool': tool,
            'arm': np.stack([middle, np.zeros_like(middle)], axis=1), 'theta': theta,
            'arm_length': np.hypot(x1 - x2, cross_arm_length)}


def _marker(namespace: str, ident: int, kind: int, scale):
    from visualization_msgs.msg import Marker
    marker = Marker(ns=namespace, id=ident, type=kind, action=Marker.ADD, frame_locked=False)
    marker.header.frame_id = FRAME_ID
    marker.scale.x, marker.scale.y, marker.scale.z = (float(v) for v in scale)
    marker.color.r, marker.color.g, marker.color.b = COLORS[namespace]
    marker.color.a = 1.0
    marker.pose.orientation.w = 1.0
    return marker


def _place(marker, stamp_ns: int, x: float, y: float, z: float, yaw: float = 0.0) -> None:
    marker.header.stamp.sec, marker.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    marker.pose.position.x, marker.pose.position.y, marker.pose.position.z = x, y, z
    marker.pose.orientation.z, marker.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)


def _points(rows, z: float) -> list:
    from geometry_msgs.msg import Point
    return [Point(x=float(a), y=float(b), z=z) for a, b in rows]


def scene_messages(stamps_ns, x1, x2, y, r, sample_time: float,
                   cross_arm_length: float) -> list[tuple[int, bytes]]:
    """
    Return the trial's scene: ``(stamp, CDR of a MarkerArray)`` per frame, in sample order.

    ``stamps_ns``, ``x1``, ``x2``, ``y`` and ``r`` hold one value per sample.
    """
    from rclpy.serialization import serialize_message
    from visualization_msgs.msg import Marker, MarkerArray
    x1, x2, y, r = (np.asarray(v, dtype=float) for v in (x1, x2, y, r))
    geometry = stage_points(x1, x2, y, cross_arm_length)
    frames = frame_samples(len(x1), sample_time)
    half = cross_arm_length / 2.0
    low = min(0.0, float(x1.min()), float(x2.min())) - RAIL_MARGIN
    high = max(0.0, float(x1.max()), float(x2.max())) + RAIL_MARGIN
    # One set of markers, moved from frame to frame: each frame is serialized as it is.
    rails, reference, path, *carriages = (
        _marker('rails', 0, Marker.LINE_LIST, (0.005, 0, 0)),
        _marker('reference', 0, Marker.LINE_STRIP, (0.002, 0, 0)),
        _marker('path', 0, Marker.LINE_STRIP, (0.003, 0, 0)),
        *(_marker('carriage', i, Marker.CUBE, CARRIAGE_SIZE) for i in range(3)))
    arm = _marker('cross_arm', 0, Marker.CUBE, (ARM_SECTION[0], 0, ARM_SECTION[1]))
    rails.points = _points([(low, -half), (high, -half), (low, half), (high, half)], 0.0)
    reference.points = _points([(r[0], r[0]), (r[-1], r[-1])], ARM_HEIGHT + 0.03)
    trace = _points(geometry['tool'][frames], ARM_HEIGHT + 0.03)
    scene = MarkerArray(markers=[rails, reference, path, *carriages, arm])
    out = []
    for n, k in enumerate(frames):
        stamp = int(stamps_ns[k])
        for marker in (rails, reference, path):
            _place(marker, stamp, 0.0, 0.0, 0.0)
        path.points = trace[:n + 1]
        theta = float(geometry['theta'][k])
        for marker, part, z, yaw in ((carriages[0], 'x1', 0.0, 0.0),
                                     (carriages[1], 'x2', 0.0, 0.0),
                                     (carriages[2], 'tool', ARM_HEIGHT, theta),
                                     (arm, 'arm', ARM_HEIGHT, theta)):
            px, py = geometry[part][k]
            _place(marker, stamp, float(px), float(py), z, yaw)
        arm.scale.y = float(geometry['arm_length'][k])
        out.append((stamp, bytes(serialize_message(scene))))
    return out
