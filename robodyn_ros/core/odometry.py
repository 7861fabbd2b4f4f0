"""
Wheel-odometry errors: what the robot's own encoders report against the inputs truly applied.

A real wheel odometry integrates measured wheel speeds (or speed and steering angle) with the
nominal kinematics, so it drifts from the true pose. ``EncoderNoise`` turns the applied input
u of a tick into the measured one::

    u_measured[j] = (1 + scale[j]) * u[j] + std[j] / sqrt(dt) * N(0, 1)

per input component j: a constant scale error (a wheel radius that is not the nominal one)
and white measurement noise whose std is given per sqrt(second), as ``ProcessNoise``'s, so the
integrated error after a time T does not depend on the tick rate (the measured wheel angle
random-walks with variance std^2 T). One draw of shape (m,) per tick from
``numpy.random.default_rng(seed)``, only while the noise is on. The odometry integrates
u_measured with the same model and integrator as the true state; with the errors off it is
the true state.

Input layouts (core.models): diff_drive (omega_r, omega_l) [rad/s], so per-wheel errors; the
bicycle (v [m/s], phi [rad]), so speed and steering errors; the unicycle (v, omega).
"""

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

from .errors import CoreError
from .integrators import wrap_angle
from .models import get_model

__all__ = ['EncoderNoise', 'validate_encoder_noise', 'measure_rows', 'in_odom_rows']


@dataclass(frozen=True)
class EncoderNoise:
    """
    Per-input measurement errors of a wheel odometry.

    :ivar std: white-noise std per input [input unit * sqrt(s)] (>= 0).
    :ivar scale: scale error per input (a fraction: 0.01 reads 1 % high; > -1).
    :ivar seed: generator seed; None draws OS entropy (not reproducible).
    """

    std: tuple
    scale: tuple
    seed: Optional[int] = None

    @property
    def active(self) -> bool:
        """Whether the measured input can differ from the applied one."""
        return any(s > 0.0 for s in self.std) or any(e != 0.0 for e in self.scale)

    def generator(self) -> np.random.Generator:
        """Return a new generator at the start of this noise's sequence."""
        return np.random.default_rng(self.seed)

    def measure(self, u, dt: float, rng: np.random.Generator) -> list:
        """Return one tick's measured input (``measure_rows`` on one row)."""
        std = np.array([self.std])
        draw = rng.standard_normal((1, len(self.std))) if (std > 0.0).any() else 0.0
        return measure_rows(np.array([u], dtype=float), np.array([dt]), std,
                            np.array([self.scale]), draw)[0].tolist()


def measure_rows(u, dt, std, scale, draw):
    """
    Return the measured inputs of rows (K, m) applied over steps dt (K,) [s].

    ``u_measured = (1 + scale) u + std / sqrt(dt) * draw``, std and scale (K, m), draw the
    rows' standard normal draws (K, m) (0 where no std is on): the one measurement formula.
    """
    out = (1.0 + scale) * u
    return out + std / np.sqrt(np.reshape(dt, (-1, 1))) * draw


def validate_encoder_noise(model, std=None, scale=None, seed=None) -> EncoderNoise:
    """
    Check encoder errors for a model; returns them as an EncoderNoise (None entries = 0).

    :raises CoreError: wrong lengths, non-finite or negative std, scale <= -1, a bad seed.
    """
    model = get_model(model)
    m = model.n_inputs
    out = []
    for what, values in (('std', std), ('scale', scale)):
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
            if not math.isfinite(v) or (what == 'std' and v < 0.0) or \
                    (what == 'scale' and v <= -1.0):
                bound = '>= 0' if what == 'std' else '> -1'
                raise CoreError(f'encoder {what} of {name!r} must be finite and {bound}, '
                                f'got {v}')
        out.append(values)
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                             or seed < 0):
        raise CoreError(f'encoder noise seed must be a non-negative integer or None, got '
                        f'{seed!r}')
    return EncoderNoise(out[0], out[1], seed)


def in_odom_rows(x, map_to_odom):
    """
    Return map-frame states (K, n) in the odom frame: ``map_to_odom^-1 ⊕ x`` on the pose.

    Components after the pose (a speed) are copied.
    """
    c, s = np.cos(map_to_odom[:, 2]), np.sin(map_to_odom[:, 2])
    dx, dy = x[:, 0] - map_to_odom[:, 0], x[:, 1] - map_to_odom[:, 1]
    out = x.copy()
    out[:, 0] = c * dx + s * dy
    out[:, 1] = -s * dx + c * dy
    out[:, 2] = wrap_angle(x[:, 2] - map_to_odom[:, 2])
    return out
