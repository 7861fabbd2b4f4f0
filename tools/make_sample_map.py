"""
Write config/sample_map.pgm, the image of config/sample_map.yaml (run from the repository).

A 10 m x 8 m room (interior x in [-4.8, 4.8], y in [-3.8, 3.8] [m]) with 0.2 m walls, a box
x in [2.0, 3.0], y in [1.0, 1.5], a round pillar of radius 0.4 m at (-2.0, -1.5) and an
unknown corner x > 4.0, y < -3.0; 0.05 m cells, pixels 0 occupied, 254 free, 205 unknown
(what map_saver writes).
"""

import pathlib

import numpy as np
from PIL import Image

RES, HEIGHT, WIDTH = 0.05, 160, 200  # [m], cells
ORIGIN = (-5.0, -4.0)                # [m] map pose of the image's lower-left corner


def main():
    """Rasterise the room at the cell centres and save it, top row first."""
    xs = ORIGIN[0] + (np.arange(WIDTH) + 0.5) * RES
    ys = ORIGIN[1] + (np.arange(HEIGHT) + 0.5) * RES
    x, y = np.meshgrid(xs, ys)
    occupied = (x < -4.8) | (x > 4.8) | (y < -3.8) | (y > 3.8)
    occupied |= (x > 2.0) & (x < 3.0) & (y > 1.0) & (y < 1.5)
    occupied |= (x + 2.0) ** 2 + (y + 1.5) ** 2 <= 0.4 ** 2
    unknown = (x > 4.0) & (y < -3.0) & ~occupied
    pixels = np.where(occupied, 0, np.where(unknown, 205, 254)).astype(np.uint8)
    out = pathlib.Path(__file__).resolve().parent.parent / 'config' / 'sample_map.pgm'
    Image.fromarray(pixels[::-1], 'L').save(out)


if __name__ == '__main__':
    main()
