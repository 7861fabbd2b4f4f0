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


def test_scene_draws_map_footprint_trail_and_scan_at_a_time():
    """draw_scene: a robot driving +x at 1 m/s, a beam straight ahead and one to its left."""
    from types import SimpleNamespace

    import matplotlib.pyplot as plt
    import numpy as np
    from robodyn_ros.cli.plot import draw_scene
    t_ns = np.arange(0, 3_000_000_001, 500_000_000)  # 0 .. 3 s
    pose = np.column_stack([t_ns * 1e-9, np.zeros(len(t_ns)), np.zeros(len(t_ns))])
    result = SimpleNamespace(t_ns=t_ns, t=t_ns * 1e-9, pose=pose, truth=None,
                             spec=SimpleNamespace(footprint_radius=0.25))
    scan = SimpleNamespace(ranges=[2.0, float('inf'), 0.5], angle_min=0.0,
                           angle_increment=np.pi / 4, range_min=0.1, range_max=10.0)
    scans = SimpleNamespace(stamps=np.array([0, 1_000_000_000]), messages=(scan, scan))
    run = SimpleNamespace(robot='', result=result, config=None)
    grid = (np.zeros((4, 6), dtype=np.int8), 0.5, (-1.0, -1.0, 0.0))  # 3 m x 2 m
    fig, ax = plt.subplots()
    draw_scene(ax, [run], (grid, {'': scans}), at=1.2)  # the pose of t = 1.0 s
    disc = ax.patches[0]
    assert disc.center == (1.0, 0.0) and disc.radius == 0.25
    trail = ax.lines[0].get_xydata()
    assert np.array_equal(trail[:, 0], [0.0, 0.5, 1.0])
    # From (1, 0) heading 0: 2 m ahead, nothing at 45 deg, 0.5 m at 90 deg.
    assert np.allclose(ax.collections[0].get_offsets(), [[3.0, 0.0], [1.0, 0.5]], atol=1e-12)
    assert list(ax.images[0].get_extent()) == [-1.0, 2.0, -1.0, 1.0]
    plt.close(fig)
