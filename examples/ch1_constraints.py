"""
Chapter 1.2: the no-slip (Pfaffian) constraints along simulated and recorded trajectories.

The rolling wheel's constraint x' sin(theta) - y' cos(theta) = 0 (eq. 1.10), checked along
sampled trajectories with the core's trajectory_residuals: the velocity over each step is the
constant twist between the two samples, measured at the mid-step heading. The exact
(zero-order-hold) unicycle path reads zero at any step; measured at the start-of-step heading
the same path would read v sin(omega dt / 2), which looks like slip; forward Euler, which
moves along the start heading, reads exactly that. The bicycle adds its front wheel, which
rolls along theta + phi. Last, detect_slip finds a sideways push in a recorded trajectory
sampled at uneven stamps (as odometry in a bag is).

Run: ``python examples/ch1_constraints.py --out /tmp/figures``
"""

# %%
import math

from common import annotate, parse_args, plt, print_table, save
import numpy as np
from robodyn_ros.core import detect_slip, rollout, step, trajectory_residuals

V, W = 0.5, 1.0  # [m/s], [rad/s]
PUSH = 0.004  # [m] sideways per interval, over five intervals


def start_heading_residual(states, dt):
    """Return the chord's lateral velocity against the start-of-step heading [m/s]."""
    chord = np.diff(states[:, :2], axis=0) / dt
    theta = states[:-1, 2]
    return chord[:, 0] * np.sin(theta) - chord[:, 1] * np.cos(theta)


def pushed_recording(rng):
    """Return (t, poses) of a unicycle at jittered stamps, pushed left over 5 intervals."""
    dts = rng.uniform(0.015, 0.025, 300)
    t = np.concatenate([[0.0], np.cumsum(dts)])
    poses = [np.array([0.0, 0.0, 0.3])]
    for k, dt in enumerate(dts):
        nxt = step('unicycle', poses[-1], (0.6, 0.8 if k < 150 else -0.5), dt)
        if 100 <= k < 105:
            nxt[:2] += PUSH * np.array([-math.sin(poses[-1][2]), math.cos(poses[-1][2])])
        poses.append(nxt)
    return t, np.array(poses)


# %%
def main(argv=None):
    """Print the residual table and draw the residuals and the detected slip."""
    args = parse_args(__doc__, argv)
    numbers = {'residuals': {}}
    rows = []
    for dt in (0.01, 0.1, 0.5):
        n = round(5.0 / dt)
        controls = np.tile([V, W], (n, 1))
        exact = rollout('unicycle', np.zeros(3), controls, dt, method='exact')
        euler = rollout('unicycle', np.zeros(3), controls, dt, method='euler')
        values = {'exact, mid-step heading': trajectory_residuals('unicycle', exact, dt)[:, 0],
                  'exact, start heading': start_heading_residual(exact, dt),
                  'euler, mid-step heading': trajectory_residuals('unicycle', euler, dt)[:, 0]}
        peak = {k: float(np.max(np.abs(v))) for k, v in values.items()}
        numbers['residuals'][str(dt)] = peak
        rows.append([f'{dt:g}'] + [f'{peak[k]:.2e}' for k in values]
                    + [f'{V * math.sin(W * dt / 2):.2e}'])
    print_table(f'Unicycle at v = {V} m/s, omega = {W} rad/s: largest |no-slip residual| [m/s]',
                ['dt [s]', 'exact, mid-step', 'exact, start heading', 'euler, mid-step',
                 'v sin(omega dt/2)'], rows)

    # The bicycle's two wheels; a path turning faster than v tan(phi) / L slides its front.
    dt, base = 0.05, 0.33
    controls = np.tile([1.0, 0.3], (100, 1))
    bike = rollout('bicycle', np.zeros(3), controls, dt, method='exact')
    w_bike = math.tan(0.3) / base
    too_fast = rollout('unicycle', np.zeros(3), np.tile([1.0, w_bike + 0.2], (100, 1)), dt)
    bike_res = trajectory_residuals('bicycle', bike, dt, controls)
    fast_res = trajectory_residuals('bicycle', too_fast, dt, controls)
    numbers['bicycle'] = {'exact_max': np.max(np.abs(bike_res), axis=0).tolist(),
                          'too_fast_front': float(np.mean(fast_res[:, 1])),
                          'too_fast_rear_max': float(np.max(np.abs(fast_res[:, 0])))}
    print_table('Bicycle (phi = 0.3 rad): rear and front wheel residuals [m/s]',
                ['trajectory', 'rear wheel', 'front wheel'],
                [['exact bicycle', f'{numbers["bicycle"]["exact_max"][0]:.1e}',
                  f'{numbers["bicycle"]["exact_max"][1]:.1e}'],
                 ['turning 0.2 rad/s too fast', f'{numbers["bicycle"]["too_fast_rear_max"]:.1e}',
                  f'{numbers["bicycle"]["too_fast_front"]:.4f}']])

    t, poses = pushed_recording(np.random.default_rng(34))
    report = detect_slip(t, poses, threshold=0.05)
    numbers['slip'] = {'intervals': report.intervals,
                       'flagged': np.flatnonzero(report.slipping).tolist(),
                       'max_lateral_speed': report.max_lateral_speed,
                       'push_per_interval': PUSH}
    print_table('detect_slip on a recording at jittered stamps (threshold 0.05 m/s)',
                ['from [s]', 'to [s]', 'peak |v_y| [m/s]'],
                [[f'{a:.4f}', f'{b:.4f}', f'{c:.3f}'] for a, b, c in report.intervals])

    fig, (ax_res, ax_slip) = plt.subplots(1, 2, figsize=(11, 4.2))
    dt = 0.1
    exact = rollout('unicycle', np.zeros(3), np.tile([V, W], (50, 1)), dt, method='exact')
    k = np.arange(50) * dt
    ax_res.plot(k, start_heading_residual(exact, dt), 'C1-', label='exact, start heading')
    ax_res.plot(k, trajectory_residuals('unicycle', exact, dt)[:, 0], 'C0-', lw=2,
                label='exact, mid-step heading')
    annotate(ax_res, xlabel='t [s]', ylabel='residual [m/s]',
             title=f'no-slip residual, dt = {dt} s')
    ax_slip.plot(t[:-1], report.lateral_speed, 'k-', lw=1)
    for a, b, _ in report.intervals:
        ax_slip.axvspan(a, b, color='C3', alpha=0.3, label='slip detected')
    ax_slip.axhline(0.05, color='C3', ls=':', label='threshold')
    annotate(ax_slip, xlabel='t [s]', ylabel='lateral speed v_y [m/s]',
             title='recorded trajectory pushed sideways')
    save(args, 'ch1_constraints', fig, numbers)
    return numbers


# %%
if __name__ == '__main__':
    main()
