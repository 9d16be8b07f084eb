"""Robot 0 drawn for RViz / Foxglove: joint states, the distance sensor, and markers.

Frame ``wall``: x up the wall (the climbing direction), y to the robot's left, z out of the wall.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from climber_msgs_py.layouts import joint_names

from .geometry import hip_positions, leg_names
from .model import RobotState

FRAME = "wall"
BODY_HALF_LENGTH = 0.2   # the paper's robot is about 400 mm x 400 mm
ROW_PITCH = 0.2
SWING_HALF = 0.03


def joint_state(state: RobotState, stamp: Any) -> Any:
    from sensor_msgs.msg import JointState
    n = state.lift.shape[1]
    msg = JointState(name=joint_names(n))
    msg.header.stamp, msg.header.frame_id = stamp, FRAME
    pos = np.stack([state.lift[0], state.swing[0]], axis=1).astype(float).ravel()
    msg.position = pos.tolist()
    # effort carries the foot contact (vacuum sealed = 1) on the lift joint
    msg.effort = np.stack([state.contact[0], np.zeros(n, bool)], axis=1).astype(float).ravel().tolist()
    return msg


def range_msg(distance: float, stamp: Any) -> Any:
    from sensor_msgs.msg import Range
    msg = Range(radiation_type=Range.INFRARED, field_of_view=0.05, min_range=0.0,
                max_range=1000.0, range=float(distance))
    msg.header.stamp, msg.header.frame_id = stamp, FRAME
    return msg


def _foot_xy(state: RobotState, distance: float) -> np.ndarray:
    n = state.lift.shape[1]
    hips = hip_positions(n)
    # row 0 at the front (largest x), the body centre at ``distance``
    x = distance + hips[:, 1] * ROW_PITCH + (n // 2 - 1) * ROW_PITCH / 2
    x = x + np.where(state.swing[0], SWING_HALF, -SWING_HALF)
    y = -hips[:, 0] * BODY_HALF_LENGTH
    return np.stack([x, y], axis=1)


def markers(state: RobotState, distance: float, stamp: Any) -> Any:
    """Body (cube), feet (spheres: green sealed, orange raised, grey disabled), leg names."""
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray
    n = state.lift.shape[1]
    arr = MarkerArray()

    def base(mid: int, kind: int) -> Any:
        m = Marker(ns="climber", id=mid, type=kind, action=Marker.ADD)
        m.header.stamp, m.header.frame_id = stamp, FRAME
        m.pose.orientation.w = 1.0
        return m

    body = base(0, Marker.CUBE)
    body.pose.position.x = float(distance)
    body.pose.position.z = 0.08
    body.scale.x = ROW_PITCH * (n // 2 - 1) + 0.1
    body.scale.y, body.scale.z = 2 * BODY_HALF_LENGTH - 0.05, 0.05
    body.color = ColorRGBA(r=0.3, g=0.4, b=0.8, a=0.8)
    arr.markers.append(body)
    feet = _foot_xy(state, distance)
    names = leg_names(n)
    for i in range(n):
        foot = base(1 + i, Marker.SPHERE)
        foot.pose.position.x, foot.pose.position.y = float(feet[i, 0]), float(feet[i, 1])
        foot.pose.position.z = 0.05 if state.lift[0, i] else 0.0
        foot.scale.x = foot.scale.y = foot.scale.z = 0.054  # 54 mm vacuum feet
        if state.disabled[0, i]:
            foot.color = ColorRGBA(r=0.5, g=0.5, b=0.5, a=1.0)
        elif state.contact[0, i]:
            foot.color = ColorRGBA(r=0.1, g=0.8, b=0.2, a=1.0)
        else:
            foot.color = ColorRGBA(r=1.0, g=0.6, b=0.0, a=1.0)
        arr.markers.append(foot)
        label = base(1 + n + i, Marker.TEXT_VIEW_FACING)
        label.pose.position.x, label.pose.position.y = float(feet[i, 0]), float(feet[i, 1])
        label.pose.position.z = 0.12
        label.scale.z = 0.04
        label.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
        label.text = names[i]
        arr.markers.append(label)
    legs = base(1 + 2 * n, Marker.LINE_LIST)
    legs.scale.x = 0.01
    legs.color = ColorRGBA(r=0.9, g=0.9, b=0.9, a=1.0)
    for i in range(n):
        hip_x = feet[i, 0] - (SWING_HALF if state.swing[0, i] else -SWING_HALF)
        legs.points += [Point(x=float(hip_x), y=float(feet[i, 1]) * 0.8, z=0.08),
                        Point(x=float(feet[i, 0]), y=float(feet[i, 1]),
                              z=0.05 if state.lift[0, i] else 0.0)]
    arr.markers.append(legs)
    return arr
