"""
The launchers setup.py writes for sim_node, drive and record (robodyn_ros/cli/launchers.py).

Each is run here for real, with a probe module as its entry: the interpreter must start with
SIGINT, SIGTERM and SIGHUP blocked, a signal sent in its start-up must still be pending when
the entry runs, and arguments must pass through, in both forms (the ``env -S`` ``#!`` line, and
the ``/bin/sh`` one for an interpreter path too long for the kernel's ``#!`` buffer or with a
space).
"""

import os
import pathlib
import signal
import subprocess
import sys

import pytest
from robodyn_ros.cli import launchers
from signal_trials import mask_blocks_stop_signals, startup_signals

CONSOLE_SCRIPTS = ['sim_node = robodyn_ros.cli.entry:sim_node',
                   'record = robodyn_ros.cli.entry:record',
                   'replay = robodyn_ros.cli.replay:main']
PROBE = """\
import signal
import sys


def main():
    with open('/proc/self/status') as status:
        fields = dict(line.split(':', 1) for line in status.read().splitlines())
    print(fields['SigBlk'].strip(), fields['SigPnd'].strip(), fields['ShdPnd'].strip(),
          ' '.join(sys.argv[1:]))
    return 3
"""


def test_entry_scripts_become_launchers_with_setuptools_interpreter():
    wrapper = '#!/opt/py/bin/python3\n# EASY-INSTALL-ENTRY-SCRIPT\nimport sys\n'
    text = launchers.adapt('sim_node', wrapper, CONSOLE_SCRIPTS)
    first, rest = text.split('\n', 1)
    assert first == '#!/usr/bin/env -S --block-signal=INT,TERM,HUP /opt/py/bin/python3'
    assert 'from robodyn_ros.cli.entry import sim_node\n' in rest
    assert 'sys.exit(sim_node())' in rest
    assert launchers.adapt('replay', wrapper, CONSOLE_SCRIPTS) == wrapper
    assert launchers.adapt('sim_node', 'no header\n', CONSOLE_SCRIPTS) == 'no header\n'
    assert launchers.entry_functions(CONSOLE_SCRIPTS) == {'sim_node': 'sim_node',
                                                          'record': 'record'}
    assert launchers.blocked_signals() == 'INT,TERM,HUP'


def _run_launcher(tmp_path: pathlib.Path, interpreter: str, signals=()) -> tuple[str, list]:
    """Write the launcher of probe.main under ``interpreter``, run it; return (form, fields)."""
    (tmp_path / 'probe.py').write_text(PROBE)
    script = tmp_path / 'probe_exe'
    text = launchers.launcher_text(interpreter, 'probe', 'main')
    script.write_text(text)
    script.chmod(0o755)
    env = dict(os.environ)
    env.update(startup_signals(tmp_path, 'probe_exe', signals))
    env['PYTHONPATH'] = os.pathsep.join((str(tmp_path), env['PYTHONPATH']))
    result = subprocess.run([str(script), 'a b', '$HOME'], env=env, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 3, result.stdout + result.stderr
    fields = result.stdout.split(' ', 3)
    return text.split('\n', 1)[0], fields


@pytest.mark.parametrize('form', ['env -S', 'sh, long path', 'sh, space'])
def test_launcher_starts_the_interpreter_with_the_stop_signals_blocked(tmp_path, form):
    interpreter = sys.executable
    if form != 'env -S':
        # A path the kernel cannot take whole after "#!/usr/bin/env -S ...", or that env -S
        # would split: a symlink to this interpreter (stdlib only is needed).
        folder = tmp_path / ('d' * 120 if form == 'sh, long path' else 'with space')
        folder.mkdir()
        (folder / 'python3').symlink_to(sys.executable)
        interpreter = str(folder / 'python3')
        if form == 'sh, space':
            interpreter = f'"{interpreter}"'  # as setuptools quotes it
    first, fields = _run_launcher(tmp_path, interpreter, (signal.SIGTERM, signal.SIGHUP))
    blocked, pending, shared, args = fields
    assert first == ('#!/bin/sh' if form != 'env -S' else
                     f'#!/usr/bin/env -S --block-signal=INT,TERM,HUP {interpreter}')
    assert mask_blocks_stop_signals(int(blocked, 16))
    # The signals sent in the interpreter's start-up are still pending for the entry.
    pending_mask = int(pending, 16) | int(shared, 16)
    assert pending_mask >> (signal.SIGTERM - 1) & 1 and pending_mask >> (signal.SIGHUP - 1) & 1
    assert not pending_mask >> (signal.SIGINT - 1) & 1
    assert args.strip() == 'a b $HOME'
