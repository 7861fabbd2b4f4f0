"""
Chapter 1, Problem 1: a damped pendulum and a bicycle simulated with odeint.

``method='odeint'`` is scipy.integrate.odeint itself, ``'lsoda'`` solve_ivp's LSODA (the
same solver); a system without held inputs is solved once over the horizon and sampled on
the grid. Both against RK4 and against what is known exactly:

- the damped pendulum theta'' = -(g / l) sin(theta) - c theta', state (theta, theta'):
  without damping its energy theta'^2 / 2 - (g / l) cos(theta) is conserved; at small
  amplitude it is the damped linear oscillator theta0 e^(-c t / 2) (cos(w_d t) +
  c / (2 w_d) sin(w_d t)), w_d = sqrt(g / l - c^2 / 4);
- the bicycle (eq. 1.29) under the steering angle phi(t) = 0.3 sin t, a control function
  that RK4 samples inside each step, against scipy's odeint at tight tolerances; held over
  each step instead, the same input drives another path.

Needs scipy (the core imports it only for the adaptive methods).

Run: ``python examples/ch1_problem1_odeint.py --out /tmp/figures``
"""

# %%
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


BIKE_DT, BIKE_STEPS, WHEELBASE = 0.01, 1000, 0.33  # [s], 10 s, [m]


def steering(t):
    """Return the bicycle's input (v [m/s], phi [rad]) at t [s]: phi(t) = 0.3 sin t."""
    return np.array([1.0, 0.3 * np.sin(t)])


def bicycle_truth():
    """Return the bicycle under phi(t) by scipy's odeint itself, at tight tolerances."""
    from scipy.integrate import odeint

    def rhs(t, q):
        v, phi = steering(t)
        return [v * math.cos(q[2]), v * math.sin(q[2]), v * math.tan(phi) / WHEELBASE]

    t = BIKE_DT * np.arange(BIKE_STEPS + 1)
    return odeint(rhs, [0.0, 0.0, 0.0], t, tfirst=True, rtol=1e-13, atol=1e-13)


# %%
def main(argv=None):
    """Print the accuracy tables and draw the pendulum and the bicycle."""
    args = parse_args(__doc__, argv)
    truth = bicycle_truth()  # also imports scipy before the timings
    t = DT * np.arange(round(T_END / DT) + 1)
    numbers = {}
    rows = []
    for method in ('odeint', 'lsoda', 'rk4'):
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
    print_table(f'Damped pendulum, {T_END:g} s sampled every {DT} s (odeint / lsoda: one solve)',
                ['method', 'energy drift (c = 0) [1/s^2]',
                 'small-angle error / theta0', 'f evaluations', 'time [ms]'], rows)

    bike_rows = []
    held = np.array([steering(k * BIKE_DT) for k in range(BIKE_STEPS)])
    numbers['bicycle_error'] = {}
    for key, method, rtol in (('odeint rtol=1e-10', 'odeint', 1e-10),
                              ('lsoda rtol=1e-10', 'lsoda', 1e-10),
                              ('lsoda rtol=1e-6', 'lsoda', 1e-6), ('rk4', 'rk4', None),
                              ('euler', 'euler', None), ('rk4, phi held', 'rk4', None)):
        if key.endswith('held'):
            states = rollout('bicycle', np.zeros(3), held, BIKE_DT, method=method)
        else:
            states = rollout('bicycle', np.zeros(3), steering, BIKE_DT, method=method,
                             n_steps=BIKE_STEPS, rtol=rtol, atol=rtol)
        err = float(np.max(np.hypot(*(states[:, :2] - truth[:, :2]).T)))
        numbers['bicycle_error'][key] = err
        bike_rows.append([key, f'{err:.2e}'])
    print_table(f'Bicycle (L = {WHEELBASE} m) under phi(t) = 0.3 sin t, v = 1 m/s, 10 s: largest '
                'distance from odeint (rtol 1e-13)', ['method', 'position error [m]'],
                bike_rows)

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    for damping in (0.0, 0.5):
        states, _, _ = run('odeint', [1.0, 0.0], damping)
        left.plot(t, states[:, 0], '-', label=f'odeint, c = {damping} 1/s')
    rk4, _, _ = run('rk4', [1.0, 0.0], 0.5)
    left.plot(t[::4], rk4[::4, 0], 'o', ms=3, label='rk4, c = 0.5 1/s')
    annotate(left, xlabel='t [s]', ylabel='theta [rad]', title='damped pendulum from 1 rad')
    held = rollout('bicycle', np.zeros(3), np.array([steering(k * 0.5) for k in range(20)]),
                   0.5)
    right.plot(truth[:, 0], truth[:, 1], '-', lw=3, label='odeint')
    rk4_bike = rollout('bicycle', np.zeros(3), steering, BIKE_DT, method='rk4',
                       n_steps=BIKE_STEPS)
    right.plot(rk4_bike[::50, 0], rk4_bike[::50, 1], 'o', ms=3, label='rk4, u(t) in the step')
    right.plot(held[:, 0], held[:, 1], '--', label='phi held over 0.5 s steps (exact)')
    annotate(right, xlabel='x [m]', ylabel='y [m]', title='bicycle, phi(t) = 0.3 sin t',
             aspect='equal')
    save(args, 'ch1_problem1_odeint', fig, numbers)
    return numbers


# %%
if __name__ == '__main__':
    main()
