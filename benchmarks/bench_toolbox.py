"""
Benchmark of the textbook toolbox: exact steps vs RK4, the adaptive reference vs the arc.

The numpy floor is measured in the same run; prints tables, asserts nothing.

Run with ``./robodyn bench bench_toolbox`` (about a minute). Tables:

1. Per model, RK4 against the model's exact zero-order-hold step: the largest state error
   after 100 held random inputs (the exact step is the truth there), and the time per step,
   single robot (``Simulator.step``, the node's per-tick call, and the checked ``step()``)
   and batched (``rollout`` of B = 10 000, per robot-step).
2. The adaptive reference (rk45, dop853, lsoda at three tolerances) against the unicycle's
   exact arc over 50 steps of 0.1 s: error, right-hand-side evaluations per step, time per
   step.
3. The numpy floor: one ufunc call on a 3-vector (the least a numpy single-robot step can
   cost) and one add over a (B, 3) batch per robot (the least a batched step costs).
"""

import dataclasses
import math
import os
import platform

from benchtools import best_time, table
import numpy as np
from robodyn_ros.core import ADAPTIVE_METHODS, CountingRhs, get_model, rollout, Simulator, step

MODELS = ('unicycle', 'diff_drive', 'bicycle', 'unicycle_dynamic', 'double_integrator')
BATCH = 10_000


def random_inputs(name, rng, shape):
    """Return inputs in each model's useful range."""
    if name == 'bicycle':
        return np.stack([rng.uniform(-1, 1, shape), rng.uniform(-0.6, 0.6, shape)], axis=-1)
    if name == 'diff_drive':
        return rng.uniform(-15, 15, shape + (2,))
    return rng.uniform(-1, 1, shape + (2,))


def exact_vs_rk4_table():
    """Print RK4's error against the exact step, and the time per step of both."""
    rng = np.random.default_rng(1)
    rows = []
    for name in MODELS:
        model = get_model(name)
        x0 = np.full(model.n_states, 0.2)
        controls = random_inputs(name, rng, (100,))
        errors = []
        for dt in (0.1, 0.01):
            exact = rollout(model, x0, controls, dt, method='exact')
            rk4 = rollout(model, x0, controls, dt, method='rk4')
            diff = rk4 - exact
            if model.heading_index is not None:
                diff[:, 2] = np.remainder(diff[:, 2] + math.pi, 2 * math.pi) - math.pi
            errors.append(np.max(np.abs(diff)))
        times = {}
        u = controls[0]
        for method in ('exact', 'rk4'):
            sim = Simulator(name, method=method)
            calls = 2000

            def run_sim(sim=sim):
                for _ in range(calls):
                    sim.step(u, 0.02)
            times[f'sim {method}'] = best_time(run_sim) / calls * 1e6

            def run_step(method=method):
                for _ in range(calls // 4):
                    step(model, x0, u, 0.02, method=method)
            times[f'step {method}'] = best_time(run_step) / (calls // 4) * 1e6
            xb = np.tile(x0, (BATCH, 1))
            ub = np.tile(controls[:20], (1, 1))
            times[f'batch {method}'] = best_time(
                lambda method=method: rollout(model, xb, ub, 0.02, method=method), 3) \
                / (BATCH * 20) * 1e9
        rows.append([name, f'{errors[0]:.1e}', f'{errors[1]:.1e}',
                     f'{times["sim exact"]:.2f}', f'{times["sim rk4"]:.2f}',
                     f'{times["step exact"]:.1f}', f'{times["step rk4"]:.1f}',
                     f'{times["batch exact"]:.1f}', f'{times["batch rk4"]:.1f}'])
    table('1. Exact zero-order-hold step vs RK4: RK4 error after 100 held random inputs '
          '(vs the exact step), time per step',
          ['model', 'rk4 err dt=0.1', 'rk4 err dt=0.01', 'Simulator exact [us]',
           'Simulator rk4 [us]', 'step() exact [us]', 'step() rk4 [us]',
           'batch exact [ns/robot-step]', 'batch rk4 [ns/robot-step]'], rows)


def adaptive_table():
    """Print the adaptive methods against the exact arc of the unicycle."""
    x0, n_steps, dt = np.array([0.4, -1.3, 2.9]), 50, 0.1
    controls = np.tile([0.5, 0.8], (n_steps, 1))
    exact = rollout('unicycle', x0, controls, dt, method='exact')
    rows = []
    for method in (*ADAPTIVE_METHODS, 'rk4'):
        for rtol in ((1e-6, 1e-9, 1e-12) if method in ADAPTIVE_METHODS else (None,)):
            f = CountingRhs(get_model('unicycle').f)
            model = dataclasses.replace(get_model('unicycle'), f=f)
            tol = {} if rtol is None else {'rtol': rtol, 'atol': rtol * 1e-2}
            states = rollout(model, x0, controls, dt, method=method, **tol)
            calls = f.calls
            seconds = best_time(lambda: rollout(model, x0, controls, dt, method=method, **tol),
                                3)
            err = np.max(np.hypot(*(states[:, :2] - exact[:, :2]).T))
            rows.append([method, '-' if rtol is None else f'{rtol:g}', f'{err:.1e}',
                         f'{calls / n_steps:.1f}', f'{seconds / n_steps * 1e6:.0f}'])
    exact_time = best_time(lambda: rollout('unicycle', x0, controls, dt, method='exact'))
    rows.append(['exact', '-', '0', '0', f'{exact_time / n_steps * 1e6:.1f}'])
    table(f'2. Adaptive reference vs the exact arc: unicycle, {n_steps} steps of {dt} s at '
          '(0.5 m/s, 0.8 rad/s); atol = rtol / 100',
          ['method', 'rtol', 'position error [m]', 'f evals / step', 'time / step [us]'], rows)


def floor_table():
    """Print what numpy costs at the least, single and batched."""
    a, b = np.ones(3), np.ones(3)
    calls = 20000

    def single():
        for _ in range(calls):
            np.add(a, b)
    xa, xb = np.ones((BATCH, 3)), np.ones((BATCH, 3))
    table('3. numpy floor (same run)', ['operation', 'time'],
          [['np.add on a 3-vector [us/call]', f'{best_time(single) / calls * 1e6:.2f}'],
           [f'np.add on ({BATCH}, 3) [ns/robot]',
            f'{best_time(lambda: np.add(xa, xb), 20) / BATCH * 1e9:.2f}']])


def main():
    """Print the tables."""
    print(f'bench_toolbox on {platform.machine()}, {os.cpu_count()} CPUs, numpy '
          f'{np.__version__}, Python {platform.python_version()}')
    exact_vs_rk4_table()
    adaptive_table()
    floor_table()


if __name__ == '__main__':
    main()
