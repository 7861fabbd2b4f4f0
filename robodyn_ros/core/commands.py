"""
Mapping between ROS-style commands (Twist, wheel speeds) and model inputs.

Shared by the node and the offline replay so both turn a command into the same input.
"""

from collections.abc import Mapping
import math

import numpy as np

from .errors import CoreError
from .models import body_velocity_scalar, get_model, MODELS

__all__ = ['twist_to_input', 'limited_twist_to_input', 'wheel_speeds_to_input', 'wheel_rates',
           'STEERING_INPUTS', 'COMMAND_BOUND', 'wheel_speeds', 'yaw_rate_steering',
           'speed_step_acceleration', 'twist_mapping_is_constant']

STEERING_INPUTS = ('yaw_rate', 'angle')
"""How a Twist's angular.z drives the bicycle: as a yaw rate, or directly as the angle phi."""

COMMAND_BOUND = 1e6
"""
Sanity bound on the magnitude of every commanded value (linear.x [m/s], angular.z [rad/s],
wheel speeds [rad/s]): a command beyond it is refused, like a NaN one (``core.engine``). It is
far beyond any robot, and keeps every mapped input and state finite: 1e6 m/s over the
smallest wheel radius (1e-6 m) is 1e12 rad/s, over the shortest tick (1 ms) 1e9 m/s^2.
"""

_MAX_STEER = math.nextafter(0.5 * math.pi, 0.0)  # [rad], largest float below pi/2


def wheel_speeds(v: float, omega: float, p: Mapping[str, float]) -> tuple[float, float]:
    """
    Differential-drive inverse kinematics: (v [m/s], omega [rad/s]) -> (omega_l, omega_r).

    omega_l = (v - omega L/2) / r, omega_r = (v + omega L/2) / r [rad/s]; the one place these
    are written (the forward map is ``models.wheel_twist``).
    """
    r = p['wheel_radius']
    half_track = 0.5 * p['wheel_separation']
    return (v - omega * half_track) / r, (v + omega * half_track) / r


def yaw_rate_steering(linear_x, angular_z, wheelbase, phi_prev):
    """
    Return the bicycle's steering angle for a yaw-rate twist: phi = atan(omega L / v) [rad].

    The steering_controllers_library rule: ``phi_prev`` is held when v == 0; atan of a huge
    ratio rounds to pi/2, where tan(phi) is meaningless, so phi stays just inside it. Floats,
    or arrays (elementwise through libm's atan, as for one robot: numpy's SIMD arctan may
    differ in the last bit).
    """
    if isinstance(linear_x, np.ndarray):
        shape = np.broadcast_shapes(*(np.shape(a) for a in (linear_x, angular_z, wheelbase,
                                                            phi_prev)))
        rows = zip(*(np.broadcast_to(a, shape).tolist() for a in (linear_x, angular_z,
                                                                  wheelbase, phi_prev)))
        return np.array([yaw_rate_steering(*row) for row in rows], dtype=float).reshape(shape)
    if linear_x == 0.0:
        return phi_prev
    phi = math.atan(angular_z * wheelbase / linear_x)
    return max(-_MAX_STEER, min(_MAX_STEER, phi))


def speed_step_acceleration(linear_x, speed, dt):
    """Return the acceleration [m/s^2] reaching ``linear_x`` from ``speed`` in one step dt."""
    return (linear_x - speed) / dt


def twist_mapping_is_constant(model, steering_input='yaw_rate') -> bool:
    """
    Whether ``twist_to_input`` reads the command alone (not the state, the last input or dt).

    From the model's own declaration (``Model.twist_reads``, ``Model.angle_steering``): true
    for the unicycle, diff_drive and the bicycle steered by angle; the bicycle's yaw-rate rule
    holds the last steering angle at v = 0, the dynamic models reach a speed from the current
    one. ``TickEngine.run`` maps such a held twist once, not at every step.
    """
    model = get_model(model)
    return not model.twist_reads or (model.angle_steering and steering_input == 'angle')


def twist_to_input(model, linear_x, angular_z, p, state, u_prev, *, steering_input='yaw_rate',
                   dt=None):
    """
    Model input for a body-frame twist command (linear.x [m/s], angular.z [rad/s]).

    - unicycle: (v, omega) = (linear_x, angular_z).
    - diff_drive: inverse wheel kinematics omega_r = (v + omega L/2) / r,
      omega_l = (v - omega L/2) / r.
    - bicycle: phi = atan(omega L / v) (the steering_controllers_library rule), holding
      u_prev's phi when v == 0 (or the ratio is not finite); with steering_input='angle',
      angular_z is phi itself.
    - unicycle_dynamic: (omega, a) = (angular_z, (linear_x - v) / dt), the acceleration that
      reaches the commanded speed in one step (limits are applied afterwards).
    - double_integrator: world-frame acceleration reaching the commanded body-frame velocity
      (heading taken from the current velocity direction, 0 at rest) in one step.

    :returns: The input, a float64 array of shape (m,).

    :raises CoreError: non-finite command, unknown steering_input, missing dt where needed.
    """
    model = get_model(model)
    linear_x = float(linear_x)
    angular_z = float(angular_z)
    if not (math.isfinite(linear_x) and math.isfinite(angular_z)):
        raise CoreError(f'twist command is not finite: linear.x={linear_x}, '
                        f'angular.z={angular_z}')
    name = model.name
    if name == 'unicycle':
        return np.array([linear_x, angular_z])
    if name == 'diff_drive':
        omega_l, omega_r = wheel_speeds(linear_x, angular_z, p)
        return np.array([omega_r, omega_l])
    if name == 'bicycle':
        if steering_input == 'angle':
            phi = angular_z
        elif steering_input == 'yaw_rate':
            phi = yaw_rate_steering(linear_x, angular_z, p['wheelbase'],
                                    float(u_prev[1]) if u_prev is not None else 0.0)
        else:
            raise CoreError(f'unknown steering_input {steering_input!r}; expected one of '
                            f'{", ".join(STEERING_INPUTS)}')
        return np.array([linear_x, phi])
    if dt is None or not (math.isfinite(float(dt)) and float(dt) > 0.0):
        raise CoreError(f'model {name!r} needs dt > 0 [s] to turn a velocity command into an '
                        f'acceleration, got {dt!r}')
    dt = float(dt)
    if name == 'unicycle_dynamic':
        return np.array([angular_z, speed_step_acceleration(linear_x, float(state[3]), dt)])
    # double_integrator: body-frame forward velocity command along the current velocity.
    vx, vy = float(state[2]), float(state[3])
    speed = math.hypot(vx, vy)
    c, s = (vx / speed, vy / speed) if speed > 0.0 else (1.0, 0.0)
    return np.array([(linear_x * c - vx) / dt, (linear_x * s - vy) / dt])


def limited_twist_to_input(model, linear_x, angular_z, p, state, u_prev, *, twist_limits=None,
                           steering_input='yaw_rate', dt=None):
    """
    Apply a twist's limits, then map it with ``twist_to_input``: what one tick does.

    The node's tick and the offline replay both call this, so a replay of raw cmd_vel limits
    exactly as the node did. The acceleration bounds of ``twist_limits`` act relative to the
    previously applied body twist, read from ``u_prev`` by the model's forward kinematics
    (``models.body_velocity_scalar``; for diff_drive ``models.wheel_twist`` of the applied
    wheel speeds, so wheel limits that cut the last step are accounted for).

    :param twist_limits: a ``limits.TwistLimits`` (None: no twist limits).
    :returns: (u, twist_clipped): the input (before the input limits, which
        ``Simulator.step`` applies) and whether the twist limits changed the command.
    :raises CoreError: as ``twist_to_input``.
    """
    clipped = False
    if twist_limits is not None:
        prev = None
        if u_prev is not None and twist_limits.has_rate:
            v_prev, _, omega_prev = body_velocity_scalar(
                get_model(model), state, [float(c) for c in u_prev], p)
            prev = (float(v_prev), float(omega_prev))
        linear_x, angular_z, clipped = twist_limits.apply(float(linear_x), float(angular_z),
                                                          prev, dt)
    u = twist_to_input(model, linear_x, angular_z, p, state, u_prev,
                       steering_input=steering_input, dt=dt)
    return u, clipped


def wheel_speeds_to_input(model, left, right, p):
    """
    Input (omega_r, omega_l) [rad/s] from a [left, right] wheel-speed command (diff_drive).

    :raises CoreError: the model is not diff_drive, or a speed is not finite.
    """
    model = get_model(model)
    if model.name != 'diff_drive':
        raise CoreError(f'wheel-speed commands need model diff_drive, not {model.name!r}')
    left, right = float(left), float(right)
    if not (math.isfinite(left) and math.isfinite(right)):
        raise CoreError(f'wheel speeds are not finite: left={left}, right={right}')
    return np.array([right, left])


def wheel_rates(model, x, u, p):
    """
    (omega_left, omega_right) [rad/s] of the wheels, for joint_states.

    diff_drive reads them from its input; the other wheeled models map their forward speed and
    yaw rate through a differential-drive axle of ``wheel_radius`` / ``wheel_separation`` from
    ``p`` (TurtleBot3 burger geometry if absent). The double integrator has no wheels (0, 0).
    """
    model = get_model(model)
    name = model.name
    if name == 'diff_drive':
        return float(u[1]), float(u[0])
    # Models without wheel parameters borrow the diff_drive defaults (TurtleBot3 burger).
    p = {**MODELS['diff_drive'].param_defaults, **MODELS['bicycle'].param_defaults, **(p or {})}
    if name == 'unicycle':
        v, omega = float(u[0]), float(u[1])
    elif name == 'bicycle':
        v = float(u[0])
        omega = v * math.tan(float(u[1])) / p['wheelbase']
    elif name == 'unicycle_dynamic':
        v, omega = float(x[3]), float(u[0])
    else:
        return 0.0, 0.0
    return wheel_speeds(v, omega, p)
