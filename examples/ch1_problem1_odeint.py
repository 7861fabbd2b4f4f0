"""
Chapter 1, Problem 1: a damped pendulum and a bicycle simulated with odeint's method (LSODA).

The core's adaptive reference (``method='lsoda'``: scipy.integrate.solve_ivp's LSODA, the
solver behind the chapter's ``odeint``) against RK4 and against what is known exactly:

- the damped pendulum theta'' = -(g / l) sin(theta) - c theta', state (theta, theta'):
  without damping its energy theta'^2 / 2 - (g / l) cos(theta) is conserved; at small
  amplitude it is the damped linear oscillator theta0 e^(-c t / 2) (cos(w_d t) +
  c / (2 w_d) sin(w_d t)), w_d = sqrt(g / l - c^2 / 4);
- the bicycle (eq. 1.29) under a held steering program: its exact zero-order-hold arcs.

Needs scipy (the core imports it only for the adaptive methods).

Run: ``python examples/ch1_problem1_odeint.py --out /tmp/figures``
"""

import math
import time

from common import annotate, parse_args, plt, print_table, save
import numpy as np
from robodyn_ros.core import CountingRhs, Model, rollout

G, LENGTH = 9.81, 1.0  # [m/s^2], [m]
DT, T_END = 0.05, 10.0  # [s] sample spacing and horizon


def pendulum_f(x, u, p):
    """Damped pendulum (theta, theta_dot) -> (theta_dot, -(g/l) sin(theta) - c theta_dot)."""
    return np.stack([x[..., 1], -(p['g'] / p['length']) * np.sin(x[..., 0])
                     - p['damping'] * x[..., 1]], axis=-1)


def pendulum(f):
    """Return the pendulum as an input-free core model with right-hand side f."""
    return Model(name='damped_pendulum', state_names=('theta', 'theta_dot'),
                 state_units=('rad', 'rad/s'), input_names=(), input_units=(),
                 param_defaults={'g': G, 'length': LENGTH, 'damping': 0.5}, f=f)


def small_angle(t, theta0, c):
    """Return the damped linear oscillator from (theta0, 0): the small-amplitude truth."""
    w_d = math.sqrt(G / LENGTH - c * c / 4)
    return theta0 * np.exp(-c * t / 2) * (np.cos(w_d * t) + c / (2 * w_d) * np.sin(w_d * t))


def run(method, x0, damping):
    """Return the pendulum's samples, its f evaluations and the wall time [s]."""
    f = CountingRhs(pendulum_f)
    n = round(T_END / DT)
    start = time.perf_counter()
    states = rollout(pendulum(f), x0, np.zeros((n, 0)), DT, {'damping': damping}, method)
    return states, f.calls, time.perf_counter() - start


def bicycle_program():
    """Return a held (v, phi) sequence: 1 m/s, the steering angle changed every second."""
    phis = (0.0, 0.35, 0.35, -0.3, -0.5, 0.1, 0.4, 0.0, -0.2, 0.25)
    return np.array([(1.0, phi) for phi in phis for _ in range(round(1.0 / DT))])


def main(argv=None):
    """Print the accuracy table and draw the pendulum and the bicycle."""
    args = parse_args(__doc__.splitlines()[1], argv)
    t = DT * np.arange(round(T_END / DT) + 1)
    numbers = {}
    rows = []
    for method in ('lsoda', 'rk4'):
        # Energy drift without damping, from 1 rad.
        states, calls, seconds = run(method, [1.0, 0.0], 0.0)
        energy = 0.5 * states[:, 1] ** 2 - G / LENGTH * np.cos(states[:, 0])
        drift = float(np.max(np.abs(energy - energy[0])))
        # Small amplitude with damping against the linear closed form.
        small, _, _ = run(method, [1e-4, 0.0], 0.5)
        small_err = float(np.max(np.abs(small[:, 0] - small_angle(t, 1e-4, 0.5))) / 1e-4)
        numbers[method] = {'energy_drift': drift, 'small_angle_rel_error': small_err,
                           'f_evaluations': calls}
        rows.append([method, f'{drift:.2e}', f'{small_err:.2e}', calls, f'{seconds * 1e3:.1f}'])
    print_table(f'Damped pendulum, {T_END:g} s sampled every {DT} s',
                ['method', 'energy drift (c = 0) [1/s^2]',
                 'small-angle error / theta0', 'f evaluations', 'time [ms]'], rows)

    controls = bicycle_program()
    exact = rollout('bicycle', np.zeros(3), controls, DT, method='exact')
    bike_rows = []
    for method in ('lsoda', 'rk4', 'euler'):
        states = rollout('bicycle', np.zeros(3), controls, DT, method=method)
        err = float(np.max(np.hypot(*(states[:, :2] - exact[:, :2]).T)))
        numbers[f'bicycle_{method}_error'] = err
        bike_rows.append([method, f'{err:.2e}'])
    print_table('Bicycle (L = 0.33 m), 10 s of held (v, phi): largest distance from the exact '
                'arcs', ['method', 'position error [m]'], bike_rows)

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    for damping, style in ((0.0, '-'), (0.5, '-')):
        states, _, _ = run('lsoda', [1.0, 0.0], damping)
        left.plot(t, states[:, 0], style, label=f'lsoda, c = {damping} 1/s')
    rk4, _, _ = run('rk4', [1.0, 0.0], 0.5)
    left.plot(t[::4], rk4[::4, 0], 'o', ms=3, label='rk4, c = 0.5 1/s')
    annotate(left, xlabel='t [s]', ylabel='theta [rad]', title='damped pendulum from 1 rad')
    lsoda_bike = rollout('bicycle', np.zeros(3), controls, DT, method='lsoda')
    right.plot(exact[:, 0], exact[:, 1], '-', lw=3, label='exact arcs')
    right.plot(lsoda_bike[:, 0], lsoda_bike[:, 1], '--', label='lsoda')
    annotate(right, xlabel='x [m]', ylabel='y [m]', title='bicycle, steering changed every 1 s',
             aspect='equal')
    save(args, 'ch1_problem1_odeint', fig, numbers)
    return numbers


if __name__ == '__main__':
    main()
