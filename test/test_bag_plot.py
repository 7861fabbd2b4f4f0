"""The plot executable draws a golden bag headless; the progress bar needs a terminal."""

import io
from pathlib import Path
import subprocess
import sys

import matplotlib.image
from robodyn_ros.cli.common import ProgressBar

REPO = Path(__file__).resolve().parent.parent


def test_plot_golden_bag(tmp_path):
    out = tmp_path / 'fig8.png'
    run = subprocess.run([sys.executable, '-m', 'robodyn_ros.cli.plot',
                          str(REPO / 'test' / 'data' / 'diff_drive_figure_eight'),
                          '--command', 'cmd_vel', '-o', str(out)],
                         capture_output=True, text=True, timeout=120, env={'PATH': '/usr/bin'})
    assert run.returncode == 0, run.stderr
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    height, width, _ = matplotlib.image.imread(out).shape
    assert (width, height) == (1320, 935)
    # A lower speed limit: the replay leaves the recorded path; the figure is still written.
    out.unlink()
    slow = subprocess.run([sys.executable, '-m', 'robodyn_ros.cli.plot',
                           str(REPO / 'test' / 'data' / 'diff_drive_figure_eight'),
                           '--command', 'cmd_vel', '-p', 'linear.x.max_velocity:=0.1',
                           '-o', str(out)],
                          capture_output=True, text=True, timeout=120, env={'PATH': '/usr/bin'})
    assert slow.returncode == 1, slow.stdout + slow.stderr
    assert 'plot: the replay: max ' in slow.stderr and ': FAIL' in slow.stderr
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    bad = subprocess.run([sys.executable, '-m', 'robodyn_ros.cli.plot', str(tmp_path / 'none'),
                          '-o', str(out)], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.startswith('plot: error:')


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_only_on_a_terminal():
    pipe, tty = io.StringIO(), _Tty()
    for stream in (pipe, tty):
        bar = ProgressBar('replay', stream)
        bar(5000, 20000)
        bar(20000, 20000)
    assert pipe.getvalue() == ''
    assert '5000/20000 ticks' in tty.getvalue() and tty.getvalue().endswith('\n')
