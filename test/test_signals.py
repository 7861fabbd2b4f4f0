"""
Stop signals at any moment end sim_node, drive and record with exit 0 and no traceback.

Pairs of SIGINT / SIGTERM / SIGHUP (every ordered pair in turn) at gaps from 0 to 300 ms once
the process runs and from its start, and single signals from 0 to 1 s after its start: the
moment it blocks the stop signals, which the installed launchers do before the interpreter
starts (robodyn_ros/cli/launchers.py), so the first delays fall in Python's start-up. Signals
the interpreter sends itself in its ``site`` start-up (``startup_signals``) are the earliest a
Python process can be hit at, deterministically; the only earlier moment is ``env``'s own
start-up before its block (microseconds; benchmarks/bench_signals.py's ``exec`` cases count
it). record's bag must open afterwards. ``./robodyn run`` takes them from its start too, and
what it starts otherwise gets the signals unblocked. A few trials per case here;
bench_signals runs many and prints the counts.
"""

import os
import pathlib
import signal

import pytest
from rosproc import allocate_domain, exe_path, package_prefix
from signal_trials import (mask_blocks_stop_signals, run_trial, signal_pairs, SIGNALS,
                           signals_blocked, startup_masks, startup_signals)

pytestmark = pytest.mark.dds

REPO = pathlib.Path(__file__).resolve().parent.parent
PAIR_GAPS = {'sim_node': (0.0, 0.02, 0.1, 0.3), 'drive': (0.0, 0.1), 'record': (0.0, 0.1)}
STARTUP_PAIR_GAPS = {'sim_node': (0.0, 0.05, 0.3), 'drive': (0.02,), 'record': (0.02,)}
SINGLE_DELAYS = {'sim_node': (0.0, 0.02, 0.05, 0.2, 0.5, 1.0), 'drive': (0.0, 0.3),
                 'record': (0.0, 0.3)}
INT, TERM, HUP = SIGNALS
STARTUP_SIGNALS = {'sim_node': ((INT,), (TERM,), (HUP,), (INT, TERM, HUP), (TERM, TERM)),
                   'drive': ((TERM,), (INT, HUP)), 'record': ((HUP,), (TERM, INT))}


@pytest.fixture(scope='module')
def domain():
    """One domain for the short-lived processes of this module."""
    with allocate_domain() as lease:
        yield lease.domain_id


def _assert_clean(outcomes):
    bad = [o for o in outcomes if not o.clean]
    assert not bad, '\n\n'.join(f'{o.describe()}\n{o.output}' for o in bad)


@pytest.mark.parametrize('exe', ['sim_node', 'drive', 'record'])
def test_signal_pairs_while_running_exit_cleanly(domain, exe):
    pairs = signal_pairs()
    _assert_clean([run_trial(exe, domain, next(pairs), origin='ready', gap=gap)
                   for gap in PAIR_GAPS[exe]])


@pytest.mark.parametrize('exe', ['sim_node', 'drive', 'record'])
def test_signal_pairs_from_the_start_exit_cleanly(domain, exe):
    pairs = signal_pairs()
    _assert_clean([run_trial(exe, domain, next(pairs), origin='blocked', gap=gap)
                   for gap in STARTUP_PAIR_GAPS[exe]])


@pytest.mark.parametrize('exe', ['sim_node', 'drive', 'record'])
def test_single_signals_from_the_start_exit_cleanly(domain, exe):
    _assert_clean([run_trial(exe, domain, (SIGNALS[i % len(SIGNALS)],), origin='blocked',
                             delay=delay)
                   for i, delay in enumerate(SINGLE_DELAYS[exe])])


@pytest.mark.parametrize('exe', ['sim_node', 'drive', 'record'])
def test_signals_in_the_interpreter_start_up_exit_cleanly(domain, exe, tmp_path):
    """
    Signals sent in ``site`` (before the executable's script runs) end it cleanly.

    With a plain console script (``#!python`` and an entry-point lookup) SIGINT is a
    KeyboardInterrupt traceback here and SIGTERM / SIGHUP kill the process.
    """
    outcomes = []
    for index, signals in enumerate(STARTUP_SIGNALS[exe]):
        folder = tmp_path / str(index)
        folder.mkdir()
        outcomes.append(run_trial(exe, domain, (), origin='exec',
                                  env=startup_signals(folder, exe, signals)))
        masks = startup_masks(folder)
        assert len(masks) == 1, f'the start-up hook ran {len(masks)} times'
        assert mask_blocks_stop_signals(masks[0]), hex(masks[0])
    _assert_clean(outcomes)


def test_installed_launchers_block_the_stop_signals_only():
    """sim_node, drive and record start under ``env --block-signal``; the others as usual."""
    for exe in ('sim_node', 'drive', 'record'):
        first = pathlib.Path(exe_path(exe)).read_text().split('\n', 1)[0]
        assert first.startswith('#!/usr/bin/env -S --block-signal=INT,TERM,HUP '), first
    for exe in ('replay', 'regress', 'plot', 'recover', 'view'):
        first = pathlib.Path(exe_path(exe)).read_text().split('\n', 1)[0]
        assert '--block-signal' not in first and first.startswith('#!'), first


def _robodyn_route() -> pathlib.Path:
    """Return ./robodyn if these tests run through it (its environment), else skip."""
    venv = os.environ.get('VIRTUAL_ENV')
    if not venv or pathlib.Path(venv) != package_prefix():
        pytest.skip('not run through ./robodyn (the PyPI route): its executables are not '
                    'the ones under test')
    return REPO / 'robodyn'


def test_robodyn_run_exits_cleanly_on_signals_from_its_start(domain):
    """A signal in ./robodyn's set-up check stays pending and is sim_node's clean stop."""
    robodyn = _robodyn_route()
    pairs = signal_pairs()
    outcomes = [run_trial('sim_node', domain, (SIGNALS[i % len(SIGNALS)],), origin='blocked',
                          delay=delay, command=[str(robodyn), 'run', 'sim_node'])
                for i, delay in enumerate((0.0, 0.05, 0.15, 0.4))]
    outcomes += [run_trial('record', domain, next(pairs), origin='blocked', gap=0.05,
                           command=[str(robodyn), 'run', 'record'])]
    _assert_clean(outcomes)


def test_robodyn_starts_everything_else_with_the_signals_unblocked(domain, tmp_path):
    """What ./robodyn starts that does not take the stop signals itself gets them unblocked."""
    robodyn = _robodyn_route()
    masks = {}
    for exe, command in (('replay', ['run', 'replay', '--help']),
                         ('sim_node', ['run', 'sim_node'])):
        folder = tmp_path / exe
        folder.mkdir()
        outcome = run_trial(exe, domain, (), origin='exec', command=[str(robodyn), *command],
                            env=startup_signals(folder, exe, (TERM,) if exe == 'sim_node' else ()))
        assert outcome.returncode == 0, outcome.output
        masks[exe] = startup_masks(folder)
    stop_mask = sum(1 << (sig - 1) for sig in SIGNALS)
    assert len(masks['replay']) == 1 and not masks['replay'][0] & stop_mask, masks
    assert len(masks['sim_node']) == 1 and mask_blocks_stop_signals(masks['sim_node'][0]), masks


def test_signals_blocked_reads_the_mask_of_a_process():
    # The origin of the single-signal trials: this test process does not block them.
    assert not signals_blocked(os.getpid())
    old = signal.pthread_sigmask(signal.SIG_BLOCK, SIGNALS)
    try:
        assert signals_blocked(os.getpid())
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
