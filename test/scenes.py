"""
Analytic scenes for the world tests, written independently of ``robodyn_ros.core.world``.

A rectangular room (walls on cell boundaries, so the rasterised room is the room itself) and
round obstacles, with the distance along a ray to each written in closed form.
"""

import math

import numpy as np

ROOM_RES = 0.05           # [m] cell edge
ROOM_ORIGIN = (-5.0, -4.0, 0.0)  # map pose of the corner of cell (0, 0)
ROOM_CELLS = (160, 200)   # (height, width)
ROOM_WALL = 4             # [cells] wall thickness
# Interior of the room in the map frame [m]: the cells inside the walls.
ROOM_X = (-5.0 + ROOM_WALL * ROOM_RES, -5.0 + (ROOM_CELLS[1] - ROOM_WALL) * ROOM_RES)
ROOM_Y = (-4.0 + ROOM_WALL * ROOM_RES, -4.0 + (ROOM_CELLS[0] - ROOM_WALL) * ROOM_RES)


def room_mask():
    """(height, width) bool of the room: walls ROOM_WALL cells thick around a free interior."""
    mask = np.zeros(ROOM_CELLS, dtype=bool)
    w = ROOM_WALL
    mask[:w, :] = mask[-w:, :] = True
    mask[:, :w] = mask[:, -w:] = True
    return mask


def write_room_map(folder):
    """Write the room as a map_server map (PGM + YAML) into ``folder``; return the YAML path."""
    from PIL import Image
    pixels = np.where(room_mask(), 0, 254).astype(np.uint8)[::-1]  # top row first
    Image.fromarray(pixels, 'L').save(folder / 'room.pgm')
    x0, y0, _ = ROOM_ORIGIN
    (folder / 'room.yaml').write_text(
        f'image: room.pgm\nresolution: {ROOM_RES}\norigin: [{x0}, {y0}, 0.0]\n'
        'negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n')
    return str(folder / 'room.yaml')


def room_distance(x, y, angle):
    """Distance [m] from (x, y) inside the room along ``angle`` to its inner wall face."""
    c, s = math.cos(angle), math.sin(angle)
    out = math.inf
    if c > 1e-12:
        out = min(out, (ROOM_X[1] - x) / c)
    if c < -1e-12:
        out = min(out, (ROOM_X[0] - x) / c)
    if s > 1e-12:
        out = min(out, (ROOM_Y[1] - y) / s)
    if s < -1e-12:
        out = min(out, (ROOM_Y[0] - y) / s)
    return out


def disc_distance(x, y, angle, cx, cy, r):
    """Distance [m] from (x, y) along ``angle`` to the circle (cx, cy, r), inf if missed."""
    c, s = math.cos(angle), math.sin(angle)
    along = (cx - x) * c + (cy - y) * s         # foot of the perpendicular from the centre
    if along < 0.0:
        return math.inf
    off2 = (cx - x) ** 2 + (cy - y) ** 2 - along * along
    if off2 > r * r:
        return math.inf
    return along - math.sqrt(r * r - off2)


def disc_mask(cells, res, origin_xy, cx, cy, r):
    """(height, width) bool: the cells whose centre lies inside the circle (cx, cy, r)."""
    h, w = cells
    xs = origin_xy[0] + (np.arange(w) + 0.5) * res
    ys = origin_xy[1] + (np.arange(h) + 0.5) * res
    return (xs[None, :] - cx) ** 2 + (ys[:, None] - cy) ** 2 <= r * r
