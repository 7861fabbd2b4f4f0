"""
Signal trials: start an executable, send stop signals at set moments, classify how it ended.

Shared by test_signals.py (a few trials per case) and benchmarks/bench_signals.py (many, a
table of counts). The installed sim_node, drive and record are plain console scripts whose
entry function (``robodyn_ros.cli.entry``, "main()") first blocks the stop signals and takes
them itself. A signal from that moment on must end the process with exit code 0, no traceback
and, for ``record``, a bag that opens (its metadata written). One before it (Python's start-up,
the console script's entry-point lookup) meets Python's defaults, as in any rclpy executable:
KeyboardInterrupt, or killed. Such a trial is clean when the process ended and printed no
traceback through a function of robodyn_ros. ``startup_signals`` makes the process send itself
signals as its first heavy import inside main() begins (``rclpy``), a moment no timing can aim
at reliably.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import pathlib
import re
import signal
import subprocess
import tempfile
import time
from typing import Iterator, Mapping, Sequence

from rosproc import exe_path, RosProcess

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

#: executable -> (arguments before --ros-args, the line it prints once running).
EXECUTABLES = {
    'sim_node': ((), 'at 50 Hz, frames'),
    'drive': (('--duration', '120', '--wait-subscribers', '0', '--start-delay', '0'),
              'sending on'),
    'record': (('--overwrite',), 'record: recording'),
}


@dataclasses.dataclass
class Outcome:
    """How one trial ended."""

    exe: str
    signals: tuple[int, ...]
    returncode: int
    traceback: bool
    bag_ok: bool | None  # record only: the bag opens
    output: str
    in_main: bool = True  # main() blocked the stop signals before the first one was sent
    hung: bool = False  # still running at the deadline (killed)

    @property
    def clean(self) -> bool:
        """
        In main(): exit 0, no traceback, and (record) a bag that opens.

        Before main(): the process ended with no traceback through robodyn_ros code.
        """
        if not self.in_main:
            return not self.hung and not robodyn_traceback(self.output)
        return self.returncode == 0 and not self.traceback and self.bag_ok is not False

    def describe(self) -> str:
        """Return a one-line summary (for failure messages and tables)."""
        names = '+'.join(signal.Signals(s).name for s in self.signals)
        return (f'{self.exe} {names}: rc={self.returncode} traceback={self.traceback} '
                f'bag_ok={self.bag_ok} in_main={self.in_main}')


#: A traceback's frame line: the file and the function.
_FRAME = re.compile(r'File "([^"]+)", line \d+, in (\S+)')
#: The robodyn_ros files a console script runs before its entry function (main()): the
#: script itself (``lib/robodyn_ros/EXE``) and the entry module with its imports.
_BEFORE_MAIN = re.compile(r'.*/lib/robodyn_ros/\w+|.*/robodyn_ros/(__init__|cli/__init__|'
                          r'cli/entry|node/__init__|node/cmdline)\.py')


def robodyn_traceback(output: str) -> bool:
    """
    Return whether ``output`` holds a traceback other than Python's start-up default.

    That default is a KeyboardInterrupt raised in module-level code before main() (the
    interpreter's start-up, the console script, the imports of the tiny entry module); a frame
    of any other robodyn_ros code (main() or anything it calls or imports) or another
    exception is robodyn's.
    """
    if 'Traceback' not in output:
        return False
    frames = _FRAME.findall(output)
    return 'KeyboardInterrupt' not in output or any(
        'robodyn_ros' in path and not (function == '<module>' and _BEFORE_MAIN.fullmatch(path))
        for path, function in frames)


def signal_pairs() -> Iterator[tuple[int, int]]:
    """Cycle through every ordered pair of stop signals."""
    return itertools.cycle(itertools.product(SIGNALS, SIGNALS))


def _bag_opens(path: pathlib.Path) -> bool:
    from robodyn_ros.bag import BagReader
    try:
        with BagReader(path) as reader:
            reader.topics  # noqa: B018 - opening and listing is the check
    except Exception:  # noqa: B902 - any failure to open is the finding
        return False
    return (path / 'metadata.yaml').is_file()


def signals_blocked(pid: int) -> bool:
    """Return whether process ``pid``'s main thread blocks every stop signal (/proc SigBlk)."""
    try:
        status = pathlib.Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return False
    return mask_blocks_stop_signals(int(status.split('SigBlk:', 1)[1].split()[0], 16))


def mask_blocks_stop_signals(mask: int) -> bool:
    """Return whether a signal mask (a /proc SigBlk value) blocks every stop signal."""
    return all(mask >> (sig - 1) & 1 for sig in SIGNALS)


#: The sitecustomize of ``startup_signals``: in the named executable's interpreter only, once
#: the module is first looked up, note the signal mask (/proc SigBlk, hex), then send the
#: signals to the process itself (the import then goes on as usual).
_SITECUSTOMIZE = """\
import os
import sys

_exe, _, _signals = os.environ.get('ROBODYN_TRIAL_STARTUP_SIGNALS', '').partition(':')


class _SignalOnImport:
    @classmethod
    def find_spec(cls, name, path=None, target=None):
        if name == 'rclpy':
            sys.meta_path.remove(cls)
            with open('/proc/self/status') as status:
                mask = status.read().split('SigBlk:')[1].split()[0]
            with open(os.environ['ROBODYN_TRIAL_STARTUP_NOTE'], 'a') as note:
                note.write(mask + '\\n')
            for signum in filter(None, _signals.split(',')):
                os.kill(os.getpid(), int(signum))
        return None


if sys.argv and os.path.basename(sys.argv[0]) == _exe:
    sys.meta_path.insert(0, _SignalOnImport)
"""


def startup_signals(folder: pathlib.Path, exe: str, signals: Sequence[int]) -> dict[str, str]:
    """
    Return environment variables under which ``exe`` sends itself ``signals`` in main()'s imports.

    A ``sitecustomize`` (written into ``folder``, first on PYTHONPATH) runs while the
    interpreter imports ``site``: in the process whose ``argv[0]`` is ``exe`` it waits for the
    first import of ``rclpy`` (inside main(), the executable's first heavy import), notes the
    signal mask there in ``folder / 'startup-mask'`` (one line per start, ``startup_masks``
    reads them) and sends the signals.
    """
    (folder / 'sitecustomize.py').write_text(_SITECUSTOMIZE)
    paths = (str(folder), os.environ.get('PYTHONPATH'))
    return {'PYTHONPATH': os.pathsep.join(p for p in paths if p),
            'ROBODYN_TRIAL_STARTUP_SIGNALS': f'{exe}:{",".join(str(int(s)) for s in signals)}',
            'ROBODYN_TRIAL_STARTUP_NOTE': str(folder / 'startup-mask')}


def startup_masks(folder: pathlib.Path) -> list[int]:
    """Return the signal masks ``startup_signals``'s sitecustomize noted, one per start."""
    note = folder / 'startup-mask'
    return [int(line, 16) for line in note.read_text().split()] if note.exists() else []


def in_main(pid: int) -> bool:
    """
    Return whether process ``pid`` runs main(): a Python interpreter that blocks the signals.

    (Not a shell that will exec it: bash blocks some of them for moments of its own.)
    """
    try:
        interpreter = os.path.basename(os.readlink(f'/proc/{pid}/exe'))
    except OSError:
        return False
    return interpreter.startswith('python') and signals_blocked(pid)


def wait_signals_blocked(proc: RosProcess, timeout: float) -> None:
    """Wait until the process blocks the stop signals: the first thing its main() does."""
    end = time.monotonic() + timeout
    while not in_main(proc.proc.pid):
        assert proc.returncode is None, f'exited with {proc.returncode}:\n{proc.output()}'
        assert time.monotonic() < end, f'stop signals not blocked after {timeout} s'
        _pause(proc, 0.001)


def _pause(proc: RosProcess, seconds: float) -> None:
    """Let ``seconds`` pass while watching the process (returns early if it exits)."""
    if seconds > 0.0:
        try:
            proc.wait(timeout=seconds)
        except subprocess.TimeoutExpired:
            pass


def run_trial(exe: str, domain: int, signals: Sequence[int], *, origin: str,
              delay: float = 0.0, gap: float = 0.0, timeout: float = 30.0,
              exe_dir: str | None = None, command: Sequence[str] | None = None,
              env: Mapping[str, str] | None = None) -> Outcome:
    """
    Start ``exe``, send ``signals`` (``gap`` s apart), wait for the exit, classify it.

    :param origin: the first signal goes ``delay`` s after this moment: ``'exec'`` the
        process was started (``Popen`` returned; the outcome notes whether main() had
        blocked the stop signals by the first signal), ``'blocked'`` it blocks them (main()'s
        first statement, ``cmdline.stop_on_signals``), ``'ready'`` it printed its running
        line. No signal at all with ``signals=()`` (``startup_signals`` sends them).
    :param exe_dir: where the executables are (default: this checkout's, ``exe_path``).
    :param command: the words that start ``exe`` instead of its path (``./robodyn run exe``).
    :param env: extra environment variables for the process.
    """
    args, ready = EXECUTABLES.get(exe, ((), ''))  # another executable: ``command`` names it
    with tempfile.TemporaryDirectory(prefix='signal-trial-') as tmp:
        bag = pathlib.Path(tmp) / 'bag'
        if exe == 'record':
            args = (*args, '-o', str(bag))
        words = list(command or [str(pathlib.Path(exe_dir) / exe) if exe_dir else exe_path(exe)])
        with RosProcess(domain, words[0], args=(*words[1:], *args), env=env) as proc:
            if origin == 'ready':
                proc.wait_for_output(ready, timeout=timeout)
            elif origin == 'blocked':
                wait_signals_blocked(proc, timeout)
            _pause(proc, delay)
            # Read before the signal: once main() blocked them, they stay blocked to the exit.
            started = origin != 'exec' or not signals or in_main(proc.proc.pid)
            for index, sig in enumerate(signals):
                if index:
                    _pause(proc, gap)
                if proc.returncode is None:
                    proc.proc.send_signal(sig)
            hung = False
            try:
                rc = proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                hung = True
                rc = proc.stop(signal.SIGKILL)
            out = proc.output()
        bag_ok = _bag_opens(bag) if exe == 'record' else None
    return Outcome(exe, tuple(signals), rc, 'Traceback' in out, bag_ok, out, started, hung)
