"""Helpers the benchmark scripts share: a table, a best-of timer, CPU figures, a child's spin."""

import math
import pathlib
import time


def table(title, header, rows):
    """Print a plain-text table."""
    widths = [max(len(str(c)) for c in col) for col in zip(header, *rows)]
    print(f'\n{title}')
    print('  '.join(str(h).rjust(w) for h, w in zip(header, widths)))
    print('  '.join('-' * w for w in widths))
    for row in rows:
        print('  '.join(str(c).rjust(w) for c, w in zip(row, widths)))


def best_time(fn, repeats=5):
    """Return the best wall time of fn() over a few repeats [s], after one warm-up call."""
    fn()  # warm-up (caches, first-touch memory)
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def cpu_ns(pid: int) -> int:
    """Return CPU time [ns] of every thread of a process so far."""
    total = 0
    for task in pathlib.Path(f'/proc/{pid}/task').iterdir():
        try:
            total += int((task / 'schedstat').read_text().split()[0])
        except (OSError, ValueError):
            pass
    return total


def cpu_figures(cpu: int, wall: float, rate: float) -> dict:
    """Return CPU [ns] over ``wall`` [s] at ``rate`` [Hz] as us per tick and % of a core."""
    return {'cpu_tick_us': cpu / (rate * wall) * 1e-3, 'cpu_pct': cpu / (wall * 1e9) * 100}


def spin_child(node) -> None:
    """Spin a child-mode rclpy node until Ctrl-C or SIGTERM, then shut down cleanly."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
