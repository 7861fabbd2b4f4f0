"""
Installed launchers of the executables that take the stop signals themselves (``cli/entry.py``).

setuptools writes a console script as ``#!<python>`` plus an ``importlib.metadata`` lookup of
its entry point. A SIGINT, SIGTERM or SIGHUP that arrives before ``run_main`` runs (Python's
start-up, ``site``, that lookup: up to about 0.15 s) meets Python's defaults: a
KeyboardInterrupt traceback, or the process killed. setup.py therefore has each console script
of ``robodyn_ros.cli.entry`` (sim_node, drive, record) written as a launcher: the same
interpreter, started by coreutils ``env --block-signal`` with the stop signals blocked. A
signal from then on stays pending, across ``exec`` and the interpreter's start-up, until the
sigwait thread of ``node.cmdline.stop_on_signals`` takes it as a stop request. That is the
mask ``run_main`` sets anyway, so nothing changes after its first statement. The executables
start no child processes; a program started under such a mask on purpose unblocks the signals
first (``env --default-signal``, as the ``robodyn`` script does for what it starts).

The window left is ``env``'s own start-up before its ``sigprocmask`` (the dynamic loader and
libc: well under a millisecond of CPU, longer if the new process waits for a CPU): only the
parent can block a signal before the new program's first instruction.

Standard library only (``node.cmdline`` imports nothing else at module level): setup.py imports
this module at install time (``setup.py develop`` / ``pip install -e``, colcon's
``setup.py install`` and ``develop`` for ``--symlink-install``).
"""

import re
import shlex
import signal

from robodyn_ros.node.cmdline import STOP_SIGNALS

#: The module whose functions are the signal-safe entries (``run_main``).
ENTRY_MODULE = 'robodyn_ros.cli.entry'
#: coreutils env (``--block-signal`` since 8.31; Ubuntu 24.04 has 9.4).
ENV = '/usr/bin/env'
#: The longest ``#!`` line that every Linux kernel reads whole (BINPRM_BUF_SIZE was 128 before
#: Linux 5.1; a longer line is cut there and the interpreter path with it).
SHEBANG_LIMIT = 127
#: What ``env -S`` passes through unchanged (no quotes, ``$``, ``\``, ``#``).
_ENV_S_SAFE = re.compile(r'[A-Za-z0-9_./+,:=@%-]+( [A-Za-z0-9_./+,:=@%-]+)*')
#: A header line saying a script is one of these launchers (``robodyn`` reads the first line).
MARK = '--block-signal='


def blocked_signals() -> str:
    """Return the stop signals as ``env --block-signal`` takes them: ``INT,TERM,HUP``."""
    return ','.join(signal.Signals(sig).name[len('SIG'):] for sig in STOP_SIGNALS)


def launcher_text(interpreter: str, module: str, function: str) -> str:
    """
    Return a script that runs ``module.function()`` under ``interpreter``, STOP_SIGNALS blocked.

    :param interpreter: the interpreter's command line as in a ``#!`` line (what setuptools
        wrote after ``#!``).
    :param module: the module to import; ``function``: its function to call, whose return
        value is the exit status.
    :returns: ``#!/usr/bin/env -S --block-signal=... <interpreter>`` and the body; or, when
        that line would be too long for the kernel or ``env -S`` would alter the command line,
        a ``/bin/sh`` script that execs the same ``env`` command (the shell's start-up comes
        before the block then: a millisecond or so).
    """
    body = (f'import sys\n\nfrom {module} import {function}\n\n'
            f"if __name__ == '__main__':\n    sys.exit({function}())\n")
    note = ('# robodyn_ros launcher (written by setup.py, see robodyn_ros/cli/launchers.py):\n'
            '# the stop signals are blocked before the interpreter starts; run_main takes them.\n')
    shebang = f'#!{ENV} -S {MARK}{blocked_signals()} {interpreter}'
    if len(shebang.encode()) <= SHEBANG_LIMIT and _ENV_S_SAFE.fullmatch(interpreter):
        return f'{shebang}\n{note}{body}'
    command = ' '.join(shlex.quote(arg) for arg in shlex.split(interpreter))
    # The shell reads line 2 as `exec ...`; Python reads lines 2-3 as a string statement.
    return (f"#!/bin/sh\n'''exec' {ENV} {MARK}{blocked_signals()} {command} \"$0\" \"$@\"\n"
            f"' '''\n{note}{body}")


def entry_functions(console_scripts: list[str]) -> dict[str, str]:
    """Return {script name: function} of the ``name = robodyn_ros.cli.entry:function`` specs."""
    found = {}
    for spec in console_scripts:
        name, target = (part.strip() for part in spec.split('=', 1))
        module, _, function = target.partition(':')
        if module.strip() == ENTRY_MODULE:
            found[name] = function.strip()
    return found


def adapt(script_name: str, contents: str, console_scripts: list[str]) -> str:
    """
    Return what to install for setuptools' script ``script_name`` with text ``contents``.

    The launcher, if the script is one of ENTRY_MODULE's (with the interpreter of setuptools'
    ``#!`` line); otherwise ``contents`` unchanged.
    """
    function = entry_functions(console_scripts).get(script_name)
    first = contents.split('\n', 1)[0]
    if function is None or not first.startswith('#!'):
        return contents
    return launcher_text(first[2:].strip(), ENTRY_MODULE, function)
