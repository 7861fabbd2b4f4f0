"""
Chapter 1.1: linear models (eq. 1.3), the n-th order ODE in state space (eq. 1.4), outputs.

- The mass-spring-damper m x'' + c x' + k x = F (Example 1.2.8) through ``nth_order``: its
  exact zero-order-hold step (one matrix exponential) against the closed-form step response,
  and Euler / RK4 beside it.
- Newton's second law F = m s'' (Example 1.1.3) as ``LinearModel(A, B, C, D)``.
- Superposition: the response to a u1 + b u2 is a x1 + b x2 (the definition of linearity).
- A time-varying model with a nonlinear output (Example 1.1.2's form): x' = -t x + u,
  y = x^2, whose free response is x0 e^(-t^2 / 2).

Run: ``python examples/ch1_linear_models.py --out /tmp/figures``
"""

# %%
import math

from common import annotate, parse_args, plt, print_table, save
import numpy as np
from robodyn_ros.core import LinearModel, Model, nth_order, rollout

MASS, DAMPING, STIFFNESS, FORCE = 1.0, 0.6, 4.0, 2.0  # [kg], [N s/m], [N/m], [N]
DT, T_END = 0.1, 10.0  # [s]


def msd(damping):
    """Return the mass-spring-damper x'' + (c / m) x' + (k / m) x = F / m."""
    return nth_order((STIFFNESS / MASS, damping / MASS), 1.0 / MASS, name='mass_spring_damper',
                     variable='x', unit='m', input_name='F', input_unit='N')


def step_response(t, damping):
    """Return the closed-form position from rest under a constant force (underdamped)."""
    zeta_w = damping / (2 * MASS)
    w_d = math.sqrt(STIFFNESS / MASS - zeta_w ** 2)
    return FORCE / STIFFNESS * (1 - np.exp(-zeta_w * t) * (np.cos(w_d * t)
                                                           + zeta_w / w_d * np.sin(w_d * t)))


def time_varying_f(t, x, u, p):
    """Return x' = -t x + u."""
    return -t * x + u


# %%
def main(argv=None):
    """Print the error tables and plot the responses."""
    args = parse_args(__doc__, argv)
    n = round(T_END / DT)
    t = DT * np.arange(n + 1)
    force = np.full((n, 1), FORCE)
    numbers, rows = {'msd': {}}, []
    model = msd(DAMPING)
    print('A =', model.A.tolist(), ' B =', model.B.ravel().tolist(), ' C =', model.C.tolist())
    for method in ('exact', 'rk4', 'euler'):
        _, y = rollout(model, np.zeros(2), force, DT, method=method, outputs=True)
        err = float(np.abs(y[:, 0] - step_response(t, DAMPING)).max())
        numbers['msd'][method] = err
        rows.append([method, f'{err:.2e}'])
    print_table(f'Mass-spring-damper step response, dt = {DT} s: largest position error',
                ['method', 'error [m]'], rows)

    newton = LinearModel([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0 / MASS]], [[1.0, 0.0]], [[0.0]],
                         state_names=('s', 's_dot'), state_units=('m', 'm/s'),
                         input_names=('F',), input_units=('N',), output_names=('s',))
    _, s = rollout(newton, np.zeros(2), force, DT, outputs=True)
    numbers['newton_error'] = float(np.abs(s[:, 0] - FORCE / MASS * t ** 2 / 2).max())

    rng = np.random.default_rng(7)
    u1, u2 = rng.normal(size=(n, 1)), rng.normal(size=(n, 1))
    x1, x2, x12 = (rollout(model, np.zeros(2), u, DT) for u in (u1, u2, 2.0 * u1 - 3.0 * u2))
    numbers['superposition_error'] = float(np.abs(x12 - (2.0 * x1 - 3.0 * x2)).max())

    tv = Model('time_varying', ('x',), input_names=('u',), f=time_varying_f,
               h=lambda t, x, u, p: x * x, output_names=('x^2',), time_varying=True)
    tv_x, tv_y = rollout(tv, [2.0], np.zeros((n, 1)), DT, method='rk4', outputs=True)
    numbers['time_varying_error'] = float(np.abs(tv_x[:, 0] - 2.0 * np.exp(-t ** 2 / 2)).max())
    numbers['output_is_square'] = bool(np.array_equal(tv_y[:, 0], tv_x[:, 0] ** 2))
    print_table('Other closed forms', ['check', 'largest error'],
                [["F = m s'' (exact ZOH) vs F t^2 / 2m", f'{numbers["newton_error"]:.1e}'],
                 ['superposition 2 u1 - 3 u2', f'{numbers["superposition_error"]:.1e}'],
                 ["x' = -t x (rk4) vs x0 e^(-t^2/2)", f'{numbers["time_varying_error"]:.1e}']])

    fig, (ax_msd, ax_tv) = plt.subplots(1, 2, figsize=(11, 4.2))
    for damping in (0.3, 1.0, 2.5):
        _, y = rollout(msd(damping), np.zeros(2), force, DT, outputs=True)
        ax_msd.plot(t, y[:, 0], label=f'c = {damping} N s/m (exact ZOH)')
        ax_msd.plot(t[::5], step_response(t, damping)[::5], 'k.', ms=3)
    annotate(ax_msd, xlabel='t [s]', ylabel='x [m]',
             title=f'mass-spring-damper under F = {FORCE} N (dots: closed form)')
    ax_tv.plot(t, tv_x[:, 0], label='x')
    ax_tv.plot(t, tv_y[:, 0], label='y = x^2')
    annotate(ax_tv, xlabel='t [s]', ylabel='value', title="x' = -t x, y = x^2")
    save(args, 'ch1_linear_models', fig, numbers)
    return numbers


# %%
if __name__ == '__main__':
    main()
