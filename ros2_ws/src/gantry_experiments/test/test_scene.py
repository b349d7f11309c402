"""The stage in 3D: the drawn geometry against the plant's, and the MarkerArrays decoded."""

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from visualization_msgs.msg import Marker, MarkerArray

from gantry_experiments.live.scene import (ARM_HEIGHT, FRAME_ID, frame_samples, scene_messages,
                                           stage_points)

L = 0.6


def test_frames_every_ten_milliseconds_and_the_last_sample():
    """1 ms samples: every 10th and the last; a sample time above the period: every one."""
    frames = frame_samples(1500, 1e-3)
    assert frames[:3].tolist() == [0, 10, 20] and frames[-2:].tolist() == [1490, 1499]
    assert len(frames) == 151
    assert frame_samples(300, 1e-3)[-2:].tolist() == [290, 299]
    assert frame_samples(5, 0.02).tolist() == [0, 1, 2, 3, 4]


def test_the_cross_arm_joins_the_carriages_and_carries_the_tool():
    """Theta = atan((x1 - x2)/L); the tool lies on the arm, |y| from its middle."""
    x1 = np.array([0.0, 0.05, 0.1])
    x2 = np.array([0.0, 0.04, 0.13])
    y = np.array([0.0, 0.02, -0.05])
    g = stage_points(x1, x2, y, L)
    assert g['theta'] == pytest.approx(np.arctan((x1 - x2) / L), rel=1e-15)
    assert g['x1'][:, 1].tolist() == [-L / 2] * 3 and g['x2'][:, 1].tolist() == [L / 2] * 3
    # The arm's length is the distance between the carriages, its middle between them.
    assert g['arm_length'] == pytest.approx(np.linalg.norm(g['x2'] - g['x1'], axis=1))
    assert g['arm'] == pytest.approx((g['x1'] + g['x2']) / 2)
    arm = g['x2'] - g['x1']
    to_tool = g['tool'] - g['x1']
    assert arm[:, 0] * to_tool[:, 1] - arm[:, 1] * to_tool[:, 0] == pytest.approx(0, abs=1e-15)
    assert np.linalg.norm(g['tool'] - g['arm'], axis=1) == pytest.approx(np.abs(y))
    assert g['tool'][0].tolist() == [0.0, 0.0]  # all at zero: the arm along y


def test_the_scene_decodes_to_the_stage_at_each_frame():
    """Each MarkerArray: stamped at its sample, carriages where the positions say, path so far."""
    n = 35
    k = np.arange(n)
    stamps = k * 10**6
    x1 = 1e-3 * k
    x2 = x1 + 2e-4
    y = 0.5e-3 * k
    r = 0.9e-3 * k
    scene = scene_messages(stamps, x1, x2, y, r, 1e-3, L)
    frames = [0, 10, 20, 30, 34]
    assert [stamp for stamp, _ in scene] == [f * 10**6 for f in frames]
    geometry = stage_points(x1, x2, y, L)
    for count, ((stamp, data), f) in enumerate(zip(scene, frames), start=1):
        markers = {(m.ns, m.id): m for m in deserialize_message(data, MarkerArray).markers}
        assert set(markers) == {('rails', 0), ('reference', 0), ('path', 0), ('carriage', 0),
                                ('carriage', 1), ('carriage', 2), ('cross_arm', 0)}
        for marker in markers.values():
            assert marker.header.frame_id == FRAME_ID and marker.action == Marker.ADD
            assert marker.header.stamp.sec * 10**9 + marker.header.stamp.nanosec == stamp
        x1_box, x2_box, tool = (markers[('carriage', i)] for i in range(3))
        assert (x1_box.type, x1_box.pose.position.x, x1_box.pose.position.y) == \
            (Marker.CUBE, x1[f], -L / 2)
        assert (x2_box.pose.position.x, x2_box.pose.position.y) == (x2[f], L / 2)
        assert (tool.pose.position.x, tool.pose.position.y, tool.pose.position.z) == \
            (geometry['tool'][f][0], geometry['tool'][f][1], ARM_HEIGHT)
        arm = markers[('cross_arm', 0)]
        yaw = 2 * math.atan2(arm.pose.orientation.z, arm.pose.orientation.w)
        assert yaw == pytest.approx(math.atan((x1[f] - x2[f]) / L), rel=1e-12)
        assert arm.scale.y == pytest.approx(math.hypot(x1[f] - x2[f], L), rel=1e-15)
        path = markers[('path', 0)]
        assert path.type == Marker.LINE_STRIP and len(path.points) == count
        assert (path.points[-1].x, path.points[-1].y) == tuple(geometry['tool'][f])
        reference = markers[('reference', 0)].points
        assert [(p.x, p.y) for p in reference] == [(r[0], r[0]), (r[-1], r[-1])]
