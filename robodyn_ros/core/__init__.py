"""
robodyn_ros.core: the pure-numpy modeling core (no ROS, no bags; usable in a notebook).

Models ``x' = f(x, u, p)`` (or time-varying ``f(t, x, u, p)``) with the batch axis first,
integrators (fixed-step, exact, and scipy's adaptive solvers on demand), input limits, seeded
process noise, rollouts, the command mapping, the engine the node and the offline replay share
(robots as rows of arrays, one group per model and method: ``Group``, the robot handle
``TickEngine``, the named fleet ``FleetEngine``; ``Simulator`` one robot's step), and the world
geometry (occupancy grid, ray-cast scans, footprint collisions). See
doc/ARCHITECTURE.md ("Core API").

For example::

    >>> from robodyn_ros.core import rollout, InputLimits
    >>> import numpy as np
    >>> states = rollout('unicycle', np.zeros(3), np.tile([0.5, 0.2], (100, 1)), 0.1)
    >>> states.shape
    (101, 3)
"""

from .adaptive import ADAPTIVE_METHODS
from .commands import (
    limited_twist_to_input, STEERING_INPUTS, twist_to_input, wheel_rates, wheel_speeds_to_input)
from .engine import EngineCounts, EngineRun, Refusal, RobotSpec, RunError, stamp_is_stale, \
    TickEngine, TickResult
from .errors import CoreError, MissingDependency
from .fleet import FleetEngine, FleetTick
from .frames import compose_pose, invert_pose, quaternion_to_yaw, yaw_to_quaternion
from .group import Group, GroupRun, GroupTick
from .hold import CommandHold, Holds
from .integrators import (
    default_integrator, euler, integrator_names, INTEGRATORS, midpoint, resolve_method, rk4,
    step, wrap_angle)
from .limits import apply_limits, InputLimits, TwistLimits, validate_limits
from .linear import expm, LinearModel, nth_order
from .models import (
    arc_displacement, body_velocity, Constraint, CountingRhs, get_model,
    Model, model_names, MODELS, resolve_params, validate_params)
from .noise import ProcessNoise, validate_noise_std
from .odometry import EncoderNoise, validate_encoder_noise
from .pfaffian import (
    constant_twist, constraint_names, detect_slip, SlipReport, trajectory_residuals)
from .rollout import rollout
from .simulator import Simulator, Stepper, StepResult, tick_period_ns
from .usermodel import columns, stack_like
from .world import (
    cast_rays, disc_penetration, gate_steps, grid_penetration, LaserSpec, NO_RETURN_MODES,
    OccupancyGrid, scan)

__all__ = [
    'CoreError', 'MissingDependency', 'ADAPTIVE_METHODS',
    'quaternion_to_yaw', 'yaw_to_quaternion', 'compose_pose', 'invert_pose',
    'Model', 'CountingRhs', 'MODELS', 'get_model', 'model_names', 'body_velocity',
    'resolve_params', 'validate_params', 'arc_displacement',
    'euler', 'midpoint', 'rk4', 'INTEGRATORS', 'integrator_names', 'default_integrator',
    'resolve_method', 'step', 'wrap_angle',
    'InputLimits', 'TwistLimits', 'apply_limits', 'validate_limits',
    'ProcessNoise', 'validate_noise_std', 'EncoderNoise', 'validate_encoder_noise',
    'constant_twist', 'constraint_names', 'detect_slip', 'SlipReport', 'trajectory_residuals',
    'Constraint',
    'rollout', 'columns', 'stack_like', 'LinearModel', 'nth_order', 'expm',
    'twist_to_input', 'limited_twist_to_input', 'wheel_speeds_to_input', 'wheel_rates',
    'STEERING_INPUTS',
    'Simulator', 'StepResult', 'CommandHold', 'Stepper', 'Holds', 'tick_period_ns',
    'RobotSpec', 'TickEngine', 'TickResult', 'EngineCounts', 'Refusal', 'stamp_is_stale',
    'EngineRun', 'RunError',
    'FleetEngine', 'FleetTick', 'Group', 'GroupTick', 'GroupRun',
    'OccupancyGrid', 'LaserSpec', 'NO_RETURN_MODES', 'cast_rays', 'scan',
    'grid_penetration', 'disc_penetration', 'gate_steps',
]
