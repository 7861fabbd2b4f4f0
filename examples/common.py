"""
What every chapter example shares: its command line, a headless figure, a table, its numbers.

Each example is run as ``python examples/<name>.py [--out DIR] [--quick]``: it writes
``DIR/<name>.png`` (matplotlib's Agg backend: no display needed) and ``DIR/<name>.json`` (the
numbers it printed, for test/test_examples.py to check against closed forms) and prints its
table. ``--quick`` shrinks the sizes the timings use (the test runs that way).

In a notebook (each script's paired ``.ipynb``, in a Jupyter kernel) the figures are shown
inline, the options come from the environment variable ROBODYN_EXAMPLE_ARGS (e.g. ``--quick
--out DIR``; the kernel's own command line is not the example's) and nothing is written
without ``--out``.
"""

import argparse
import json
import os
import pathlib
import shlex
import sys

import matplotlib

IN_NOTEBOOK = 'ipykernel' in sys.modules
if not IN_NOTEBOOK:
    matplotlib.use('Agg')  # headless: before pyplot is imported anywhere

import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)

__all__ = ['parse_args', 'plt', 'print_table', 'save']


def parse_args(doc, argv=None, add_arguments=None):
    """Return the options every example takes (--out, --quick), and its own ones."""
    parser = argparse.ArgumentParser(description=(doc or '').strip().split('\n')[0])
    if add_arguments is not None:
        add_arguments(parser)
    parser.add_argument('--out', default=None if IN_NOTEBOOK else '.', type=pathlib.Path,
                        help='directory for the figure and the numbers (default: here)')
    parser.add_argument('--quick', action='store_true',
                        help='smaller problem sizes for the timings (what the test runs)')
    if argv is None and IN_NOTEBOOK:
        argv = shlex.split(os.environ.get('ROBODYN_EXAMPLE_ARGS', ''))
    args = parser.parse_args(argv)
    if args.out is not None:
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
    """Write the figure and the numbers of an example (show it in a notebook); the PNG path."""
    if IN_NOTEBOOK:
        plt.show()
        if args.out is None:
            return None
    png = args.out / f'{name}.png'
    fig.savefig(png, dpi=110, bbox_inches='tight')
    plt.close(fig)
    (args.out / f'{name}.json').write_text(json.dumps(numbers, indent=1, sort_keys=True))
    print(f'\nwrote {png} and {name}.json')
    return png
