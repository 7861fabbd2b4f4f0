"""
Message conversion for sim_node: message fields as tuples (``*_values``), finiteness checks.

Headings as quaternions are ``robodyn_ros.core.frames`` (shared with the bag tools); the
robot's equations are in ``robodyn_ros.core``. (The bag layer reads the same fields from CDR
bytes: ``bag.cdr.twist_fields``.)
"""

from __future__ import annotations

import math
from typing import Any, Iterable


def all_finite(values: Iterable[float]) -> bool:
    """Return whether every value is a finite float."""
    return all(math.isfinite(v) for v in values)


def twist_values(twist: Any) -> tuple[float, ...]:
    """Return the six components of a geometry_msgs/Twist."""
    lin, ang = twist.linear, twist.angular
    return lin.x, lin.y, lin.z, ang.x, ang.y, ang.z


def pose_values(pose: Any) -> tuple[float, ...]:
    """Return the seven numbers of a geometry_msgs/Pose (position, orientation xyzw)."""
    p, q = pose.position, pose.orientation
    return p.x, p.y, p.z, q.x, q.y, q.z, q.w
