"""
What every chapter example shares: its command line, a headless figure, a table, its numbers.

Each example is run as ``python examples/<name>.py [--out DIR] [--quick]``: it writes
``DIR/<name>.png`` (matplotlib's Agg backend: no display needed) and ``DIR/<name>.json`` (the
numbers it printed, for test/test_examples.py to check against closed forms) and prints its
table. ``--quick`` shrinks the sizes the timings use (the test runs that way).
"""

import argparse
import json
import pathlib

import matplotlib

matplotlib.use('Agg')  # headless: before pyplot is imported anywhere

import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)

__all__ = ['parse_args', 'plt', 'print_table', 'save']


def parse_args(description, argv=None, add_arguments=None):
    """Return the options every example takes (--out, --quick), and its own ones."""
    parser = argparse.ArgumentParser(description=description)
    if add_arguments is not None:
        add_arguments(parser)
    parser.add_argument('--out', default='.', type=pathlib.Path,
                        help='directory for the figure and the numbers (default: here)')
    parser.add_argument('--quick', action='store_true',
                        help='smaller problem sizes for the timings (what the test runs)')
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    return args


def print_table(title, header, rows):
    """Print a plain-text table with right-aligned columns."""
    cells = [[str(c) for c in row] for row in rows]
    widths = [max(len(str(h)), *(len(r[i]) for r in cells)) for i, h in enumerate(header)]
    print(f'\n{title}')
    print('  '.join(str(h).rjust(w) for h, w in zip(header, widths)))
    print('  '.join('-' * w for w in widths))
    for row in cells:
        print('  '.join(c.rjust(w) for c, w in zip(row, widths)))


def annotate(ax, **settings):
    """Set an axis' labels, title and the like (``ax.set``) and draw its legend."""
    ax.set(**settings)
    ax.legend(fontsize=8)


def save(args, name, fig, numbers):
    """Write the figure and the numbers of an example; return the figure's path."""
    png = args.out / f'{name}.png'
    fig.savefig(png, dpi=110, bbox_inches='tight')
    plt.close(fig)
    (args.out / f'{name}.json').write_text(json.dumps(numbers, indent=1, sort_keys=True))
    print(f'\nwrote {png} and {name}.json')
    return png
