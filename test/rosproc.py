"""
Shared helpers for tests that talk real DDS to a node running as a separate process.

Stable API (the node, bag and sim-time tests import it; extend, do not break):

- ``DomainLease`` / ``allocate_domain()``: a collision-free ``ROS_DOMAIN_ID`` in 1..100, held
  through an ``flock`` on ``/tmp/robodyn_domains/<id>.lock`` for as long as the lease lives
  (several engineers and pytest runs share this machine).
- ``rclpy_context(domain_id=None)``: an initialised rclpy ``Context`` for an in-process node,
  on the given domain or a leased one, shut down on leaving the block.
- ``ros_env(domain_id, extra=None)``: an environment dict for a child process, isolated to the
  domain and to localhost discovery.
- ``package_prefix()`` / ``exe_path(name)``: the installed executable
  ``<prefix>/lib/robodyn_ros/<name>``, the prefix found through the ament index
  (``AMENT_PREFIX_PATH``) as ``ros2 run`` finds it: the project's environment under
  ``./robodyn test``, the workspace's ``install/robodyn_ros`` under ``colcon test`` or a
  sourced workspace.
- ``import_optional(module, package)``: import an optional test dependency or skip naming it;
  ``hiding_package(folder, package)``: environment variables under which a child cannot import
  ``package`` (to run a node as where it is not installed).
- ``RosProcess``: starts an executable with ``--ros-args`` parameters, output captured to a file
  (no pipe can fill up); a context manager that always ends it (SIGINT, then SIGKILL after a
  deadline). ``stop()`` returns the exit code, ``output()`` the captured text.
- ``Probe``: a small in-test rclpy node with its own ``Context`` on the same domain: subscribe
  and collect messages, wait for a predicate with a deadline, publish, call services and set
  remote parameters.

Nothing here sleeps blindly: every wait spins the probe's executor until a condition holds or a
deadline passes.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import pathlib
import signal
import subprocess
import tempfile
import time
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

REPO = pathlib.Path(__file__).resolve().parent.parent
LOCK_DIR = pathlib.Path('/tmp/robodyn_domains')
DOMAIN_RANGE = range(1, 101)
NODE_NAME = 'robodyn_sim'

#: Default deadline [s] of every wait for an event that must come (a message, a match, a
#: service, a line of output). A wait returns as soon as its event comes, so a long deadline
#: costs nothing when things work; a short one fails a correct run on a loaded machine (a
#: node's start-up or a discovery taking over 10 s was seen with CPU burners beside the suite).
DEADLINE = 60.0

#: QoS the node publishes with (reliable, depth 10); subscribers use a deeper queue.
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
COLLECT = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


class DomainLease:
    """An exclusively held ROS domain id, released by ``release()`` or at process exit."""

    def __init__(self, domain_id: int, fd: int) -> None:
        """Wrap an id and the open, locked file descriptor that holds it."""
        self.domain_id = domain_id
        self._fd: int | None = fd

    def release(self) -> None:
        """Give the id back (closing the descriptor drops the lock)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> 'DomainLease':
        """Use the lease as a context manager."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Release on leaving the block."""
        self.release()


def allocate_domain(candidates: Iterable[int] = DOMAIN_RANGE) -> DomainLease:
    """
    Lock the first free domain id, starting at a pid-dependent offset to spread runs out.

    :raises RuntimeError: every id is held by some other process.
    """
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    ids = list(candidates)
    start = os.getpid() % len(ids)
    for domain_id in ids[start:] + ids[:start]:
        path = LOCK_DIR / f'{domain_id}.lock'
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        os.ftruncate(fd, 0)
        os.write(fd, f'{os.getpid()}\n'.encode())
        return DomainLease(domain_id, fd)
    raise RuntimeError(f'no free ROS_DOMAIN_ID in {ids[0]}..{ids[-1]} (locks in {LOCK_DIR})')


@contextlib.contextmanager
def rclpy_context(domain_id: int | None = None) -> Iterator[Context]:
    """
    Yield an initialised rclpy Context on ``domain_id`` (or a leased domain); shut it down after.

    For tests that build a node in-process (the object ``main`` builds) instead of starting it.
    """
    with contextlib.ExitStack() as stack:
        if domain_id is None:
            domain_id = stack.enter_context(allocate_domain()).domain_id
        context = Context()
        rclpy.init(context=context, domain_id=domain_id)
        try:
            yield context
        finally:
            rclpy.try_shutdown(context=context)


def ros_env(domain_id: int, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Return os.environ plus the domain isolation variables (and ``extra``)."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_LOCALHOST_ONLY', None)
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'
    if extra:
        env.update(extra)
    return env


def package_prefix(package: str = 'robodyn_ros') -> pathlib.Path:
    """
    Return the install prefix of ``package`` from the ament index, as ``ros2 run`` finds it.

    :raises RuntimeError: the package is not on ``AMENT_PREFIX_PATH`` (run the tests through
        ``./robodyn test``, ``colcon test`` or after sourcing the workspace's setup file).
    """
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError
    try:
        return pathlib.Path(get_package_prefix(package))
    except PackageNotFoundError:
        raise RuntimeError(
            f'{package} is not in the ament index (AMENT_PREFIX_PATH='
            f'{os.environ.get("AMENT_PREFIX_PATH", "")!r}): run the tests with ./robodyn test, '
            'colcon test, or after sourcing install/setup.bash') from None


def exe_path(name: str = 'sim_node') -> str:
    """Return the installed executable ``<prefix>/lib/robodyn_ros/<name>`` (ament index)."""
    return str(package_prefix() / 'lib' / 'robodyn_ros' / name)


def hiding_package(folder: pathlib.Path, package: str) -> dict[str, str]:
    """
    Return child-process environment variables under which ``import <package>`` fails.

    A stand-in package that raises ImportError is written into ``folder``, which goes first
    on PYTHONPATH: the way to run a node as on a machine without that package.
    """
    hidden = folder / package
    hidden.mkdir(parents=True, exist_ok=True)
    (hidden / '__init__.py').write_text("raise ImportError('hidden by the test')\n")
    paths = (str(folder), os.environ.get('PYTHONPATH'))
    return {'PYTHONPATH': os.pathsep.join(p for p in paths if p)}


def import_optional(module: str, package: str) -> Any:
    """Import ``module`` of an optional test dependency, or skip the test naming ``package``."""
    import pytest
    return pytest.importorskip(
        module, reason=f'{package} is not installed (pip install {package}; the README names '
        'the test dependencies of each route)')


def _param_arg(value: Any) -> str:
    """Format a Python value as a ``-p name:=value`` right-hand side (YAML)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        if value != value:
            return '.nan'
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_param_arg(v) for v in value) + ']'
    return str(value)


def ros_args(params: Mapping[str, Any] | None = None,
             params_files: Sequence[str] = (),
             remaps: Mapping[str, str] | None = None,
             extra: Sequence[str] = ()) -> list[str]:
    """Build a ``--ros-args`` argument list (params files first, then ``-p`` overrides)."""
    args = ['--ros-args']
    for path in params_files:
        args += ['--params-file', str(path)]
    for name, value in (params or {}).items():
        args += ['-p', f'{name}:={_param_arg(value)}']
    for src, dst in (remaps or {}).items():
        args += ['-r', f'{src}:={dst}']
    args += list(extra)
    return args


class RosProcess:
    """
    A child process (a ROS executable) with captured output, always ended on exit.

    :param domain_id: the ROS_DOMAIN_ID for the child.
    :param exe: executable path (default: the installed sim_node).
    :param params: ``-p`` parameters; ``params_files``: ``--params-file`` paths; ``remaps``.
    :param args: arguments placed before ``--ros-args``; ``ros_extra`` after the parameters.
    :param env: extra environment variables.
    """

    def __init__(self, domain_id: int, exe: str | None = None, *,
                 params: Mapping[str, Any] | None = None,
                 params_files: Sequence[str] = (),
                 remaps: Mapping[str, str] | None = None,
                 args: Sequence[str] = (),
                 ros_extra: Sequence[str] = (),
                 env: Mapping[str, str] | None = None) -> None:
        """Start the process right away."""
        self.cmd = [exe or exe_path('sim_node'), *args,
                    *ros_args(params, params_files, remaps, ros_extra)]
        self._log = tempfile.NamedTemporaryFile(prefix='rosproc-', suffix='.log', delete=False)
        self.proc = subprocess.Popen(self.cmd, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, env=ros_env(domain_id, env),
                                     start_new_session=True)

    @property
    def returncode(self) -> int | None:
        """Exit code, or None while running."""
        return self.proc.poll()

    def output(self) -> str:
        """Everything the process wrote to stdout and stderr so far."""
        self._log.flush()
        return pathlib.Path(self._log.name).read_text(errors='replace')

    def wait(self, timeout: float) -> int:
        """
        Wait for the process to exit on its own; return the exit code.

        :raises subprocess.TimeoutExpired: still running after ``timeout`` seconds.
        """
        return self.proc.wait(timeout=timeout)

    def wait_for_output(self, text: str, timeout: float = DEADLINE) -> None:
        """
        Wait until the process has printed ``text``.

        Fails (AssertionError, with the process output) if the process exits first or
        ``timeout`` seconds pass.
        """
        end = time.monotonic() + timeout
        while text not in self.output():
            assert time.monotonic() < end, f'no {text!r} after {timeout} s in:\n{self.output()}'
            try:
                self.proc.wait(timeout=0.02)  # returns at once if the process ends
            except subprocess.TimeoutExpired:
                continue
            assert text in self.output(), \
                f'exited with {self.proc.returncode} before printing {text!r}:\n{self.output()}'

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        """Send ``sig``, wait up to ``timeout`` s, then SIGKILL; return the exit code."""
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(sig)
                return self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5.0)
                return -signal.SIGKILL
        return self.proc.returncode

    def close(self) -> None:
        """Stop (if needed) and remove the log file."""
        self.stop()
        self._log.close()
        try:
            os.unlink(self._log.name)
        except OSError:
            pass

    def __enter__(self) -> 'RosProcess':
        """Use as a context manager."""
        return self

    def __exit__(self, *exc: object) -> None:
        """End the process, whatever happened in the block."""
        self.close()


class Probe:
    """
    An in-test rclpy node with its own Context on ``domain_id``.

    Messages on subscribed topics are appended to ``self.messages[topic]`` as they arrive
    (while the probe spins, i.e. inside ``spin_for`` / ``wait_for`` / ``call``).
    """

    def __init__(self, domain_id: int, name: str = 'rosproc_probe') -> None:
        """Create a Context, a node and an executor on the domain."""
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        os.environ.pop('ROS_LOCALHOST_ONLY', None)
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.messages: dict[str, list[Any]] = {}
        self._subs: dict[str, Any] = {}
        self._pubs: dict[str, Any] = {}
        self._clients: dict[str, Any] = {}

    # -- topics ---------------------------------------------------------------------------
    def subscribe(self, topic: str, msg_type: Any, qos: QoSProfile = COLLECT) -> list[Any]:
        """Subscribe (once per topic) and return the list that collects its messages."""
        if topic not in self._subs:
            self.messages[topic] = []
            self._subs[topic] = self.node.create_subscription(
                msg_type, topic, self.messages[topic].append, qos)
        return self.messages[topic]

    def clear(self, topic: str | None = None) -> None:
        """Forget collected messages (of one topic or all)."""
        for key in ([topic] if topic else list(self.messages)):
            self.messages[key].clear()

    def publisher(self, topic: str, msg_type: Any, qos: QoSProfile = RELIABLE) -> Any:
        """Return a (cached) publisher on ``topic``."""
        if topic not in self._pubs:
            self._pubs[topic] = self.node.create_publisher(msg_type, topic, qos)
        return self._pubs[topic]

    def publish(self, topic: str, msg: Any) -> None:
        """Publish ``msg`` on ``topic`` (publisher created on first use)."""
        self.publisher(topic, type(msg)).publish(msg)

    def publish_for(self, topic: str, msg: Any, duration: float, period: float = 0.05) -> None:
        """Publish ``msg`` every ``period`` s for ``duration`` s, spinning in between."""
        pub = self.publisher(topic, type(msg))
        end = time.monotonic() + duration
        while True:
            pub.publish(msg)
            now = time.monotonic()
            if now >= end:
                return
            self.spin_for(min(period, end - now))

    def wait_for_subscriber(self, topic: str, msg_type: Any, timeout: float = DEADLINE) -> None:
        """Wait until our publisher on ``topic`` is matched by a subscriber."""
        pub = self.publisher(topic, msg_type)
        self.wait_until(lambda: pub.get_subscription_count() > 0, timeout,
                        f'no subscriber on {topic}')

    def sync_readers(self, timeout: float = DEADLINE) -> None:
        """
        Wait until the node has matched every reader this probe created so far.

        A node's writer sends nothing to a reader it has not matched yet, and our side cannot
        see its match. Discovery announces our readers to the node reliably and in creation
        order, so a message on a reader created now (on /diagnostics, which sim_node publishes
        at 1 Hz whatever drives its ticks) means the node has matched the earlier ones.
        """
        from diagnostic_msgs.msg import DiagnosticArray
        seen: list[Any] = []
        sub = self.node.create_subscription(DiagnosticArray, '/diagnostics', seen.append,
                                            COLLECT)
        try:
            self.wait_until(lambda: bool(seen), timeout, 'a message on /diagnostics')
        finally:
            self.node.destroy_subscription(sub)

    # -- spinning -------------------------------------------------------------------------
    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds`` (wall clock)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, end - time.monotonic())))

    def wait_until(self, condition: Callable[[], bool], timeout: float,
                   what: str = 'condition', detail: Callable[[], str] | None = None) -> None:
        """
        Spin until ``condition()`` is true.

        :param detail: called on a timeout, its text appended to the message (e.g. a node
            process's ``output``, as it is then).
        :raises TimeoutError: ``timeout`` seconds passed first (the message names ``what``).
        """
        end = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > end:
                extra = f':\n{detail()}' if detail is not None else ''
                raise TimeoutError(f'timed out after {timeout:.1f} s waiting for {what}{extra}')
            self.executor.spin_once(timeout_sec=0.01)

    def wait_for(self, topic: str, msg_type: Any, predicate: Callable[[Any], bool] | None = None,
                 timeout: float = DEADLINE, count: int = 1) -> list[Any]:
        """
        Wait until ``count`` messages on ``topic`` satisfy ``predicate``; return them all.

        Subscribes if needed. Messages collected earlier count too: call ``clear(topic)``
        first to wait for fresh ones only.
        """
        msgs = self.subscribe(topic, msg_type)
        pred = predicate or (lambda _m: True)
        self.wait_until(lambda: sum(1 for m in msgs if pred(m)) >= count, timeout,
                        f'{count} message(s) on {topic}')
        return [m for m in msgs if pred(m)]

    # -- services and parameters ------------------------------------------------------------
    def call(self, srv_type: Any, name: str, request: Any, timeout: float = DEADLINE) -> Any:
        """Call a service (waiting for it to appear) and return the response."""
        if name not in self._clients:
            self._clients[name] = self.node.create_client(srv_type, name)
        client = self._clients[name]
        self.wait_until(client.service_is_ready, timeout, f'service {name}')
        future = client.call_async(request)
        self.wait_until(future.done, timeout, f'response from {name}')
        return future.result()

    def set_parameters(self, params: Mapping[str, Any], node: str = NODE_NAME,
                       timeout: float = DEADLINE) -> list[Any]:
        """Set remote parameters one by one; return the SetParametersResult list."""
        from rcl_interfaces.srv import SetParameters
        req = SetParameters.Request()
        req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in params.items()]
        return list(self.call(SetParameters, f'/{node.lstrip("/")}/set_parameters', req,
                              timeout).results)

    def set_parameters_atomically(self, params: Mapping[str, Any], node: str = NODE_NAME,
                                  timeout: float = DEADLINE) -> Any:
        """Set remote parameters in one atomic request; return the SetParametersResult."""
        from rcl_interfaces.srv import SetParametersAtomically
        req = SetParametersAtomically.Request()
        req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in params.items()]
        return self.call(SetParametersAtomically,
                         f'/{node.lstrip("/")}/set_parameters_atomically', req, timeout).result

    def get_parameters(self, names: Sequence[str], node: str = NODE_NAME,
                       timeout: float = DEADLINE) -> list[Any]:
        """Get remote parameter values (as Python values)."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        req = GetParameters.Request()
        req.names = list(names)
        resp = self.call(GetParameters, f'/{node.lstrip("/")}/get_parameters', req, timeout)
        return [parameter_value_to_python(v) for v in resp.values]

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> 'Probe':
        """Use as a context manager."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close on leaving the block."""
        self.close()


@contextlib.contextmanager
def sim_session(params: Mapping[str, Any] | None = None, *, params_files: Sequence[str] = (),
                remaps: Mapping[str, str] | None = None, ros_extra: Sequence[str] = (),
                exe: str | None = None, ready_topic: str | None = 'odom',
                timeout: float = DEADLINE, env: Mapping[str, str] | None = None
                ) -> Iterator[tuple[RosProcess, Probe]]:
    """
    Run a node (default: the installed sim_node) on a fresh domain with a probe beside it.

    Yields ``(process, probe)`` once a message on ``ready_topic`` arrived (None: do not wait).
    The node is stopped with SIGINT and the domain released on exit, whatever happened.
    """
    from nav_msgs.msg import Odometry
    with allocate_domain() as lease, \
            RosProcess(lease.domain_id, exe, params=params, params_files=params_files,
                       remaps=remaps, ros_extra=ros_extra, env=env) as proc, \
            Probe(lease.domain_id) as probe:
        if ready_topic is not None:
            try:
                probe.wait_for(ready_topic, Odometry, timeout=timeout)
            except TimeoutError:
                raise TimeoutError(f'node never published {ready_topic}; exit code '
                                   f'{proc.returncode}, output:\n{proc.output()}') from None
        yield proc, probe


def diagnostic_values(array: Any) -> dict[str, str]:
    """Return the key/value pairs of every status in a DiagnosticArray, merged."""
    return {kv.key: kv.value for status in array.status for kv in status.values}


def stamp_seconds(stamp: Any) -> float:
    """Return a builtin_interfaces/Time as float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_nanoseconds(stamp: Any) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def signal_name(sig: int) -> str:
    """Return a signal's name (for test ids)."""
    return signal.Signals(sig).name


def deliver(pub: Any, timeout_s: float = 0.3) -> None:
    """
    Let a just-published command reach the node before the next tick (checked afterwards).

    The node takes commands inside its tick, so a command in its reader before a tick is
    applied by that tick. A reliable ack proves the delivery, but FastDDS heartbeats can make
    the ack itself take seconds: wait for it up to ``timeout_s`` (about 100x the local delivery
    time) and go on. Callers assert which tick applied the command, so a late delivery fails
    loudly instead of passing.
    """
    pub.wait_for_all_acked(Duration(seconds=timeout_s))
