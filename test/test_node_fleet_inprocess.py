"""
A fleet node's executor-facing entities, in-process (the node object built as ``main`` does).

What the executor walks on every wake-up grows with the robots only by what each robot must
serve (its ``initialpose`` subscription and ``reset`` service): a fleet's per-robot publishers
and subscriptions register no rclpy QoS event handlers (``outputs.NO_PUBLISHER_EVENTS``),
which rclpy's executor walks in Python on every wake-up (doc/fleet.md, Performance). A
single-robot node keeps rclpy's defaults.
"""

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from robodyn_ros.node.sim_node import SimNode
from rosproc import allocate_domain


@pytest.fixture(scope='module')
def context():
    """One rclpy context for the module (nothing is spun)."""
    with allocate_domain() as lease:
        ctx = Context()
        rclpy.init(context=ctx, domain_id=lease.domain_id)
        try:
            yield ctx
        finally:
            rclpy.try_shutdown(context=ctx)


def make_node(context, robots, **params):
    """Return a SimNode of ``robots`` (a list; [] is one robot) on the wall clock."""
    overrides = [Parameter('robots', value=robots)] if robots else []
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return SimNode(context=context, parameter_overrides=overrides)


def robot_publishers(node, name):
    """Return the node's publishers on the robot's topics (``/<name>/...``)."""
    return [p for p in node.publishers if p.topic_name.startswith(f'/{name}/')]


def test_fleet_robots_add_no_waitables(context):
    counts = {}
    for robots in (['a', 'b'], ['a', 'b', 'c', 'd', 'e', 'f']):
        node = make_node(context, robots, model='diff_drive')
        try:
            counts[len(robots)] = len(list(node.waitables))
            for name in robots:
                pubs = robot_publishers(node, name)
                assert sorted(p.topic_name for p in pubs) == sorted(
                    f'/{name}/{topic}' for topic in (
                        'odom', 'pose', 'joint_states', 'cmd_vel_applied', 'cmd_input_applied',
                        'ground_truth', 'scan'))
                assert all(p.event_handlers == [] for p in pubs)
            poses = [s for s in node.subscriptions if s.topic_name.endswith('/initialpose')]
            assert len(poses) == len(robots)
            assert all(s.event_handlers == [] for s in poses)
        finally:
            node.destroy_node()
    assert counts[2] == counts[6]


def test_one_robot_keeps_rclpy_default_event_handlers(context):
    node = make_node(context, [])
    try:
        odom = [p for p in node.publishers if p.topic_name == '/odom']
        assert len(odom) == 1 and odom[0].event_handlers
        assert set(odom[0].event_handlers) <= set(node.waitables)
    finally:
        node.destroy_node()
