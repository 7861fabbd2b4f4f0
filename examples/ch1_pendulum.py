"""
Chapter 1.2, Examples 1.2.2 and 1.2.9: the pendulum in theta and in Cartesian coordinates.

In theta (eq. 1.24) the rod's constraint holds by construction; in q = (x, y) (eq. 1.23,
from Newton or Lagrange with the multiplier eliminated) it holds only as long as the
integrator keeps it: x^2 + y^2 - L^2 (eq. 1.8) and its derivative x x' + y y' (the Pfaffian
form, eq. 1.9) drift away from zero at a rate set by the method's error. The constraint
residuals are the Cartesian model's outputs y = h(x), so one rollout gives states and
residuals side by side.

Run: ``python examples/ch1_pendulum.py --out /tmp/figures``
"""

# %%
import math

from common import annotate, parse_args, plt, print_table, save
import numpy as np
from robodyn_ros.core import columns, Model, rollout, stack_like

G, LENGTH = 9.81, 1.0  # [m/s^2], [m]
THETA0 = 1.0  # [rad] released at rest
DT, T_END = 0.01, 10.0  # [s]
METHODS = ('euler', 'midpoint', 'rk4', 'lsoda')


def theta_f(x, u, p):
    """Eq. 1.24: (theta, theta') -> (theta', -(g / L) sin(theta))."""
    theta, omega = columns(x)
    return stack_like(x, omega, -(p['g'] / p['length']) * np.sin(theta))


def cartesian_f(x, u, p):
    """Eq. 1.23: (x, y, x', y') with y up; the rod force is the multiplier (g y - v^2) / L^2."""
    px, py, vx, vy = columns(x)
    pull = (p['g'] * py - vx * vx - vy * vy) / p['length'] ** 2
    return stack_like(x, vx, vy, pull * px, pull * py - p['g'])


def residuals(x, u, p):
    """Return the constraint x^2 + y^2 - L^2 [m^2] (eq. 1.8) and x x' + y y' [m^2/s]."""
    px, py, vx, vy = columns(x)
    return stack_like(x, px * px + py * py - p['length'] ** 2, px * vx + py * vy)


PARAMS = {'g': G, 'length': LENGTH}
DOMAINS = {'g': (0.0, math.inf), 'length': (0.0, math.inf)}
THETA = Model('pendulum_theta', ('theta', 'theta_dot'), ('rad', 'rad/s'), f=theta_f,
              param_defaults=PARAMS, param_domains=DOMAINS)
CARTESIAN = Model('pendulum_xy', ('x', 'y', 'x_dot', 'y_dot'), ('m', 'm', 'm/s', 'm/s'),
                  f=cartesian_f, h=residuals, output_names=('rod', 'rod_rate'),
                  param_defaults=PARAMS, param_domains=DOMAINS)


def cartesian_start(theta0):
    """Return the Cartesian state at rest at angle theta0 from the downward vertical."""
    return np.array([LENGTH * math.sin(theta0), -LENGTH * math.cos(theta0), 0.0, 0.0])


# %%
def main(argv=None):
    """Print the drift table and plot the constraint drift of each integrator."""
    args = parse_args(__doc__, argv)
    n = round(T_END / DT)
    none = np.zeros((n, 0))
    reference = rollout(THETA, [THETA0, 0.0], none, DT, method='lsoda')
    ref_xy = LENGTH * np.stack([np.sin(reference[:, 0]), -np.cos(reference[:, 0])], axis=-1)
    numbers, rows, drift = {}, [], {}
    for method in METHODS:
        states, y = rollout(CARTESIAN, cartesian_start(THETA0), none, DT, method=method,
                            outputs=True)
        drift[method] = y
        numbers[method] = {'rod_drift': float(np.abs(y[:, 0]).max()),
                           'rod_rate_drift': float(np.abs(y[:, 1]).max()),
                           'distance_to_theta_model': float(
                               np.hypot(*(states[:, :2] - ref_xy).T).max())}
        rows.append([method] + [f'{v:.2e}' for v in numbers[method].values()])
    print_table(f'Pendulum in (x, y) from {THETA0} rad, dt = {DT} s, {T_END:g} s: largest drift',
                ['method', '|x^2 + y^2 - L^2| [m^2]', "|x x' + y y'| [m^2/s]",
                 'distance to the theta model [m]'], rows)
    energy = 0.5 * reference[:, 1] ** 2 - G / LENGTH * np.cos(reference[:, 0])
    numbers['theta_energy_drift'] = float(np.abs(energy - energy[0]).max())

    t = DT * np.arange(n + 1)
    fig, (ax_path, ax_drift) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax_path.plot(ref_xy[:, 0], ref_xy[:, 1], 'k-', lw=3, label='theta model (lsoda)')
    euler, _ = rollout(CARTESIAN, cartesian_start(THETA0), none, DT, method='euler',
                       outputs=True)
    ax_path.plot(euler[:, 0], euler[:, 1], 'C3-', lw=1, label='(x, y) model, euler')
    annotate(ax_path, xlabel='x [m]', ylabel='y [m]', aspect='equal',
             title='the mass leaves the circle only numerically')
    for method in METHODS:
        ax_drift.semilogy(t[1:], np.abs(drift[method][1:, 0]) + 1e-18, label=method)
    annotate(ax_drift, xlabel='t [s]', ylabel='|x^2 + y^2 - L^2| [m^2]',
             title=f'constraint drift, dt = {DT} s')
    save(args, 'ch1_pendulum', fig, numbers)
    return numbers


# %%
if __name__ == '__main__':
    main()
