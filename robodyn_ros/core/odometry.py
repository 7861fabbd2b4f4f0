"""
Wheel-odometry errors: what the robot's own encoders report against the inputs truly applied.

A real wheel odometry integrates measured wheel speeds (or speed and steering angle) with the
nominal kinematics, so it drifts from the true pose. ``EncoderNoise.measure`` turns the input u
applied over a tick of dt into the measured one, per input component j::

    d[j] = (1 + scale[j]) * u[j] * dt + sqrt((motion_std[j]^2 * |u[j]| + std[j]^2) * dt) * z[j]
    u_measured[j] = d[j] / dt                        (z[j] ~ N(0, 1))

- ``scale``: a constant scale error (a wheel radius that is not the nominal one, as
  diff_drive_controller's radius multipliers).
- ``motion_std``: noise per unit of motion: the measured increment's variance grows with the
  rotation (or distance) itself, motion_std^2 per unit, so an encoder at rest reads exactly 0 and
  the error after a drive depends on the distance, not on the time or the tick rate.
- ``std``: white noise in time [input unit * sqrt(s)] (a measured angle's reading noise); the
  integral of a rate input random-walks with variance std^2 T, at rest too.
- ``count``: encoder quantisation: the increment is counted in whole counts of this size
  [input unit * s] (2 pi / ticks per revolution for a wheel); ``phase`` carries each encoder's
  position within its count from tick to tick (rounding to the nearest count, never drifting).

One draw of z of u's shape per tick from the generator, only while some std is positive, so a
seeded run is reproducible and the stream does not depend on the motion. The odometry
integrates u_measured with the same model and integrator as the true state; with the errors
off it is the true state.

Input layouts (core.models): diff_drive (omega_r, omega_l) [rad/s], so per-wheel errors; the
bicycle (v [m/s], phi [rad]), so speed and steering errors; the unicycle (v, omega).
"""

from dataclasses import dataclass
from functools import cached_property
import math
from typing import Optional

import numpy as np

from .errors import CoreError
from .frames import compose_pose, invert_pose
from .models import get_model
from .simulator import Simulator

__all__ = ['EncoderNoise', 'validate_encoder_noise', 'WheelOdometry']


@dataclass(frozen=True)
class EncoderNoise:
    """
    Per-input measurement errors of a wheel odometry (the formula in the module docstring).

    :ivar std: white-noise std per input [input unit * sqrt(s)] (>= 0).
    :ivar scale: scale error per input (a fraction: 0.01 reads 1 % high; > -1).
    :ivar seed: generator seed; None draws OS entropy (not reproducible).
    :ivar motion_std: noise per unit of motion [sqrt(input unit * s)] (>= 0): the std of the
        measured rotation [rad] after 1 rad of wheel rotation, of the distance after 1 m.
    :ivar count: quantisation step per input [input unit * s] (>= 0; 0: none).
    """

    std: tuple
    scale: tuple
    seed: Optional[int] = None
    motion_std: Optional[tuple] = None
    count: Optional[tuple] = None

    @property
    def active(self) -> bool:
        """Whether the measured input can differ from the applied one."""
        return self._arrays[1] or any(e != 0.0 for e in self.scale) or self._arrays[3]

    @cached_property
    def _arrays(self) -> tuple:
        """(1 + scale, drawn, (std^2, motion_std^2), counted, (count, counted mask)) per input."""
        motion = self.motion_std or (0.0,) * len(self.std)
        count = np.array(self.count or (0.0,) * len(self.std))
        return (1.0 + np.array(self.scale), any(s > 0.0 for s in self.std + motion),
                (np.square(self.std), np.square(motion)), bool(np.any(count > 0.0)),
                (np.where(count > 0.0, count, 1.0), count > 0.0))

    def generator(self) -> np.random.Generator:
        """Return a new generator at the start of this noise's sequence."""
        return np.random.default_rng(self.seed)

    def phase(self, shape=None) -> np.ndarray:
        """Return the encoders' starting positions within their counts (mid-count)."""
        return np.full(shape or len(self.scale), 0.5)

    def measure(self, u, dt: float, rng, phase=None) -> np.ndarray:
        """
        Return the measured input (shape of u, (..., m)) of a tick of dt [s] applying u.

        :param rng: a Generator, or one per row of u (N, m): a fleet's per-robot streams.
            Drawn from (z of u's shape) only if some std is positive.
        :param phase: the encoders' positions within their counts (``phase()``, u's shape),
            updated in place; needed for the quantisation (``count``), else unused.
        """
        gain, drawn, (std2, motion2), quantised, (step, counted) = self._arrays
        u = np.asarray(u, dtype=float)
        out = gain * u
        if drawn:
            if isinstance(rng, np.random.Generator):
                z = rng.standard_normal(u.shape)
            else:
                z = np.stack([g.standard_normal(u.shape[-1]) for g in rng])
            out = out + np.sqrt(std2 + motion2 * np.abs(u)) * (1.0 / math.sqrt(dt)) * z
        if phase is not None and quantised:
            position = phase + out * dt / step
            whole = np.floor(position)
            phase[...] = np.where(counted, position - whole, phase)
            out = np.where(counted, whole * step / dt, out)
        return out


def validate_encoder_noise(model, std=None, scale=None, seed=None, *, motion_std=None,
                           count=None) -> EncoderNoise:
    """
    Check encoder errors for a model; returns them as an EncoderNoise (None entries = 0).

    :raises CoreError: wrong lengths, non-finite or negative std / motion_std / count,
        scale <= -1, a bad seed.
    """
    model = get_model(model)
    m = model.n_inputs
    out = []
    for what, values in (('std', std), ('scale', scale), ('motion_std', motion_std),
                         ('count', count)):
        if values is None:
            values = (0.0,) * m
        try:
            values = tuple(0.0 if v is None else float(v) for v in values)
        except (TypeError, ValueError):
            raise CoreError(f'encoder {what} must be a sequence of {m} numbers, got '
                            f'{values!r}') from None
        if len(values) != m:
            raise CoreError(f'encoder {what} must have {m} entries for model {model.name!r} '
                            f'({", ".join(model.input_names)}), got {len(values)}')
        for name, v in zip(model.input_names, values):
            if not math.isfinite(v) or (what != 'scale' and v < 0.0) or \
                    (what == 'scale' and v <= -1.0):
                bound = '> -1' if what == 'scale' else '>= 0'
                raise CoreError(f'encoder {what} of {name!r} must be finite and {bound}, '
                                f'got {v}')
        out.append(values)
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                             or seed < 0):
        raise CoreError(f'encoder noise seed must be a non-negative integer or None, got '
                        f'{seed!r}')
    return EncoderNoise(out[0], out[1], seed, out[2], out[3])


class WheelOdometry:
    """
    A robot's wheel odometry beside its true state: the odom-frame pose and map -> odom.

    The true state (``Simulator`` of the tick engine) is in the map frame. The odometry is
    ``map_to_odom^-1 ⊕ truth`` while the encoder errors are off (so with map -> odom the
    identity it is the true state, bit for bit), else its own integration of the measured
    inputs with the same model and method, starting where the truth was. Only the pose (x, y,
    yaw) is transformed; further state components (a speed) are copied.

    :param model: registry name; :param method: integrator; :param params: model parameters.
    :param noise: the EncoderNoise (``validate_encoder_noise``).
    """

    def __init__(self, model, method, params, noise: EncoderNoise):
        self.noise = noise
        self._rng = noise.generator()
        self._phase = noise.phase()
        self._sim = Simulator(model, method, params) if noise.active else None
        self.map_to_odom = (0.0, 0.0, 0.0)

    @property
    def drifts(self) -> bool:
        """Whether the odometry integrates measured inputs (encoder errors on)."""
        return self._sim is not None

    def set_params(self, params) -> None:
        """Take new model parameters (the nominal geometry the odometry integrates with)."""
        if self._sim is not None:
            self._sim.set_params(params)

    def in_odom(self, x_map) -> list:
        """Return a map-frame state in the odom frame."""
        x = list(x_map)
        if self.map_to_odom == (0.0, 0.0, 0.0):
            return x
        return list(compose_pose(invert_pose(self.map_to_odom), x[:3])) + x[3:]

    def in_map(self, x_odom) -> list:
        """Return an odom-frame state in the map frame."""
        x = list(x_odom)
        if self.map_to_odom == (0.0, 0.0, 0.0):
            return x
        return list(compose_pose(self.map_to_odom, x[:3])) + x[3:]

    def start(self, x_map, *, keep_map_to_odom: bool = False) -> list:
        """
        Start the odometry where the robot truly is (at rest); return the odom-frame state.

        map -> odom becomes the identity unless kept (a teleport in the odom frame keeps it).
        """
        if not keep_map_to_odom:
            self.map_to_odom = (0.0, 0.0, 0.0)
        x = self.in_odom(x_map)
        if self._sim is not None:
            self._sim.reset(x)
            self._phase = self.noise.phase()
        return x

    def place(self, x_map, x_map_before) -> None:
        """
        Move map -> odom only: the robot is (now) at ``x_map``, was at ``x_map_before``.

        What a localizer's correction (or initialpose in the map frame) does: the odom-frame
        pose stays what it was (REP-105: odom is continuous), map -> odom = truth ⊕ odom^-1.
        """
        odom = self.state(x_map_before)
        self.map_to_odom = compose_pose(list(x_map)[:3], invert_pose(odom[:3]))

    def update(self, x_map, u_applied, dt: float, moved: bool = True):
        """
        Advance one tick: return (odom-frame state, measured input).

        ``moved`` False (a step the world refused): the wheels did not turn, the odometry
        stays (the encoders' count positions too); the measurement noise is drawn all the same,
        so the stream does not depend on collisions.
        """
        if self._sim is None:
            if self.map_to_odom == (0.0, 0.0, 0.0):  # in_odom, without the call (per tick)
                return list(x_map), list(u_applied)
            return self.in_odom(x_map), list(u_applied)
        u = self.noise.measure(u_applied, dt, self._rng,
                               self._phase if moved else self._phase.copy()).tolist()
        if moved:
            self._sim.step_or_hold(u, dt)
        return self._sim.state.tolist(), u

    def state(self, x_map) -> list:
        """Return the odom-frame state for the current true state."""
        return self.in_odom(x_map) if self._sim is None else self._sim.state.tolist()
