"""
World geometry of the core: occupancy grid, ray casting, scans, footprint collisions.

Truths: the analytic room and circles of test/scenes.py (closed-form distances), a per-beam
fine-sampling reference written here (an independent, slow algorithm), closed-form disc
overlaps and the distance from a point to a square.
"""

import math

import numpy as np
import pytest
from robodyn_ros.core import CoreError
from robodyn_ros.core.world import (
    cast_rays, disc_penetration, gate_steps, grid_penetration, LaserSpec, OccupancyGrid, scan)
import scenes

EXACT = 1e-9  # [m] for walls on cell boundaries the caster is exact up to rounding


def room_grid(origin=scenes.ROOM_ORIGIN):
    """Return the analytic room as a grid."""
    return OccupancyGrid(scenes.room_mask(), scenes.ROOM_RES, origin)


def sampled_range(grid, x, y, angle, max_range, step):
    """Walk the ray (the reference) in steps of ``step`` [m], one beam at a time, in Python."""
    x0, y0, yaw = grid.origin
    c0, s0 = math.cos(yaw), math.sin(yaw)
    c, s = math.cos(angle), math.sin(angle)
    n = int(max_range / step) + 1
    for k in range(n):
        d = k * step
        px, py = x + d * c - x0, y + d * s - y0
        i = math.floor((c0 * px + s0 * py) / grid.resolution)
        j = math.floor((-s0 * px + c0 * py) / grid.resolution)
        if 0 <= i < grid.width and 0 <= j < grid.height and grid.occupied[j, i]:
            return d
    return math.inf


@pytest.mark.parametrize('pose', [(0.0, 0.0), (1.3, -2.1), (-4.1, 3.3), (4.59, 0.7)])
def test_room_ranges_are_exact(pose):
    grid = room_grid()
    angles = np.linspace(-math.pi, math.pi, 721)
    got = cast_rays(grid, pose, angles, 30.0)
    expected = [scenes.room_distance(*pose, a) for a in angles]
    np.testing.assert_allclose(got, expected, rtol=0, atol=EXACT)


def test_room_and_a_disc_the_nearer_wins():
    grid = room_grid()
    disc = (1.5, 0.5, 0.3)  # another robot
    angles = np.linspace(-math.pi, math.pi, 1081)
    got = cast_rays(grid, (0.2, 0.1), angles, 30.0, discs=[disc])
    expected = [min(scenes.room_distance(0.2, 0.1, a), scenes.disc_distance(0.2, 0.1, a, *disc))
                for a in angles]
    np.testing.assert_allclose(got, expected, rtol=0, atol=EXACT)
    # The disc shadows some beams, and those read the disc, not the wall behind it.
    shadowed = np.isfinite([scenes.disc_distance(0.2, 0.1, a, *disc) for a in angles])
    assert 20 < shadowed.sum() < 200
    assert np.all(got[shadowed] < 1.5)


def test_discs_only_without_a_grid_and_origin_inside_a_disc():
    angles = np.linspace(-3, 3, 61)
    got = cast_rays(None, (0.0, 0.0), angles, 10.0, discs=[(3.0, 0.0, 1.0), (0.0, -2.0, 0.5)])
    expected = [min(scenes.disc_distance(0, 0, a, 3, 0, 1),
                    scenes.disc_distance(0, 0, a, 0, -2, 0.5)) for a in angles]
    np.testing.assert_allclose(got, expected, rtol=0, atol=EXACT)
    assert np.all(cast_rays(None, (3.2, 0.1), angles, 10.0, discs=[(3.0, 0.0, 1.0)]) == 0.0)


@pytest.mark.parametrize('yaw0', [0.3, -2.0])
def test_rotated_grid_is_the_rotated_room(yaw0):
    """The room's grid turned by yaw0 about the map origin, seen by a robot turned with it."""
    c, s = math.cos(yaw0), math.sin(yaw0)
    ox, oy, _ = scenes.ROOM_ORIGIN
    grid = room_grid((c * ox - s * oy, s * ox + c * oy, yaw0))
    x, y = 1.1, -0.7
    angles = np.linspace(-math.pi, math.pi, 361)
    got = cast_rays(grid, (c * x - s * y, s * x + c * y), angles + yaw0, 30.0)
    expected = [scenes.room_distance(x, y, a) for a in angles]
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


def test_rasterised_pillar_is_within_a_cell_of_the_circle():
    res, cells = 0.05, (120, 120)
    cx, cy, r = 3.02, 2.97, 0.61
    grid = OccupancyGrid(scenes.disc_mask(cells, res, (0.0, 0.0), cx, cy, r), res)
    angles = np.linspace(-0.5, 1.9, 400)
    got = cast_rays(grid, (0.4, 0.3), angles, 20.0)
    truth = np.array([scenes.disc_distance(0.4, 0.3, a, cx, cy, r) for a in angles])
    seen = np.isfinite(truth) & np.isfinite(got)
    assert seen.sum() > 30
    assert np.max(np.abs(got[seen] - truth[seen])) <= res * math.sqrt(2.0)


def test_random_grid_matches_the_sampled_reference():
    rng = np.random.default_rng(4)
    grid = OccupancyGrid(rng.random((50, 70)) < 0.04, 0.1, (-1.0, -2.0, 0.4))
    step = 0.0005
    for _ in range(150):
        x, y = rng.uniform(-3.0, 8.0), rng.uniform(-4.0, 7.0)
        a = rng.uniform(-math.pi, math.pi)
        got = cast_rays(grid, (x, y), [a], 6.0)[0]
        ref = sampled_range(grid, x, y, a, 6.0, step)
        if math.isinf(ref):
            # A beam grazing a cell corner between two samples: the exact caster sees it.
            assert math.isinf(got) or sampled_range(grid, x, y, a, 6.0, step / 50) < math.inf
        else:
            assert ref - step <= got <= ref + 1e-12


def test_clearance_is_the_chessboard_distance():
    rng = np.random.default_rng(8)
    for density in (0.0, 0.01, 0.2):
        occ = rng.random((23, 31)) < density
        occ[0, 0] = density > 0.0
        jj, ii = np.mgrid[0:23, 0:31]
        cells = np.argwhere(occ)
        if cells.size:
            brute = np.min(np.maximum(np.abs(jj[..., None] - cells[:, 0]),
                                      np.abs(ii[..., None] - cells[:, 1])), axis=-1)
        else:
            brute = np.full(occ.shape, 30000)
        np.testing.assert_array_equal(OccupancyGrid(occ, 0.1).clearance, brute)


def test_long_open_rays_skip_free_space_exactly():
    """A 2000-cell corridor with one post: the skip must not jump over it (or the far wall)."""
    occ = np.zeros((20, 2000), dtype=bool)
    occ[:, 1999] = True
    occ[9, 1500] = True
    grid = OccupancyGrid(occ, 0.01)
    got = cast_rays(grid, [(0.005, 0.095), (0.005, 0.155)], [0.0, 0.0], 50.0)
    np.testing.assert_allclose(got, [15.0 - 0.005, 19.99 - 0.005], atol=EXACT)


def test_outside_the_grid_and_range_limits():
    grid = room_grid()
    # From outside the room's grid, looking at it: the outer wall face at x = -5.
    got = cast_rays(grid, (-7.0, 0.0), [0.0, math.pi, 0.5 * math.pi], 30.0)
    np.testing.assert_allclose(got[0], 2.0, atol=EXACT)
    assert math.isinf(got[1]) and math.isinf(got[2])
    # A wall beyond max_range is not seen; one just inside it is.
    assert math.isinf(cast_rays(grid, (0.0, 0.0), [0.0], 4.8 - 1e-6)[0])
    assert cast_rays(grid, (0.0, 0.0), [0.0], 4.8 + 1e-6)[0] == pytest.approx(4.8, abs=EXACT)
    # Inside a wall: 0.
    assert np.all(cast_rays(grid, (-4.9, 0.0), [0.0, 2.0], 30.0) == 0.0)
    with pytest.raises(CoreError):
        cast_rays(grid, (0.0, math.nan), [0.0], 1.0)


def test_scan_beams_mount_and_no_return_modes():
    grid = room_grid()
    spec = LaserSpec(angle_min=-0.5 * math.pi, angle_max=0.5 * math.pi,
                     angle_increment=math.pi / 180, range_min=0.1, range_max=3.0,
                     mount=(0.2, 0.0, 0.0))
    assert spec.beam_count == 181 and spec.last_angle == pytest.approx(0.5 * math.pi)
    pose = (1.0, 0.5, 0.0)
    ranges = scan(grid, pose, spec)
    truth = np.array([scenes.room_distance(1.2, 0.5, a) for a in spec.beam_angles()])
    truth[truth > 3.0] = math.inf
    np.testing.assert_allclose(ranges, truth, atol=EXACT)
    assert np.isinf(ranges).sum() > 10 and np.all(ranges[np.isinf(ranges)] > 0)
    capped = scan(grid, pose, LaserSpec(**{**spec.__dict__, 'no_return': 'range_max'}))
    np.testing.assert_array_equal(capped, np.where(np.isinf(truth), 3.0, truth))
    # Too close: -inf (REP-117), or 0 in range_max mode; a disc 5 cm from the scanner.
    close = scan(grid, pose, spec, discs=[(1.4, 0.5, 0.15)])
    assert close[90] == -math.inf
    close = scan(grid, pose, LaserSpec(**{**spec.__dict__, 'no_return': 'range_max'}),
                 discs=[(1.4, 0.5, 0.15)])
    assert close[90] == 0.0


def test_scan_noise_is_seeded_gaussian_and_clipped():
    grid = room_grid()
    spec = LaserSpec(angle_min=0.0, angle_max=0.0, angle_increment=0.1, range_min=0.1,
                     range_max=10.0, noise_std=0.02)
    draws = np.array([scan(grid, (0.0, 0.0, 0.0), spec, rng=rng)[0]
                      for rng in [np.random.default_rng(7)] for _ in range(4000)])
    assert abs(draws.mean() - 4.8) < 4 * 0.02 / math.sqrt(4000)
    assert 0.02 * 0.95 < draws.std() < 0.02 * 1.05
    a = scan(grid, (0.0, 0.0, 0.0), LaserSpec(noise_std=0.05), rng=np.random.default_rng(3))
    b = scan(grid, (0.0, 0.0, 0.0), LaserSpec(noise_std=0.05), rng=np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    near = scan(grid, (4.75, 0.0, 0.0), LaserSpec(angle_min=0, angle_max=0, range_min=0.04,
                                                  noise_std=1.0), rng=np.random.default_rng(1))
    assert near[0] >= 0.04
    with pytest.raises(CoreError, match='generator'):
        scan(grid, (0.0, 0.0, 0.0), LaserSpec(noise_std=0.1))


@pytest.mark.parametrize('kwargs, match', [
    ({'angle_increment': 0.0}, 'angle_increment'),
    ({'angle_min': 1.0, 'angle_max': 0.5}, 'below angle_min'),
    ({'range_min': 2.0, 'range_max': 1.0}, 'range_min < range_max'),
    ({'noise_std': -1.0}, 'noise_std'),
    ({'no_return': 'nan'}, 'no_return'),
    ({'mount': (0.0, math.inf, 0.0)}, 'mount'),
])
def test_laser_spec_refuses_bad_values(kwargs, match):
    with pytest.raises(CoreError, match=match):
        LaserSpec(**kwargs)


def test_grid_values_round_trip_and_validation():
    values = np.array([[0, 100, -1], [65, 99, 100]], dtype=np.int8)
    grid = OccupancyGrid.from_values(values.reshape(-1), 3, 2, 0.1, (1.0, 2.0, 0.0))
    np.testing.assert_array_equal(grid.occupied, [[False, True, False], [False, False, True]])
    np.testing.assert_array_equal(grid.values(), values)
    np.testing.assert_array_equal(grid.unknown, [[False, False, True], [False, False, False]])
    plain = OccupancyGrid(grid.occupied, 0.1, unknown=grid.unknown)
    np.testing.assert_array_equal(plain.values(), [[0, 100, -1], [0, 0, 100]])
    odd = OccupancyGrid.from_values(np.array([-5, 120, 7], dtype=np.int16), 3, 1, 0.1, (0, 0, 0))
    np.testing.assert_array_equal(odd.values(), [[-1, -1, 7]])
    assert grid.width == 3 and grid.height == 2
    np.testing.assert_allclose(grid.cell_center(2, 1), (1.25, 2.15))
    with pytest.raises(CoreError, match='6 cells'):
        OccupancyGrid.from_values(values, 4, 2, 0.1, (0, 0, 0))
    with pytest.raises(CoreError, match='resolution'):
        OccupancyGrid(np.zeros((2, 2)), 0.0)
    with pytest.raises(CoreError, match='origin'):
        OccupancyGrid(np.zeros((2, 2)), 0.1, (0.0, math.nan, 0.0))
    assert not grid.occupied.flags.writeable


# --- footprints ------------------------------------------------------------------------------

def wall_grid():
    """Cells with x >= 1.0 m occupied (res 0.05, grid from the origin)."""
    mask = np.zeros((40, 40), dtype=bool)
    mask[:, 20:] = True
    return OccupancyGrid(mask, 0.05)


def test_grid_penetration_against_a_wall_and_a_corner():
    grid = wall_grid()
    xs = np.array([0.5, 0.75, 0.8, 0.85, 0.99])
    depth = grid_penetration(grid, np.stack([xs, np.full(5, 1.0)], 1), 0.2)
    np.testing.assert_allclose(depth, np.maximum(0.2 - (1.0 - xs), 0.0), atol=1e-12)
    # One occupied cell [1.0, 1.05] x [1.0, 1.05]; a disc south-west of its corner.
    mask = np.zeros((40, 40), dtype=bool)
    mask[20, 20] = True
    one = OccupancyGrid(mask, 0.05)
    d = math.hypot(0.1, 0.05)
    got = grid_penetration(one, [(0.9, 0.95), (1.025, 1.2)], [0.15, 0.1])
    np.testing.assert_allclose(got, [0.15 - d, 0.0], atol=1e-12)
    assert grid_penetration(None, [(0.0, 0.0)], 1.0)[0] == 0.0


def test_disc_penetration_closed_form():
    xy = [(0.0, 0.0), (0.3, 0.4), (5.0, 0.0)]
    got = disc_penetration(xy, [0.3, 0.4, 0.1])
    assert got[0, 1] == pytest.approx(0.2) and got[1, 0] == pytest.approx(0.2)
    assert got[0, 2] == 0.0 and np.all(np.diag(got) == 0.0)


def test_gate_refuses_a_step_into_a_wall_and_allows_moving_away():
    grid = wall_grid()
    r = 0.2
    prev = np.array([[0.78, 1.0], [0.70, 1.0], [0.85, 1.0], [0.85, 1.0], [0.85, 1.0]])
    nxt = np.array([[0.81, 1.0],   # free -> into the wall: refused
                    [0.79, 1.0],   # free -> free: taken
                    [0.83, 1.0],   # in the wall, backing out: taken
                    [0.85, 1.3],   # in the wall, sliding along at the same depth: taken
                    [0.86, 1.0]])  # in the wall, deeper: refused
    # One at a time (so the discs do not meet each other).
    got = [bool(gate_steps(grid, prev[k:k + 1], nxt[k:k + 1], r)[0]) for k in range(5)]
    assert got == [False, True, True, True, False]


def test_gate_between_robots():
    r = 0.25
    # Head-on: each step alone would be free of the other's previous disc, together they
    # overlap, so both are held.
    prev = np.array([[0.0, 0.0], [0.6, 0.0]])
    assert not np.any(gate_steps(None, prev, [[0.06, 0.0], [0.54, 0.0]], r))
    # One drives into a standing one: refused; the standing one is "taken" (did not move).
    got = gate_steps(None, prev, [[0.11, 0.0], [0.6, 0.0]], r)
    assert list(got) == [False, True]
    # Driving apart from an overlap: both taken.
    prev = np.array([[0.0, 0.0], [0.4, 0.0]])
    assert np.all(gate_steps(None, prev, [[-0.05, 0.0], [0.45, 0.0]], r))
    # Far apart: taken.
    assert np.all(gate_steps(None, [[0, 0], [5, 5]], [[0.1, 0], [5, 5.1]], r))
