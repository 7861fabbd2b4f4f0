"""
Stop signals at any moment end sim_node, drive and record with exit 0 and no traceback.

Pairs of SIGINT / SIGTERM / SIGHUP (every ordered pair in turn) at gaps from 0 to 300 ms once
the process runs, and single signals from 0 to 1 s after its code blocked the stop signals
(its first statement: the imports, rclpy's start and the node's construction come after).
record's bag must open afterwards. A few trials per case here; benchmarks/bench_signals.py runs
many and prints the counts.
"""

import signal

import pytest
from rosproc import allocate_domain
from signal_trials import run_trial, signal_pairs, SIGNALS, signals_blocked

pytestmark = pytest.mark.dds

PAIR_GAPS = {'sim_node': (0.0, 0.02, 0.1, 0.3), 'drive': (0.0, 0.1), 'record': (0.0, 0.1)}
SINGLE_DELAYS = {'sim_node': (0.0, 0.05, 0.2, 0.5, 1.0), 'drive': (0.0, 0.3),
                 'record': (0.0, 0.3)}


@pytest.fixture(scope='module')
def domain():
    """One domain for the short-lived processes of this module."""
    with allocate_domain() as lease:
        yield lease.domain_id


@pytest.mark.parametrize('exe', ['sim_node', 'drive', 'record'])
def test_signal_pairs_while_running_exit_cleanly(domain, exe):
    pairs = signal_pairs()
    outcomes = [run_trial(exe, domain, next(pairs), origin='ready', gap=gap)
                for gap in PAIR_GAPS[exe]]
    bad = [o for o in outcomes if not o.clean]
    assert not bad, '\n\n'.join(f'{o.describe()}\n{o.output}' for o in bad)


@pytest.mark.parametrize('exe', ['sim_node', 'drive', 'record'])
def test_single_signals_from_the_start_exit_cleanly(domain, exe):
    outcomes = [run_trial(exe, domain, (SIGNALS[i % len(SIGNALS)],), origin='blocked',
                          delay=delay)
                for i, delay in enumerate(SINGLE_DELAYS[exe])]
    bad = [o for o in outcomes if not o.clean]
    assert not bad, '\n\n'.join(f'{o.describe()}\n{o.output}' for o in bad)


def test_signals_blocked_reads_the_mask_of_a_process():
    # The origin of the single-signal trials: this test process does not block them.
    import os
    assert not signals_blocked(os.getpid())
    old = signal.pthread_sigmask(signal.SIG_BLOCK, SIGNALS)
    try:
        assert signals_blocked(os.getpid())
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
