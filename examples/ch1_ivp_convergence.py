"""
Chapter 1.4, Example 1.4.1 and Figure 1.7: x' = x sin^2(t), x(0) = 1 on [0, 10].

The IVP is written as it stands (a time-varying model, no state augmentation) and integrated
by the core's Euler, midpoint and RK4 (Algorithms 1.2 to 1.4) and by LSODA (what the
chapter's ``odeint`` runs, scipy if installed). Left: the trajectories at dt = 0.5 against the
analytical solution x(t) = exp((t - sin t cos t) / 2) (Figure 1.7). Right: the global error
at t = 10 against dt on log-log axes, with the slopes fitted over the asymptotic range: 1, 2
and 4.

Run: ``python examples/ch1_ivp_convergence.py --out /tmp/figures``
"""

# %%
import math

from common import parse_args, plt, print_table, save
import numpy as np
from robodyn_ros.core import Model, rollout

T0, TF, DT_FIGURE = 0.0, 10.0, 0.5  # [s], the chapter's grid
METHODS = ('euler', 'midpoint', 'rk4')
STEPS = tuple(0.5 / 2 ** k for k in range(9))  # dt = 0.5 ... 0.5 / 256


def h(t, x, u, p):
    """Return x sin^2(t), the chapter's right-hand side (time first, as the core takes it)."""
    return x * np.sin(t) ** 2


IVP = Model.ode(h, name='chapter_ivp', description="x' = x sin^2(t)")


def x_true(t):
    """Return the analytical solution exp((t - sin t cos t) / 2) from x(0) = 1."""
    return np.exp((t - np.sin(t) * np.cos(t)) / 2)


def solve(method, dt):
    """Return the grid and states of the IVP on [T0, TF] with step dt."""
    n = round((TF - T0) / dt)
    return T0 + dt * np.arange(n + 1), rollout(IVP, [1.0], np.zeros((n, 0)), dt,
                                               method=method, t0=T0)[:, 0]


def fitted_slope(dts, errors):
    """Return the least-squares slope of log(error) against log(dt)."""
    return float(np.polyfit(np.log(dts), np.log(errors), 1)[0])


# %%
def main(argv=None):
    """Write Figure 1.7 with its convergence plot and print the error table."""
    args = parse_args(__doc__, argv)
    errors = {m: [abs(solve(m, dt)[1][-1] - x_true(TF)) for dt in STEPS] for m in METHODS}
    # Fit where the error behaves like C dt^p (the last five halvings).
    slopes = {m: fitted_slope(STEPS[-5:], errors[m][-5:]) for m in METHODS}
    rows = []
    for k, dt in enumerate(STEPS):
        row = [f'{dt:.6g}']
        for m in METHODS:
            e = errors[m]
            row += [f'{e[k]:.3e}', f'{math.log2(e[k - 1] / e[k]):.2f}' if k else '-']
        rows.append(row)
    header = ['dt [s]'] + [c for m in METHODS for c in (f'{m} error', 'order')]
    print_table(f"x' = x sin^2 t, x(0) = 1: error at t = {TF:g} (x = {x_true(TF):.6f}) and "
                'observed order', header, rows)
    print('fitted slopes: ' + ', '.join(f'{m} {slopes[m]:.3f}' for m in METHODS))
    numbers = {'dt': list(STEPS), 'errors': errors, 'slopes': slopes,
               'x_true_tf': float(x_true(TF)), 'figure_dt': DT_FIGURE, 'figure_final': {}}
    try:
        _, lsoda = solve('lsoda', DT_FIGURE)
        numbers['lsoda_error'] = float(abs(lsoda[-1] - x_true(TF)))
        print(f"lsoda (odeint's method, rtol 1e-10) on the dt = {DT_FIGURE} grid: error "
              f'{numbers["lsoda_error"]:.2e}')
    except ImportError as exc:  # the core's MissingDependency names scipy
        lsoda = None
        print(f'lsoda skipped: {exc}')

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    fine = np.linspace(T0, TF, 400)
    left.plot(fine, x_true(fine), 'k-', lw=2, label='analytical')
    for m, style in zip(METHODS, ('o--', 's--', '^--')):
        t, x = solve(m, DT_FIGURE)
        numbers['figure_final'][m] = float(x[-1])
        left.plot(t, x, style, ms=4, label=m)
    if lsoda is not None:
        left.plot(solve('rk4', DT_FIGURE)[0], lsoda, 'x', color='0.4', label='lsoda (odeint)')
    left.set(xlabel='t [s]', ylabel='x(t)', title=f'Figure 1.7: dt = {DT_FIGURE} s')
    left.legend()
    for m, style in zip(METHODS, ('o-', 's-', '^-')):
        right.loglog(STEPS, errors[m], style, ms=4, label=f'{m} (slope {slopes[m]:.2f})')
    right.set(xlabel='dt [s]', ylabel=f'|x(dt; {TF:g}) - x({TF:g})|',
              title='global error at t = 10')
    right.grid(True, which='both', alpha=0.3)
    right.legend()
    save(args, 'ch1_ivp_convergence', fig, numbers)
    return numbers


# %%
if __name__ == '__main__':
    main()
