"""
Benchmark of the world geometry: laser scans and collision checks (prints tables; asserts nothing).

Run with ``./robodyn bench bench_world`` (about a minute). Tables:

1. Scan cost per robot per scan, 360 and 1080 beams, range_max 12 m and 30 m, in a
   4000 x 4000-cell map (0.05 m cells: 200 m x 200 m of 10 m rooms with doors, 400 pillars),
   ``core.world.scan`` against the same exact grid traversal written per beam in plain Python
   (Amanatides-Woo), with the floor: one numpy gather of exactly the cells the beams
   traverse (what any numpy grid caster must at least read). The two casters' ranges are
   compared (max |diff|).
2. Collision check cost per tick (``gate_steps``, footprint 0.2 m, grid and robot-robot) at
   N = 1, 10, 100 robots, with the floor: one numpy call on (N, 2) positions.
3. A fleet of 10 robots in the core (``FleetEngine``, collisions with the map) ticking at
   50 Hz with absolute deadlines, each scanning at 10 Hz (staggered: two robots per tick) with
   the other robots as discs in its scan: the share of ticks whose work was done by the next
   tick, and the work per tick (no DDS, no messages: the node's fleet is not built yet).
"""

import math
import os
import platform
import time

from bench_core import best_time, table
import numpy as np
from robodyn_ros.core import FleetEngine, RobotSpec
from robodyn_ros.core.world import gate_steps, grid_penetration, LaserSpec, OccupancyGrid, scan

RES = 0.05          # [m]
CELLS = 4000
ROOM = 200          # [cells] room pitch (10 m)
WALL = 4            # [cells] wall thickness
DOOR = 20           # [cells] door width (1 m)


def office_map(seed=0) -> OccupancyGrid:
    """Build a 4000 x 4000 grid of 10 m rooms with a door in each wall and a few round pillars."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((CELLS, CELLS), dtype=bool)
    for k in range(0, CELLS + 1, ROOM):
        occ[max(k - WALL // 2, 0):k + WALL // 2, :] = True
        occ[:, max(k - WALL // 2, 0):k + WALL // 2] = True
    for k in range(ROOM, CELLS, ROOM):              # a door in each inner wall of each room
        for m in range(0, CELLS, ROOM):
            d = m + ROOM // 2 - DOOR // 2
            occ[k - WALL // 2:k + WALL // 2, d:d + DOOR] = False
            occ[d:d + DOOR, k - WALL // 2:k + WALL // 2] = False
    yy, xx = np.mgrid[0:12, 0:12]
    disc = (xx - 5.5) ** 2 + (yy - 5.5) ** 2 <= 36
    for cx, cy in rng.integers(20, CELLS - 20, size=(400, 2)):   # one per room on average
        occ[cy - 6:cy + 6, cx - 6:cx + 6] |= disc
    return OccupancyGrid(occ, RES)


def free_poses(grid, n, rng, clearance=0.3):
    """Return n random poses whose footprint of radius ``clearance`` is free."""
    out = []
    while len(out) < n:
        xy = rng.uniform(1.0, CELLS * RES - 1.0, size=(4 * n, 2))
        ok = grid_penetration(grid, xy, clearance) == 0.0
        out += [(x, y, rng.uniform(-math.pi, math.pi)) for x, y in xy[ok]]
    return out[:n]


def python_ray(buf, width, height, ox, oy, angle, cap):
    """One beam, exact traversal in plain Python floats (grid units); inf if nothing hit."""
    dx, dy = math.cos(angle), math.sin(angle)
    i, j = math.floor(ox), math.floor(oy)
    if buf[j * width + i]:
        return 0.0
    step_i = 1 if dx > 0 else -1
    step_j = 1 if dy > 0 else -1
    t_x = ((i + 1 - ox) / dx if dx > 0 else (i - ox) / dx) if dx != 0 else math.inf
    t_y = ((j + 1 - oy) / dy if dy > 0 else (j - oy) / dy) if dy != 0 else math.inf
    dt_x = abs(1.0 / dx) if dx != 0 else math.inf
    dt_y = abs(1.0 / dy) if dy != 0 else math.inf
    while True:
        if t_x < t_y:
            t, i, t_x = t_x, i + step_i, t_x + dt_x
        else:
            t, j, t_y = t_y, j + step_j, t_y + dt_y
        if t > cap or not (0 <= i < width and 0 <= j < height):
            return math.inf
        if buf[j * width + i]:
            return t


def python_scan(grid, buf, pose, spec):
    """Scan with one Python loop iteration per beam (the per-beam reference)."""
    x, y, yaw = pose
    ox, oy = x / grid.resolution, y / grid.resolution
    cap = spec.range_max / grid.resolution
    return [python_ray(buf, grid.width, grid.height, ox, oy, yaw + a, cap) * grid.resolution
            for a in spec.beam_angles()]


def traversed_cells(grid, pose, spec):
    """Flat indices of every cell the beams enter up to their hit (for the gather floor)."""
    buf = grid.occupied.reshape(-1)
    cells = []
    for a in spec.beam_angles():
        ox, oy = pose[0] / grid.resolution, pose[1] / grid.resolution
        n = int(spec.range_max / grid.resolution * 2) + 2
        s = np.arange(n) * 0.5
        i = np.floor(ox + s * math.cos(pose[2] + a)).astype(np.intp)
        j = np.floor(oy + s * math.sin(pose[2] + a)).astype(np.intp)
        flat = np.clip(j, 0, grid.height - 1) * grid.width + np.clip(i, 0, grid.width - 1)
        flat = flat[np.r_[True, flat[1:] != flat[:-1]]]     # each cell once
        hit = np.flatnonzero(buf[flat])
        cells.append(flat[:hit[0] + 1] if hit.size else flat)
    return np.concatenate(cells)


def scan_table(grid):
    """Table 1."""
    rng = np.random.default_rng(1)
    poses = free_poses(grid, 8, rng)
    buf = bytes(grid.occupied.reshape(-1))
    flat = grid.occupied.reshape(-1)
    rows = []
    for range_max in (12.0, 30.0):
        for beams in (360, 1080):
            spec = LaserSpec(angle_min=-math.pi, angle_increment=2 * math.pi / beams,
                             angle_max=math.pi - 2 * math.pi / beams * 0.5,
                             range_min=0.1, range_max=range_max)
            t_core = sum(best_time(lambda p=p: scan(grid, p, spec)) for p in poses) / len(poses)
            python_poses = poses[:4]
            t_py = sum(best_time(lambda p=p: python_scan(grid, buf, p, spec), 2)
                       for p in python_poses) / len(python_poses)
            diff = 0.0
            for p in python_poses:
                a, b = scan(grid, p, spec), np.array(python_scan(grid, buf, p, spec))
                assert np.array_equal(np.isinf(a), np.isinf(b)), 'the casters disagree'
                both = np.isfinite(a)
                diff = max(diff, float(np.max(np.abs(a[both] - b[both]), initial=0.0)))
            floors = [traversed_cells(grid, p, spec) for p in poses]
            t_floor = sum(best_time(lambda c=c: flat[c]) for c in floors) / len(floors)
            cells = sum(c.size for c in floors) / len(floors)
            rows.append([beams, f'{range_max:g}', f'{cells:.0f}', f'{t_core * 1e3:.2f}',
                         f'{t_py * 1e3:.1f}', f'{t_py / t_core:.0f}x',
                         f'{t_floor * 1e3:.3f}', f'{diff:.1e}'])
    table(f'1. Scan cost per robot per scan [ms], {CELLS} x {CELLS} cells of {RES} m '
          '(mean over 8 poses; Python over 4)',
          ['beams', 'range_max [m]', 'cells/scan', 'core.scan', 'per-beam Python', 'ratio',
           'floor: 1 gather', 'max |diff| [m]'], rows)


def collision_table(grid):
    """Table 2."""
    rng = np.random.default_rng(2)
    rows = []
    for n in (1, 10, 100):
        poses = np.array(free_poses(grid, n, rng))[:, :2]
        step = poses + rng.normal(scale=0.01, size=poses.shape)
        t_gate = best_time(lambda: gate_steps(grid, poses, step, 0.2), 20)
        t_floor = best_time(lambda: np.hypot(poses[:, 0], step[:, 1]), 20)
        rows.append([n, f'{t_gate * 1e6:.1f}', f'{t_gate / n * 1e6:.2f}',
                     f'{t_floor * 1e6:.2f}'])
    table('2. Collision check per tick [us] (gate_steps: grid + robot pairs, r = 0.2 m)',
          ['N', 'per tick', 'per robot', 'floor: 1 numpy call'], rows)


def fleet_table(grid):
    """Table 3: a paced core loop of 10 robots, 50 Hz ticks, 10 Hz scans that see each other."""
    rng = np.random.default_rng(3)
    n, rate, scan_every, seconds, radius = 10, 50.0, 5, 4.0, 0.2
    poses = free_poses(grid, n, rng, clearance=0.5)
    fleet = FleetEngine({f'r{i}': RobotSpec(model='diff_drive', x0=p, footprint_radius=radius,
                                            cmd_vel_timeout=0.0)
                         for i, p in enumerate(poses)})
    for name in fleet:
        fleet[name].set_grid(grid)
    spec = LaserSpec(angle_increment=2 * math.pi / 360, range_max=12.0)
    dt_ns = round(1e9 / rate)
    t0 = time.perf_counter_ns()
    held = scans = 0
    work = []
    ticks = int(seconds * rate)
    for k in range(1, ticks + 1):
        deadline = t0 + k * dt_ns
        while time.perf_counter_ns() < deadline - dt_ns:  # wait for this tick's start
            time.sleep(0.0005)
        start = time.perf_counter_ns()
        if k % 25 == 1:  # a new random twist for every robot every 0.5 s
            for name in fleet:
                fleet[name].offer_twist(rng.uniform(-0.2, 0.3), rng.uniform(-1, 1), k * dt_ns)
        results = fleet.tick(k * dt_ns)
        states = [results[name].state for name in fleet]
        # Scans staggered: robot i scans on the ticks k with (k + i) % scan_every == 0, the
        # other robots as discs of their footprint in its scan.
        for i, name in enumerate(fleet):
            if (k + i) % scan_every == 0:
                others = [(x[0], x[1], radius) for j, x in enumerate(states) if j != i]
                scan(grid, states[i][:3], spec, discs=others)
                scans += 1
        end = time.perf_counter_ns()
        work.append(end - start)
        held += end <= deadline
    work_ms = np.array(work) * 1e-6
    collisions = sum(fleet[name].counts.collisions for name in fleet)
    table(f'3. Fleet of {n} robots in the core, ticks at {rate:g} Hz (FleetEngine, collisions '
          f'with the map), each robot scanning at {rate / scan_every:g} Hz (360 beams, 12 m, '
          f'the others as discs), paced for {seconds:g} s; no DDS',
          ['ticks', 'held (work done by the next tick)', 'work per tick p50 / p99 / max [ms]',
           'scans', 'collisions'],
          [[ticks, f'{held / ticks:.1%}', '/'.join(f'{np.percentile(work_ms, q):.2f}'
                                                   for q in (50, 99, 100)), scans, collisions]])


def main():
    """Print all tables."""
    print(f'robodyn_ros world benchmark: numpy {np.__version__}, Python '
          f'{platform.python_version()}, {os.cpu_count()} CPUs, {platform.machine()}')
    t0 = time.perf_counter()
    grid = office_map()
    t1 = time.perf_counter()
    grid.clearance                      # the distance map the caster skips free space with
    print(f'map: {grid.width} x {grid.height} cells, {grid.occupied.mean():.1%} occupied '
          f'(built in {t1 - t0:.1f} s, its clearance map in {time.perf_counter() - t1:.1f} s)')
    scan_table(grid)
    collision_table(grid)
    fleet_table(grid)
    print(f'\n(total {time.perf_counter() - t0:.0f} s)')


if __name__ == '__main__':
    main()
