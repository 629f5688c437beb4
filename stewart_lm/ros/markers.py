"""The platform drawn for RViz and Foxglove: ``visualization_msgs/MarkerArray`` of rails, arms, carriages, top."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker, MarkerArray

from ..kinematics import leg_points
from ..topics import FIXED_FRAME
from .interface import time_msg


def platform_markers(geometry, pose: np.ndarray, ns: int):
    """visualization_msgs/MarkerArray of the platform for RViz / Foxglove: rails, arms, carriages, the top."""
    _, carriages, joints = leg_points(geometry, pose)

    def marker(mid, kind, points, rgb, width):
        m = Marker(id=mid, type=kind, action=Marker.ADD, ns="stewart_lm")
        m.header.stamp = time_msg(ns)
        m.header.frame_id = FIXED_FRAME
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = width
        m.color.r, m.color.g, m.color.b, m.color.a = (*rgb, 1.0)
        m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in points]
        return m

    rails = geometry.rail_ends().reshape(12, 3)
    arms = [p for j in range(6) for p in (carriages[j], joints[j])]
    return MarkerArray(markers=[
        marker(0, Marker.LINE_LIST, rails, (0.6, 0.6, 0.6), 0.01),
        marker(1, Marker.LINE_LIST, arms, (0.1, 0.4, 0.9), 0.008),
        marker(2, Marker.CUBE_LIST, carriages, (0.9, 0.2, 0.2), 0.04),
        marker(3, Marker.LINE_STRIP, [*joints, joints[0]], (0.1, 0.7, 0.2), 0.015),
    ])
