"""
Chapter 1.3: the four wheeled-robot models driven by the same command, side by side.

One body-velocity program (v = 0.5 m/s; omega in steps: straight, left, right, left,
straight) is turned into each model's own input by the core's twist_to_input, as the node
does with cmd_vel: the unicycle takes (v, omega) (eq. 1.26), the differential drive the wheel
speeds omega_r, omega_l = (v +- omega L/2) / r (eq. 1.27), the bicycle the steering angle
phi = atan(omega L / v) (eq. 1.29), the extended unicycle (omega, a) with a = 0 at the
commanded speed (eq. 1.28). All four are the same kinematics in different inputs, so their
exact (zero-order-hold) paths coincide with the closed-form chain of circular arcs; the
figure also shows each model's forward-Euler path at a coarse dt.

Run: ``python examples/ch1_robot_models.py --out /tmp/figures``
"""

# %%
import math

from common import parse_args, plt, print_table, save
import numpy as np
from robodyn_ros.core import get_model, rollout, twist_to_input

MODELS = ('unicycle', 'diff_drive', 'bicycle', 'unicycle_dynamic')
V = 0.5  # [m/s]
SEGMENTS = ((3.0, 0.0), (4.0, 0.8), (7.0, -0.5), (6.0, 0.3), (4.0, 0.0))  # ([s], omega)
DT, DT_EULER = 0.05, 0.25  # [s]


def twist_program(dt):
    """Return the (v, omega) command per step of dt over the whole program."""
    return np.array([(V, w) for duration, w in SEGMENTS for _ in range(round(duration / dt))])


def arc_chain():
    """Return the closed-form pose (x, y, theta) at the end of each segment, from the origin."""
    x = y = theta = 0.0
    poses = [(x, y, theta)]
    for duration, w in SEGMENTS:
        if w == 0.0:
            x, y = x + V * duration * math.cos(theta), y + V * duration * math.sin(theta)
        else:
            end = theta + w * duration
            x += V / w * (math.sin(end) - math.sin(theta))
            y -= V / w * (math.cos(end) - math.cos(theta))
            theta = end
        poses.append((x, y, theta))
    return np.array(poses)


def drive(name, dt, method):
    """Return the states and inputs of one model under the program."""
    model = get_model(name)
    p = dict(model.param_defaults)
    x0 = np.zeros(model.n_states)
    if name == 'unicycle_dynamic':
        x0[3] = V  # already at the commanded speed
    # Constant speed: the extended unicycle's input a = (v - v0) / dt is 0 throughout, so one
    # mapping per command is the closed loop the node would run.
    inputs = np.array([twist_to_input(model, v, w, p, x0, None, dt=dt)
                       for v, w in twist_program(dt)])
    return rollout(model, x0, inputs, dt, p, method), inputs


# %%
def main(argv=None):
    """Draw the four paths and print the inputs and the deviation from the arc chain."""
    args = parse_args(__doc__, argv)
    truth = arc_chain()
    ends = np.cumsum([round(d / DT) for d, _ in SEGMENTS])
    ends_euler = np.cumsum([round(d / DT_EULER) for d, _ in SEGMENTS])
    numbers = {'truth_final': truth[-1].tolist(), 'models': {}}
    rows = []
    fig, axes = plt.subplots(1, 4, figsize=(15, 4.2), sharex=True, sharey=True)
    for ax, name in zip(axes, MODELS):
        model = get_model(name)
        states, inputs = drive(name, DT, 'exact')
        euler, _ = drive(name, DT_EULER, 'euler')
        at_ends = states[np.concatenate([[0], ends])]
        dev = np.max(np.hypot(at_ends[:, 0] - truth[:, 0], at_ends[:, 1] - truth[:, 1]))
        euler_end = euler[np.concatenate([[0], ends_euler])]
        dev_euler = np.max(np.hypot(euler_end[:, 0] - truth[:, 0],
                                    euler_end[:, 1] - truth[:, 1]))
        left_turn = inputs[ends[0]]  # the input during the left turn
        numbers['models'][name] = {
            'final': states[-1, :3].tolist(), 'max_deviation': float(dev),
            'euler_max_deviation': float(dev_euler), 'left_turn_input': left_turn.tolist(),
            'input_names': list(model.input_names)}
        label = ', '.join(f'{n} = {v:.4g} {u}' for n, v, u in
                          zip(model.input_names, left_turn, model.input_units))
        rows.append([name, label, f'{states[-1, 0]:.6f}', f'{states[-1, 1]:.6f}',
                     f'{dev:.1e}', f'{dev_euler:.3f}'])
        ax.plot(states[:, 0], states[:, 1], '-', lw=2, label=f'exact, dt = {DT} s')
        ax.plot(euler[:, 0], euler[:, 1], '--', label=f'euler, dt = {DT_EULER} s')
        ax.plot(truth[:, 0], truth[:, 1], 'k+', ms=10, label='closed-form arc ends')
        ax.set(title=f'{name}\nleft turn: {label}', xlabel='x [m]', aspect='equal')
        ax.title.set_fontsize(8)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel('y [m]')
    axes[0].legend(fontsize=7)
    print_table(f"Same command (v = {V} m/s, omega in steps) through each model's inputs: "
                'final position and largest distance from the closed-form arc chain',
                ['model', 'input during the left turn', 'x [m]', 'y [m]', 'exact dev [m]',
                 'euler dev [m]'], rows)
    print(f'closed form: x = {truth[-1, 0]:.6f} m, y = {truth[-1, 1]:.6f} m')
    save(args, 'ch1_robot_models', fig, numbers)
    return numbers


# %%
if __name__ == '__main__':
    main()
