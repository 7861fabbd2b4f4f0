"""
A fleet node's stop over real DDS (the installed sim_node): exit 0, its robots leave the graph.

A ROS user's launch file stops a node with SIGINT (then SIGTERM): the node must exit 0 with no
traceback, and another process on the domain must see every robot's publishers, subscriptions
and services go (doc/fleet.md, "Start-up and shutdown"). Waits have deadlines; nothing is
timed.
"""

import signal

import pytest
from rosproc import allocate_domain, DEADLINE, Probe, RosProcess

pytestmark = pytest.mark.dds

ROBOTS = [f'r{i}' for i in range(12)]


def robot_graph(probe):
    """Return the robots' topics and services (``/r<k>/...``) in the probe's view of the graph."""
    names = [name for name, _ in probe.node.get_topic_names_and_types()]
    names += [name for name, _ in probe.node.get_service_names_and_types()]
    return {name for name in names if name.split('/')[1:2] and name.split('/')[1] in ROBOTS}


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_stopped_fleet_exits_0_and_its_robots_leave_the_graph(sig):
    wanted = {f'/{r}/{name}' for r in ROBOTS for name in ('odom', 'pose', 'cmd_vel_applied',
                                                          'cmd_vel', 'initialpose', 'reset')}
    with allocate_domain() as lease, Probe(lease.domain_id) as probe:
        with RosProcess(lease.domain_id, params={'robots': ROBOTS, 'publish_rate': 20.0}) as proc:
            proc.wait_for_output('fleet of 12', DEADLINE)
            probe.wait_until(lambda: wanted <= robot_graph(probe), DEADLINE,
                             "every robot's topics and services in the graph", proc.output)
            assert proc.stop(sig, timeout=DEADLINE) == 0, proc.output()
            assert 'Traceback' not in proc.output()
            probe.wait_until(lambda: not robot_graph(probe), DEADLINE,
                             "the robots' topics and services gone from the graph",
                             lambda: str(sorted(robot_graph(probe))))
            assert probe.node.count_publishers('/r0/odom') == 0
            assert probe.node.count_subscribers('/r11/cmd_vel') == 0
