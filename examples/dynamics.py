"""
The chapter's Dynamics base class (Problems 2 and 3), written over the core.

``step(x, u, dt)`` propagates one step with disturbances, ``rollout(x0, controls, dt,
n_rollouts)`` repeats it. The integration, the input bounds and the disturbance are the
core's (robodyn_ros.core.step, InputLimits, and additive Gaussian noise of std sigma sqrt(dt)
per step, sigma in state units per sqrt(second), as core.ProcessNoise); these classes only
arrange the loops the way each Problem asks.
"""

import numpy as np
from robodyn_ros.core import apply_limits, get_model, InputLimits, step, validate_limits

__all__ = ['Dynamics', 'RobotDynamics', 'DoubleIntegratorDynamics']


class Dynamics:
    """
    A model with an integrator, optional input bounds and additive process noise.

    :param model: core model name.
    :param method: core integrator name.
    :param limits: InputLimits or None.
    :param noise_std: per-state std [state unit / sqrt(s)], or None.
    :param seed: seed of the disturbance generator.
    """

    def __init__(self, model, method, limits=None, noise_std=None, seed=0):
        self.model = get_model(model)
        self.method = method
        self.limits = validate_limits(self.model, limits) if limits is not None else None
        self.noise_std = np.zeros(self.model.n_states) if noise_std is None \
            else np.asarray(noise_std, dtype=float)
        self.rng = np.random.default_rng(seed)

    def applied(self, u, dt):
        """Return the input after the bounds (u itself without limits)."""
        if self.limits is None:
            return np.asarray(u, dtype=float)
        return apply_limits(self.limits, u, u, dt)[0]

    def step(self, x, u, dt):
        """Return the next state (n,) or batch (B, n): integrate, then add the disturbance."""
        x_next = step(self.model, x, self.applied(u, dt), dt, method=self.method)
        return x_next + self.noise_std * np.sqrt(dt) * self.rng.standard_normal(x_next.shape)

    def rollout(self, x0, controls, dt, n_rollouts):
        """Return (n_rollouts, T + 1, n) states of repeated rollouts of one control sequence."""
        raise NotImplementedError

    def rollout_looped(self, x0, controls, dt, n_rollouts):
        """Roll out with two for-loops, one trajectory and one step at a time."""
        states = np.empty((n_rollouts, len(controls) + 1, self.model.n_states))
        for i in range(n_rollouts):
            states[i, 0] = x0
            for k, u in enumerate(controls):
                states[i, k + 1] = self.step(states[i, k], u, dt)
        return states


class RobotDynamics(Dynamics):
    """Problem 2: the unicycle (eq. 1.34), Euler, |v| <= 0.75 m/s, |omega| <= 1.0 rad/s."""

    def __init__(self, noise_std=None, seed=0):
        super().__init__('unicycle', 'euler', InputLimits.symmetric((0.75, 1.0)), noise_std,
                         seed)

    def rollout(self, x0, controls, dt, n_rollouts):
        """Roll out with two for-loops calling step, as Problem 2 asks."""
        return self.rollout_looped(x0, controls, dt, n_rollouts)


class DoubleIntegratorDynamics(Dynamics):
    """Problem 3: the double integrator (eq. 1.35), its exact step, the batch stepped at once."""

    def __init__(self, noise_std=None, seed=0):
        super().__init__('double_integrator', 'exact', None, noise_std, seed)

    def rollout(self, x0, controls, dt, n_rollouts):
        """One for-loop over time; each step moves the whole batch (Problem 3)."""
        states = np.empty((n_rollouts, len(controls) + 1, self.model.n_states))
        states[:, 0] = x0
        for k, u in enumerate(controls):
            states[:, k + 1] = self.step(states[:, k], u, dt)
        return states
