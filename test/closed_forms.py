"""
Closed forms the tests compare against, written independently of ``robodyn_ros.core``.

A constant (v, w) drives a unicycle (and every model that reduces to it) on a circular arc of
radius v / w, or on a straight line when w = 0.
"""

import math


def arc(x0, v, w, t):
    """Return the pose (x, y, heading in (-pi, pi]) after t [s] at constant (v, w) from x0."""
    x, y, th = x0
    if abs(w) < 1e-12:
        return x + v * t * math.cos(th), y + v * t * math.sin(th), th
    th1 = th + w * t
    return (x + v / w * (math.sin(th1) - math.sin(th)),
            y - v / w * (math.cos(th1) - math.cos(th)),
            math.atan2(math.sin(th1), math.cos(th1)))


def yaw_of(q):
    """Return the heading [rad] of a planar orientation quaternion."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def angle_diff(a, b):
    """Return the smallest signed difference a - b of two angles [rad]."""
    return math.atan2(math.sin(a - b), math.cos(a - b))


def assert_on_arc(seg, t_first, start, v, w, rate, tol=1e-9):
    """
    Assert each odom of ``seg`` lies on the arc from ``start`` at its own tick.

    The pose stamped t is the state after (ticks since ``t_first`` + 1) steps of 1/``rate``
    (the first moving tick closes the first step), compared with :func:`arc` within ``tol``.
    """
    import pytest
    dt_ns = round(1e9 / rate)
    for m in seg:
        stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        n = (stamp - t_first) // dt_ns + 1
        ex, ey, eth = arc(start, v, w, n / rate)
        p = m.pose.pose
        assert p.position.x == pytest.approx(ex, abs=tol)
        assert p.position.y == pytest.approx(ey, abs=tol)
        assert abs(angle_diff(yaw_of(p.orientation), eth)) < tol
