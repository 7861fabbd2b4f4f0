"""
Compare a replay with the recorded odometry, and the tolerance tick quantisation allows.

Quantisation bound (doc/bags.md derives it): a raw command takes effect at the first tick at
or after its arrival, and node and recorder see the same arrival only to within scheduling
jitter, so any change of the applied body velocity can land one step early or late. Moving a
change (dv, dw) at step j (of length dt_j, the recorded spacing) by one step changes the
position by at most |dv| dt_j directly and the heading by |dw| dt_j, which turns the rest of
the path (length s_j) by that angle. To first order the effects add:

    e_pos <= sum_j dt_j (|dv_j| + |dw_j| s_j),    e_heading <= sum_j dt_j |dw_j|.

The odometry-only check has the same bound: the twist between two stamps is known only at
its ends, so each change may fall anywhere within its interval.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from robodyn_ros.bag.errors import ReplayError
from robodyn_ros.bag.recording import APPLIED_TOLERANCE
from robodyn_ros.bag.replay import ReplayResult

FLOOR = 1e-9
"""Rounding floor added to every tolerance [m] / [rad]."""


@dataclass(frozen=True)
class Comparison:
    """Errors of a replay against the recording, with where they occur."""

    ticks: int
    duration: float  # [s]
    max_position_error: float  # [m]
    max_position_time: float  # [s] since the first compared tick
    max_position_distance: float  # [m] along the recorded path
    rms_position_error: float  # [m]
    max_heading_error: float  # [rad]
    max_heading_time: float  # [s]
    max_heading_distance: float  # [m]
    tolerance_position: float  # [m]
    tolerance_heading: float  # [rad]
    tolerance_source: str

    @property
    def passed(self) -> bool:
        """Whether both maxima are within their tolerances."""
        return (self.max_position_error <= self.tolerance_position
                and self.max_heading_error <= self.tolerance_heading)

    @property
    def verdict(self) -> str:
        """PASS or FAIL."""
        return 'PASS' if self.passed else 'FAIL'

    def lines(self) -> list[str]:
        """Return a human-readable summary, one finding per line."""
        verdict = self.verdict
        return [
            f'ticks compared: {self.ticks} over {self.duration:.3f} s',
            f'max position error: {self.max_position_error:.3e} m at '
            f't={self.max_position_time:.3f} s ({self.max_position_distance:.3f} m along the '
            'path)',
            f'rms position error: {self.rms_position_error:.3e} m',
            f'max heading error: {self.max_heading_error:.3e} rad at '
            f't={self.max_heading_time:.3f} s ({self.max_heading_distance:.3f} m along the path)',
            f'tolerance: {self.tolerance_position:.3e} m, {self.tolerance_heading:.3e} rad '
            f'({self.tolerance_source})',
            f'result: {verdict}',
        ]


def errors(result: ReplayResult) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the per-tick position error [m] and absolute heading error [rad].

    :raises ReplayError: the bag had no recorded odometry to compare with.
    """
    if len(result.recorded_pose) != len(result.state):
        raise ReplayError(f'{result.recording.command_topic}: the bag holds no recorded '
                          'odometry to compare with')
    replayed = result.pose
    recorded = result.recorded_pose
    position = np.hypot(replayed[:, 0] - recorded[:, 0], replayed[:, 1] - recorded[:, 1])
    dyaw = replayed[:, 2] - recorded[:, 2]
    heading = np.abs(np.arctan2(np.sin(dyaw), np.cos(dyaw)))
    return position, heading


def path_length(pose: np.ndarray) -> np.ndarray:
    """Return the cumulative path length [m] at each pose, starting at 0."""
    if len(pose) == 0:
        return np.zeros(0)
    steps = np.hypot(np.diff(pose[:, 0]), np.diff(pose[:, 1]))
    return np.concatenate([[0.0], np.cumsum(steps)])


def quantisation_tolerance(result: ReplayResult) -> tuple[float, float]:
    """
    Return the (position [m], heading [rad]) bound for a one-step shift of every change.

    Each change of the applied body velocity counts with the length of the step it entered
    on, the recorded spacing (``ReplayResult.change``): e_pos <= sum_j (c_v,j + c_w,j s_j),
    e_heading <= sum_j c_w,j with c_v = sum step |dv|, c_w = sum step |dw| into tick j.
    """
    if len(result.twist) < 2:
        return FLOOR, FLOOR
    change = result.change
    if change is None:  # a result built by hand: the nominal period at every tick
        previous = np.vstack([result.recording.odom_twist[0] if result.start == 'bag'
                              else np.zeros(2), result.twist[:-1]])
        change = result.dt * np.abs(result.twist - previous)
    s = path_length(result.recorded_pose)
    remaining = s[-1] - s
    position = float(np.sum(change[:, 0] + change[:, 1] * remaining))
    heading = float(np.sum(change[:, 1]))
    return position + FLOOR, heading + FLOOR


MIN_TICKS = 2
"""Fewer compared ticks than this are refused (a comparison of one tick proves nothing)."""


def compare(result: ReplayResult, *, tolerance_position: float | None = None,
            tolerance_heading: float | None = None) -> Comparison:
    """
    Compare replayed and recorded poses tick by tick.

    Tolerances default to ``APPLIED_TOLERANCE`` for a replay of the applied input and to
    :func:`quantisation_tolerance` for raw commands; an explicit value overrides.
    """
    position, heading = errors(result)
    if len(position) < MIN_TICKS:
        raise ReplayError(f'{result.recording.odom_topic or result.recording.command_topic}: '
                          f'{len(position)} tick(s) to compare; a comparison needs at least '
                          f'{MIN_TICKS}')
    if result.recording.command_kind == 'applied':
        tol_p, tol_h = APPLIED_TOLERANCE, APPLIED_TOLERANCE
        source = f'{result.recording.command_topic.strip("/")}: exact'
    elif result.recording.command_kind == 'odometry':
        tol_p, tol_h = quantisation_tolerance(result)
        source = 'odometry only: one-interval bound of its twist changes'
    else:
        tol_p, tol_h = quantisation_tolerance(result)
        source = 'one-tick quantisation bound'
    if tolerance_position is not None:
        tol_p, source = float(tolerance_position), 'given'
    if tolerance_heading is not None:
        tol_h, source = float(tolerance_heading), 'given'
    t = result.t
    s = path_length(result.recorded_pose)
    ip = int(np.argmax(position))
    ih = int(np.argmax(heading))
    return Comparison(
        ticks=len(position),
        duration=float(t[-1]) if len(t) else 0.0,
        max_position_error=float(position[ip]),
        max_position_time=float(t[ip]),
        max_position_distance=float(s[ip]),
        rms_position_error=float(math.sqrt(np.mean(position ** 2))),
        max_heading_error=float(heading[ih]),
        max_heading_time=float(t[ih]),
        max_heading_distance=float(s[ih]),
        tolerance_position=tol_p,
        tolerance_heading=tol_h,
        tolerance_source=source,
    )
