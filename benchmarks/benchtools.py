"""Helpers the benchmark scripts share: a plain-text table, a best-of timer, a process's CPU."""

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
