"""
Benchmark of the modeling core: accuracy tables and timings (prints tables; asserts nothing).

Run with ``./robodyn bench bench_core`` (about a minute). Tables:

1. Errors and observed orders per integrator on the textbook IVP x' = x sin^2(t), x(0) = 1,
   t in [0, 10] (exact x = exp((t - sin t cos t) / 2)), halving dt from 0.5.
2. Position error after 100 s on a constant-input unicycle arc against its closed form.
3. Single-robot step time per integrator: the checked ``step()`` and ``Simulator.step``.
4. Batched rollout throughput (robot-steps/s) for B = 1, 1e3, 1e5 against a per-robot,
   per-step Python loop written like the textbook's Algorithm 1.1 (plain floats, math.sin /
   math.cos, one robot and one step at a time), timed on a subset.
"""

import math
import os
import platform
import time

from benchtools import best_time, table
import numpy as np
from robodyn_ros.core import InputLimits, INTEGRATORS, MODELS, rollout, Simulator, step

T_END = 10.0  # [s], textbook IVP horizon


# --- 1. textbook IVP -------------------------------------------------------------------------

def textbook_f(z, u, p):
    """Right-hand side of x' = x sin^2(t) on the augmented state z = (x, t), t' = 1."""
    s = np.sin(z[..., 1])
    return np.stack([z[..., 0] * s * s, np.ones_like(z[..., 1])], axis=-1)


def textbook_table():
    """Errors at t = 10 and log2 ratios per halving, per integrator."""
    exact = math.exp(0.5 * (T_END - math.sin(T_END) * math.cos(T_END)))
    steps = [0.5 / 2 ** k for k in range(9)]
    errors = {}
    for name, integrator in INTEGRATORS.items():
        errors[name] = []
        for dt in steps:
            z = np.array([1.0, 0.0])
            for _ in range(round(T_END / dt)):
                z = integrator(textbook_f, z, None, dt, None)
            errors[name].append(abs(z[0] - exact))
    rows = []
    for k, dt in enumerate(steps):
        row = [f'{dt:.6g}']
        for name in INTEGRATORS:
            e = errors[name]
            order = f'{math.log2(e[k - 1] / e[k]):.2f}' if k else '-'
            row += [f'{e[k]:.3e}', order]
        rows.append(row)
    header = ['dt [s]']
    for name in INTEGRATORS:
        header += [f'{name} error', 'order']
    table("1. Textbook IVP x' = x sin^2 t on [0, 10]: global error at t = 10 and observed "
          'order', header, rows)


# --- 2. constant-input arc ------------------------------------------------------------------

def arc_table():
    """Unicycle at (v, w) = (0.5 m/s, 0.2 rad/s) for 100 s from (0.4, -1.3, 2.9)."""
    x0, v, w = (0.4, -1.3, 2.9), 0.5, 0.2
    th1 = x0[2] + w * 100.0
    truth = (x0[0] + v / w * (math.sin(th1) - math.sin(x0[2])),
             x0[1] - v / w * (math.cos(th1) - math.cos(x0[2])))
    rows = []
    for dt in (0.1, 0.01):
        n_steps = round(100.0 / dt)
        row = [f'{dt:g}']
        for method in ('exact', 'euler', 'midpoint', 'rk4'):
            end = rollout('unicycle', x0, np.tile([v, w], (n_steps, 1)), dt, method=method)[-1]
            row.append(f'{math.hypot(end[0] - truth[0], end[1] - truth[1]):.2e}')
        rows.append(row)
    table('2. Unicycle arc, 100 s at v = 0.5 m/s, w = 0.2 rad/s: position error vs closed '
          'form [m]', ['dt [s]', 'exact', 'euler', 'midpoint', 'rk4'], rows)


# --- 3. single-robot step time --------------------------------------------------------------

def per_call_us(fn, calls):
    """Best per-call time [us] of calls repeated calls."""
    def run():
        for _ in range(calls):
            fn()
    return best_time(run) / calls * 1e6


def single_step_table():
    """Per-call time of step() and Simulator.step for one robot, per model and method."""
    rows = []
    limits = InputLimits.symmetric((0.75, 1.0), (1.0, 2.0))
    for name, model in MODELS.items():
        x = np.full(model.n_states, 0.1)
        u = np.full(model.n_inputs, 0.2)
        p = dict(model.param_defaults)
        methods = (('exact',) if model.exact is not None else ()) + tuple(INTEGRATORS)
        for method in methods:
            t_step = per_call_us(lambda: step(model, x, u, 0.01, p, method), 5000)
            sim = Simulator(name, method=method, x0=x)
            t_sim = per_call_us(lambda: sim.step(u, 0.01), 5000)
            sim_limited = Simulator(name, method=method, x0=x, limits=limits,
                                    noise_std=(0.01,) * model.n_states, noise_seed=1)
            t_full = per_call_us(lambda: sim_limited.step(u, 0.01), 5000)
            rows.append([name, method, f'{t_step:.1f}', f'{t_sim:.1f}', f'{t_full:.1f}'])
    table('3. Single-robot step time [us per call] (target: exact step <= 20 us)',
          ['model', 'method', 'step()', 'Simulator.step',
           'Simulator.step + limits + noise'], rows)


# --- 4. batched throughput vs the textbook loop -----------------------------------------------

def unicycle_f(x, u):
    """Unicycle x' = (v cos theta, v sin theta, w) on plain lists."""
    return [u[0] * math.cos(x[2]), u[0] * math.sin(x[2]), u[1]]


def loop_step(method, x, u, dt):
    """One step of one robot on Python lists, as a textbook writes the method."""
    if method == 'euler':
        k1 = unicycle_f(x, u)
        return [xi + dt * ki for xi, ki in zip(x, k1)]
    if method == 'rk4':
        k1 = unicycle_f(x, u)
        k2 = unicycle_f([xi + 0.5 * dt * ki for xi, ki in zip(x, k1)], u)
        k3 = unicycle_f([xi + 0.5 * dt * ki for xi, ki in zip(x, k2)], u)
        k4 = unicycle_f([xi + dt * ki for xi, ki in zip(x, k3)], u)
        return [xi + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d)
                for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]
    # exact arc, straight line for w = 0
    v, w = u
    th = x[2]
    if w == 0.0:
        return [x[0] + v * dt * math.cos(th), x[1] + v * dt * math.sin(th), th]
    th1 = th + w * dt
    return [x[0] + v / w * (math.sin(th1) - math.sin(th)),
            x[1] - v / w * (math.cos(th1) - math.cos(th)), th1]


def textbook_loop(method, x0, controls, dt):
    """Algorithm 1.1 style: for each robot, for each step, x <- step(x, u); keep the path."""
    trajectories = []
    for x in x0.tolist():
        path = [x]
        for u in controls.tolist():
            x = loop_step(method, x, u, dt)
            theta = x[2]
            if not -math.pi < theta <= math.pi:
                x[2] = math.pi - (math.pi - theta) % (2.0 * math.pi)
            path.append(x)
        trajectories.append(path)
    return trajectories


def unrolled_rk4_loop(x0, controls, dt):
    """Run the same RK4 hand-unrolled on scalars (the fastest plain-Python form)."""
    out = []
    for x, y, th in x0.tolist():
        for v, w in controls.tolist():
            c1, s1 = math.cos(th), math.sin(th)
            th2 = th + 0.5 * dt * w
            c2, s2 = math.cos(th2), math.sin(th2)
            c4, s4 = math.cos(th + dt * w), math.sin(th + dt * w)
            x += dt / 6.0 * v * (c1 + 4.0 * c2 + c4)
            y += dt / 6.0 * v * (s1 + 4.0 * s2 + s4)
            th += dt * w
        out.append((x, y, th))
    return out


def throughput_table():
    """Robot-steps per second of rollout vs the loop, unicycle, shared constant controls."""
    dt = 0.01
    rng = np.random.default_rng(0)
    plan = {1: 20000, 1000: 400, 100000: 20}  # B -> T, about 0.1-1 s per run
    rows = []
    for method in ('rk4', 'exact', 'euler'):
        # Loop rate on a subset (per robot-step it does not depend on B).
        sub_x0 = rng.normal(size=(200, 3))
        sub_controls = np.tile([0.5, 0.2], (100, 1))
        t_loop = best_time(lambda: textbook_loop(method, sub_x0, sub_controls, dt), 3)
        loop_rate = 200 * 100 / t_loop
        # Same numbers as the core (a check that both compute the same thing).
        loop_states = np.array(textbook_loop(method, sub_x0[:20], sub_controls, dt))
        core_states = rollout('unicycle', sub_x0[:20], sub_controls, dt, method=method)
        agreement = np.max(np.abs(loop_states - core_states))
        for batch, n_steps in plan.items():
            x0 = rng.normal(size=(batch, 3)) if batch > 1 else rng.normal(size=3)
            controls = np.tile([0.5, 0.2], (n_steps, 1))
            t_core = best_time(lambda: rollout('unicycle', x0, controls, dt, method=method), 3)
            rate = batch * n_steps / t_core
            rows.append([method, f'{batch:g}', n_steps, f'{rate:.3e}', f'{loop_rate:.3e}',
                         f'{rate / loop_rate:.1f}x', f'{agreement:.1e}'])
    table('4. Batched rollout throughput, unicycle, shared controls [robot-steps/s] '
          '(target: B = 1e5 RK4 >= 5e6 and >= 50x the loop)',
          ['method', 'B', 'T', 'rollout', 'textbook loop', 'ratio', 'max |diff| [m]'], rows)
    sub_x0 = rng.normal(size=(200, 3))
    sub_controls = np.tile([0.5, 0.2], (100, 1))
    t_unrolled = best_time(lambda: unrolled_rk4_loop(sub_x0, sub_controls, dt), 3)
    print(f'   reference: RK4 hand-unrolled on scalars (no lists, no path kept): '
          f'{200 * 100 / t_unrolled:.3e} robot-steps/s')


def main():
    """Print all tables."""
    print(f'robodyn_ros core benchmark: numpy {np.__version__}, Python '
          f'{platform.python_version()}, {os.cpu_count()} CPUs, {platform.machine()}')
    t0 = time.perf_counter()
    textbook_table()
    arc_table()
    single_step_table()
    throughput_table()
    print(f'\n(total {time.perf_counter() - t0:.0f} s)')


if __name__ == '__main__':
    main()
