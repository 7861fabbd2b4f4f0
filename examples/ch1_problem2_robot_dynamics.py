"""
Chapter 1, Problem 2: the unicycle's RobotDynamics with disturbances and bounded inputs.

RobotDynamics (examples/dynamics.py) steps eq. 1.34 by forward Euler under |v| <= 0.75 m/s,
|omega| <= 1.0 rad/s with additive disturbances, and rolls out with two for-loops, as the
Problem asks. The same control sequence from the same initial state gives different
trajectories. Checked against what is known exactly: without disturbances the rollout is the
core's Euler rollout of the bounded inputs (bit for bit), and the heading, which Euler
integrates exactly, ends at theta0 + dt sum(omega_applied) with std sigma_theta sqrt(T); the
core's batched rollout gives the same statistics over many trajectories.

Run: ``python examples/ch1_problem2_robot_dynamics.py --out /tmp/figures``
"""

# %%
from common import parse_args, plt, print_table, save
from dynamics import RobotDynamics
import numpy as np
from robodyn_ros.core import InputLimits, ProcessNoise, rollout

DT, N_STEPS = 0.1, 150  # [s], 15 s
NOISE_STD = (0.02, 0.02, 0.05)  # [m/sqrt(s), m/sqrt(s), rad/sqrt(s)]
X0 = np.array([0.0, 0.0, 0.0])


def controls():
    """Return a command that leaves the bounds: v = 1 m/s, omega = 1.5 sin(0.4 t) rad/s."""
    t = DT * np.arange(N_STEPS)
    return np.column_stack([np.full(N_STEPS, 1.0), 1.5 * np.sin(0.4 * t)])


# %%
def main(argv=None):
    """Roll the robot out with and without disturbances and print the statistics."""
    args = parse_args(__doc__, argv)
    u_cmd = controls()
    robot = RobotDynamics(noise_std=NOISE_STD, seed=7)
    u_applied = np.array([robot.applied(u, DT) for u in u_cmd])
    clean = RobotDynamics().rollout(X0, u_cmd, DT, 1)[0]
    core_clean = rollout('unicycle', X0, u_cmd, DT, method='euler',
                         limits=InputLimits.symmetric((0.75, 1.0)))
    few = robot.rollout(X0, u_cmd, DT, 10)
    n_batch = 400 if args.quick else 4000
    many = rollout('unicycle', np.tile(X0, (n_batch, 1)), u_cmd, DT, method='euler',
                   limits=InputLimits.symmetric((0.75, 1.0)),
                   noise=ProcessNoise(NOISE_STD, seed=8))
    theta_expected = X0[2] + DT * u_applied[:, 1].sum()
    theta_std_expected = NOISE_STD[2] * np.sqrt(N_STEPS * DT)
    # The core wraps headings to (-pi, pi]; the turn here passes pi, so unwrap along time.
    final_theta = np.unwrap(many[..., 2], axis=1)[:, -1]
    numbers = {
        'max_abs_applied': np.max(np.abs(u_applied), axis=0).tolist(),
        'clean_equals_core_rollout': bool(np.array_equal(clean, core_clean)),
        'theta_mean': float(final_theta.mean()), 'theta_mean_expected': float(theta_expected),
        'theta_std': float(final_theta.std(ddof=1)),
        'theta_std_expected': float(theta_std_expected), 'n_batch': n_batch,
        'spread_xy_final': float(np.mean(np.hypot(*(few[:, -1, :2] - clean[-1, :2]).T))),
    }
    print_table('Bounded inputs (|v| <= 0.75 m/s, |omega| <= 1.0 rad/s)',
                ['input', 'max |commanded|', 'max |applied|'],
                [[n, f'{np.max(np.abs(u_cmd[:, j])):.3f}', f'{numbers["max_abs_applied"][j]:.3f}']
                 for j, n in enumerate(('v [m/s]', 'omega [rad/s]'))])
    print_table(f'Final heading over {n_batch} disturbed rollouts (core batched rollout)',
                ['', 'measured', 'closed form'],
                [['mean [rad]', f'{numbers["theta_mean"]:.4f}', f'{theta_expected:.4f}'],
                 ['std [rad]', f'{numbers["theta_std"]:.4f}', f'{theta_std_expected:.4f}']])
    print(f'noise-free RobotDynamics rollout == core rollout: '
          f'{numbers["clean_equals_core_rollout"]}')

    t = DT * np.arange(N_STEPS + 1)
    fig, (ax_u, ax_xy, ax_th) = plt.subplots(1, 3, figsize=(15, 4.2))
    ax_u.step(t[:-1], u_cmd[:, 0], 'C0:', where='post', label='v commanded')
    ax_u.step(t[:-1], u_applied[:, 0], 'C0-', where='post', label='v applied')
    ax_u.step(t[:-1], u_cmd[:, 1], 'C1:', where='post', label='omega commanded')
    ax_u.step(t[:-1], u_applied[:, 1], 'C1-', where='post', label='omega applied')
    ax_u.set(xlabel='t [s]', title='controls (bounds 0.75 m/s, 1.0 rad/s)')
    ax_u.legend(fontsize=7)
    for traj in few:
        ax_xy.plot(traj[:, 0], traj[:, 1], color='0.6', lw=0.8)
        ax_th.plot(t, np.unwrap(traj[:, 2]), color='0.6', lw=0.8)
    ax_xy.plot(clean[:, 0], clean[:, 1], 'k-', lw=2, label='no disturbance')
    ax_xy.set(xlabel='x [m]', ylabel='y [m]', title='10 rollouts, same controls',
              aspect='equal')
    ax_xy.legend(fontsize=7)
    ax_th.plot(t, np.unwrap(clean[:, 2]), 'k-', lw=2)
    ax_th.set(xlabel='t [s]', ylabel='theta [rad] (unwrapped)', title='heading')
    save(args, 'ch1_problem2_robot_dynamics', fig, numbers)
    return numbers


# %%
if __name__ == '__main__':
    main()
