"""
Chapter 1.2.3-1.2.4: kinematic models q' = G(q) u whose columns span the null space of A(q).

For the unicycle (eq. 1.15, q = (x, y, theta), u = (v, omega)) and the bicycle with its
steering angle as a coordinate (q = (x, y, theta, phi), u = (v, phi')), A(q) holds the rows
of the Pfaffian constraints (rear wheel, front wheel) and G(q) the admissible directions;
A(q) G(q) = 0 is checked over random configurations, and against the core's own constraint
residuals. Then holonomic against nonholonomic, side by side: the pendulum's rod keeps the
mass on a circle (a 1-D set of configurations), while the unicycle's no-slip constraint,
never violated, still lets it park sideways (every (x, y, theta) is reachable).

Run: ``python examples/ch1_kinematic_models.py --out /tmp/figures``
"""

# %%
import math

from common import annotate, parse_args, plt, print_table, save
import numpy as np
from robodyn_ros.core import get_model, Model, rollout

BASE = 0.33  # [m] wheelbase, the registry bicycle's default


def unicycle_a(q):
    """Return A(q) (1, 3): the no-slip row (sin theta, -cos theta, 0) (eq. 1.10)."""
    return np.array([[math.sin(q[2]), -math.cos(q[2]), 0.0]])


def unicycle_g(q):
    """Return G(q) (3, 2): rolling (cos theta, sin theta, 0) and turning (0, 0, 1)."""
    return np.array([[math.cos(q[2]), 0.0], [math.sin(q[2]), 0.0], [0.0, 1.0]])


def bicycle_a(q):
    """Return A(q) (2, 4): the rear wheel's and the front wheel's no-slip rows."""
    theta, phi = q[2], q[3]
    return np.array([[math.sin(theta), -math.cos(theta), 0.0, 0.0],
                     [math.sin(theta + phi), -math.cos(theta + phi), -BASE * math.cos(phi),
                      0.0]])


def bicycle_g(q):
    """Return G(q) (4, 2): driving (cos theta, sin theta, tan(phi) / L, 0) and steering."""
    theta, phi = q[2], q[3]
    return np.array([[math.cos(theta), 0.0], [math.sin(theta), 0.0],
                     [math.tan(phi) / BASE, 0.0], [0.0, 1.0]])


def core_residuals(name, q, q_dot, u):
    """Return the core model's constraint residuals for the velocity q_dot [m/s]."""
    model = get_model(name)
    p = dict(model.param_defaults)
    return [c.residual(q[:3], u, q_dot[:3], p) for c in model.constraints]


def g_model(name, g, n):
    """Return q' = G(q) u as a core model (one configuration at a time, as written)."""
    def f(q, u, p):
        if q.ndim == 1:
            return g(q) @ u
        return np.stack([g(row) @ (u if u.ndim == 1 else u[b]) for b, row in enumerate(q)])
    return Model(name, ('x', 'y', 'theta', 'phi')[:n], ('m', 'm', 'rad', 'rad')[:n],
                 ('v', 'omega' if n == 3 else 'phi_rate'),
                 ('m/s', 'rad/s'), f=f, heading_index=2)


PARK_V, PARK_W, PARK_T = 0.5, 0.8, 1.0  # [m/s], [rad/s], [s] per arc


def parking(dt):
    """Return (v, omega) of parallel parking: a left and a right arc, then straight back."""
    back = round(2 * PARK_V / PARK_W * math.sin(PARK_W * PARK_T) / PARK_V / dt)
    arc = round(PARK_T / dt)
    return np.array([(PARK_V, PARK_W)] * arc + [(PARK_V, -PARK_W)] * arc
                    + [(-PARK_V, 0.0)] * back)


# %%
def main(argv=None):
    """Check A(q) G(q) = 0, then draw the holonomic and the nonholonomic system."""
    args = parse_args(__doc__, argv)
    rng = np.random.default_rng(12)
    numbers, rows = {}, []
    for name, a, g, n in (('unicycle', unicycle_a, unicycle_g, 3),
                          ('bicycle', bicycle_a, bicycle_g, 4)):
        worst, worst_core = 0.0, 0.0
        for _ in range(500):
            q = rng.uniform(-3.0, 3.0, n)
            if n == 4:
                q[3] = rng.uniform(-1.4, 1.4)  # |phi| < pi / 2
            worst = max(worst, float(np.abs(a(q) @ g(q)).max()))
            u = rng.uniform(-2.0, 2.0, 2)
            core_u = np.array([u[0], q[3]]) if n == 4 else u
            res = core_residuals(name, q, g(q) @ u, core_u)
            worst_core = max(worst_core, float(np.max(np.abs(res))))
        numbers[name] = {'max_abs_AG': worst, 'max_core_residual': worst_core,
                         'rank_G': int(np.linalg.matrix_rank(g(q)))}
        rows.append([name, n, a(q).shape[0], f'{worst:.1e}', f'{worst_core:.1e}'])
    print_table('A(q) G(q) = 0 over 500 random configurations',
                ['model', 'n_g', 'constraints k', 'max |A G|', 'max core residual [m/s]'], rows)

    # The 4-coordinate bicycle under (v, phi') against the registry bicycle under phi(t).
    dt, v, rate, phi0 = 0.01, 1.0, 0.2, -0.3
    steps = 500
    g_bike = rollout(g_model('bicycle_g', bicycle_g, 4), [0.0, 0.0, 0.0, phi0],
                     np.tile([v, rate], (steps, 1)), dt, method='rk4')
    core_bike = rollout('bicycle', np.zeros(3), lambda t: np.array([v, phi0 + rate * t]), dt,
                        n_steps=steps, method='rk4')
    numbers['bicycle_g_vs_core'] = float(np.abs(g_bike[:, :3] - core_bike).max())

    # Holonomic: the pendulum's configurations (x, y) = L (sin theta, -cos theta).
    theta = np.linspace(-2.5, 2.5, 60)
    # Nonholonomic: parallel parking with the unicycle G(q) model ends beside its start.
    park = rollout(g_model('unicycle_g', unicycle_g, 3), np.zeros(3), parking(dt), dt,
                   method='rk4')
    numbers['parking_final'] = park[-1].tolist()
    print_table('Parallel parking (unicycle: two arcs, then back): from (0, 0, 0) to',
                ['x [m]', 'y [m]', 'theta [rad]'], [[f'{c:.4f}' for c in park[-1]]])

    fig, (ax_h, ax_n) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax_h.plot(np.sin(theta), -np.cos(theta), 'o', ms=3, label='reachable (x, y): the circle')
    ax_h.plot([0], [0], 'k+', ms=12, label='pivot')
    annotate(ax_h, xlabel='x [m]', ylabel='y [m]', aspect='equal',
             title='holonomic: x^2 + y^2 = L^2 confines q')
    ax_n.plot(park[:, 0], park[:, 1], 'C0-', label='parallel parking path')
    ax_n.quiver(park[::100, 0], park[::100, 1], np.cos(park[::100, 2]),
                np.sin(park[::100, 2]), width=0.004, label='heading')
    annotate(ax_n, xlabel='x [m]', ylabel='y [m]', aspect='equal',
             title='nonholonomic: no sideways velocity, yet sideways motion')
    save(args, 'ch1_kinematic_models', fig, numbers)
    return numbers


# %%
if __name__ == '__main__':
    main()
