"""
The robots of a fleet bag: each robot's topics seen as a one-robot bag.

A fleet node (``robots`` parameter, doc/fleet.md) publishes every robot's topics under its
relative namespace ``<name>/`` (``/tb0/odom``, ``/tb0/cmd_input_applied``, ...; under the
node's namespace too: ``/sim/tb0/odom``). ``robot_topics`` finds each robot's prefix from
its odometry topic, which the one-robot loading takes as its ``robot`` (``bag.topics``:
``load_recording(reader, robot='tb0')`` reads ``odom`` as ``/tb0/odom``, as a relative name
resolves in the robot's namespace); ``detect_robots`` finds the robots of a bag without
parameters.
"""

from __future__ import annotations

from collections.abc import Sequence

from robodyn_ros.bag.errors import TopicNotFoundError
from robodyn_ros.bag.reader import BagReader
from robodyn_ros.bag.topics import ODOMETRY


def robot_topics(reader: BagReader, robots: Sequence[str], odom: str = 'odom') -> dict[str, str]:
    """
    Return each robot's topic prefix in the bag (``/tb0/``, ``/sim/tb0/``), by robot name.

    The prefix is where the robot's odometry ``<prefix><odom>`` is: exactly one Odometry topic
    ending in ``/<robot>/<odom>`` must hold messages.

    :raises TopicNotFoundError: a robot has no such topic, or several (in different
        namespaces); the message names the robot and the topics.
    """
    relative = odom.strip('/')
    prefixes = {}
    for robot in robots:
        tail = f'/{robot}/{relative}'
        found = sorted(t.name for t in reader.topics.values()
                       if ('/' + t.name.lstrip('/')).endswith(tail) and t.msgtype == ODOMETRY
                       and t.message_count > 0)
        if not found:
            present = sorted(t.name for t in reader.topics.values() if t.msgtype == ODOMETRY)
            raise TopicNotFoundError(
                f'{reader.path}: robot {robot!r} has no odometry (no topic .../{robot}/'
                f'{relative}); odometry topics in the bag: {", ".join(present) or "none"}')
        if len(found) > 1:
            raise TopicNotFoundError(f'{reader.path}: robot {robot!r} has several odometry '
                                     f'topics: {", ".join(found)}')
        name = '/' + found[0].lstrip('/')
        prefixes[robot] = name[:len(name) - len(relative)]
    return prefixes


def detect_robots(reader: BagReader, odom: str = 'odom') -> list[str]:
    """
    Return the robot names of a bag recorded from a fleet without its parameters, in order.

    A robot is an Odometry topic ``/.../<name>/<odom>`` with messages whose namespace also
    holds the fleet node's ``cmd_input_applied`` (its applied input, published every tick):
    a bag of a robot driver's ``/robot1/odom`` alone is not taken for a fleet.
    """
    relative = odom.strip('/')
    names = {'/' + t.name.lstrip('/') for t in reader.topics.values() if t.message_count > 0}
    robots = []
    for info in sorted(reader.topics.values(), key=lambda t: t.name):
        name = '/' + info.name.lstrip('/')
        if info.msgtype != ODOMETRY or info.message_count == 0 \
                or not name.endswith('/' + relative):
            continue
        prefix = name[:len(name) - len(relative)]
        if prefix != '/' and prefix + 'cmd_input_applied' in names:
            robots.append(prefix.rstrip('/').split('/')[-1])
    return robots
