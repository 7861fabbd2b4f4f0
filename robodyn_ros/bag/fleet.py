"""
The robots of a fleet bag: each robot's topics seen as a one-robot bag.

A fleet node (``robots`` parameter, doc/fleet.md) publishes every robot's topics under its
relative namespace ``<name>/`` (``/tb0/odom``, ``/tb0/cmd_input_applied``, ...; under the
node's namespace too: ``/sim/tb0/odom``). ``robot_topics`` finds each robot's prefix from
its odometry topic; ``RobotBag`` shows an open bag through one robot's namespace, so that the
one-robot loading (``bag.replay.load_recording``, ``load_odometry``) reads ``odom`` as the
robot's ``/tb0/odom``, exactly as a relative topic name resolves in that robot's namespace.
Nothing of the one-robot path is restated.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import replace

from robodyn_ros.bag.errors import TopicNotFoundError
from robodyn_ros.bag.reader import BagReader, TopicInfo

ODOMETRY = 'nav_msgs/msg/Odometry'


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
            raise TopicNotFoundError(
                f'{reader.path}: robot {robot!r} has no odometry (no topic .../{robot}/'
                f'{relative}); robots with odometry: '
                f'{", ".join(detect_robots(reader, relative)) or "none"}')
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


class RobotBag:
    """
    An open bag seen through one robot's namespace (read-only, the reader's own methods).

    ``topics`` holds the topics under ``prefix``, named relative to it with a leading slash
    (``/tb0/odom`` is ``/odom``); ``messages`` yields them under those names. ``path`` names
    the robot, so every error a one-robot loader raises says which robot it is about.
    """

    topic = BagReader.topic  # the same lookup, type and serialisation checks on these topics
    decode = BagReader.decode

    def __init__(self, reader: BagReader, robot: str, prefix: str) -> None:
        """Show ``reader``'s topics under ``prefix`` (``/tb0/``) as the robot ``robot``'s."""
        self.reader = reader
        self.robot = robot
        self.prefix = prefix
        self.path = f'{reader.path} (robot {robot})'
        self.custom_data = reader.custom_data
        self.warnings: list[str] = []
        self._full: dict[str, str] = {}
        self._topics: dict[str, TopicInfo] = {}
        for info in reader.topics.values():
            name = '/' + info.name.lstrip('/')
            if name.startswith(prefix):
                local = '/' + name[len(prefix):]
                self._full[local] = info.name
                self._topics[local] = replace(info, name=local)
        if not self._topics:
            raise TopicNotFoundError(f'{reader.path}: no topics under {prefix}')

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Return the robot's topics, by name relative to its namespace."""
        return dict(self._topics)

    def full_name(self, local: str) -> str:
        """Return the bag's name of a topic of this robot (``/odom`` -> ``/tb0/odom``)."""
        return self._full.get(self.topic(local).name, local)

    def messages(self, topics: Sequence[str]) -> Iterator[tuple[str, int, bytes]]:
        """Yield ``(relative topic, receive time [ns], cdr bytes)`` in time order."""
        local = {self._full[self.topic(name).name]: self.topic(name).name for name in topics}
        for topic, t_ns, data in self.reader.messages(list(local)):
            yield local[topic], t_ns, data
