"""
Chapter 1, Problem 3: batched rollouts of the double integrator (eq. 1.35) and their speed-up.

DoubleIntegratorDynamics (examples/dynamics.py) steps the whole batch at once, so a rollout
needs one for-loop (over time) instead of two. Timed against the two-loop version and the
core's own rollout (one call; cache-sized blocks). Checked against what is known exactly:
without disturbances all three equal the zero-order-hold closed form
p_T = p_0 + T dt v_0 + dt^2 sum_k (T - k - 1/2) a_k, v_T = v_0 + dt sum_k a_k; with them,
each velocity is a random walk, std sigma_v sqrt(T dt).

Run: ``python examples/ch1_problem3_double_integrator.py --out /tmp/figures``
"""

# %%
import time

from common import annotate, parse_args, plt, print_table, save
from dynamics import DoubleIntegratorDynamics
import numpy as np
from robodyn_ros.core import ProcessNoise, rollout

DT = 0.05  # [s]
NOISE_STD = (0.01, 0.01, 0.05, 0.05)  # [m/sqrt(s), m/sqrt(s), m/s/sqrt(s), m/s/sqrt(s)]
X0 = np.array([0.0, 0.0, 0.5, 0.0])


def controls(n_steps):
    """Return a held (a_x, a_y) sequence [m/s^2]."""
    t = DT * np.arange(n_steps)
    return np.column_stack([0.3 * np.cos(0.5 * t), 0.4 * np.sin(0.3 * t)])


def closed_form(u):
    """Return the final state of eq. 1.35 from X0 under the held accelerations u."""
    n = len(u)
    weights = n - np.arange(n) - 0.5
    position = X0[:2] + n * DT * X0[2:] + DT * DT * (weights @ u)
    return np.concatenate([position, X0[2:] + DT * u.sum(axis=0)])


def best_of(fn, repeats):
    """Return the best wall time [s] of fn() and its last result."""
    best, result = float('inf'), None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    return best, result


# %%
def main(argv=None):
    """Time the three rollouts, check them against the closed form, plot a batch."""
    args = parse_args(__doc__, argv)
    n_batch, n_steps = (100, 100) if args.quick else (300, 200)
    u = controls(n_steps)
    truth = closed_form(u)
    clean = DoubleIntegratorDynamics()
    t_loop, looped = best_of(lambda: clean.rollout_looped(X0, u, DT, n_batch), 1)
    t_batch, batched = best_of(lambda: clean.rollout(X0, u, DT, n_batch), 3)
    t_core, core = best_of(lambda: rollout('double_integrator', np.tile(X0, (n_batch, 1)), u, DT),
                           3)
    errors = {name: float(np.max(np.abs(states[:, -1] - truth)))
              for name, states in (('two loops', looped), ('batched step', batched),
                                   ('core rollout', core))}
    numbers = {
        'n_batch': n_batch, 'n_steps': n_steps, 'truth_final': truth.tolist(),
        'errors': errors, 'batched_equals_looped': bool(np.array_equal(batched, looped)),
        'seconds': {'two loops': t_loop, 'batched step': t_batch, 'core rollout': t_core},
        'speedup_batched': t_loop / t_batch, 'speedup_core': t_loop / t_core,
    }
    rows = [[name, f'{numbers["seconds"][name] * 1e3:.1f}',
             f'{numbers["seconds"][name] / (n_batch * n_steps) * 1e9:.0f}',
             f'{t_loop / numbers["seconds"][name]:.0f}x', f'{errors[name]:.1e}']
            for name in ('two loops', 'batched step', 'core rollout')]
    print_table(f'{n_batch} rollouts x {n_steps} steps of eq. 1.35 (exact step), no disturbance',
                ['rollout', 'time [ms]', 'ns / robot-step', 'speed-up', 'error vs closed form'],
                rows)
    noisy = DoubleIntegratorDynamics(noise_std=NOISE_STD, seed=3).rollout(X0, u, DT, n_batch)
    noisy_core = rollout('double_integrator', np.tile(X0, (n_batch, 1)), u, DT,
                         noise=ProcessNoise(NOISE_STD, seed=4))
    v_std_expected = NOISE_STD[2] * np.sqrt(n_steps * DT)
    numbers['v_std'] = {'batched step': noisy[:, -1, 2:].std(axis=0, ddof=1).tolist(),
                        'core rollout': noisy_core[:, -1, 2:].std(axis=0, ddof=1).tolist()}
    numbers['v_std_expected'] = float(v_std_expected)
    print_table('Final velocity std with disturbances', ['rollout', 'v_x', 'v_y', 'closed form'],
                [[name, f'{s[0]:.4f}', f'{s[1]:.4f}', f'{v_std_expected:.4f}']
                 for name, s in numbers['v_std'].items()])

    fig, (ax_xy, ax_v) = plt.subplots(1, 2, figsize=(11, 4.2))
    t = DT * np.arange(n_steps + 1)
    for traj in noisy[:30]:
        ax_xy.plot(traj[:, 0], traj[:, 1], color='0.65', lw=0.7)
        ax_v.plot(t, traj[:, 2], color='0.65', lw=0.7)
    ax_xy.plot(batched[0, :, 0], batched[0, :, 1], 'k-', lw=2, label='no disturbance')
    annotate(ax_xy, xlabel='x [m]', ylabel='y [m]', title=f'30 of {n_batch} batched rollouts')
    ax_v.plot(t, batched[0, :, 2], 'k-', lw=2)
    ax_v.set(xlabel='t [s]', ylabel='v_x [m/s]',
             title=f'batched step {numbers["speedup_batched"]:.0f}x, core rollout '
                   f'{numbers["speedup_core"]:.0f}x faster than two loops')
    save(args, 'ch1_problem3_double_integrator', fig, numbers)
    return numbers


# %%
if __name__ == '__main__':
    main()
