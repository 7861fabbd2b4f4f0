"""
map_server map files: YAML + PGM / PNG read into a grid, classified as map_server does.

Truths: pixel values chosen here with their map_server cell values worked out by hand from
nav2_map_server's rule (occ = 1 - shade, thresholds, modes), the sample map's geometry
(tools/make_sample_map.py) against the analytic room of test/scenes.py.
"""

import math
import pathlib

import numpy as np
import pytest
from robodyn_ros.core.world import cast_rays
from robodyn_ros.maps import load_map, MapFileError
import scenes

PIL = pytest.importorskip('PIL.Image', reason='Pillow (python3-pil) is not installed')
REPO = pathlib.Path(__file__).resolve().parent.parent


def write_map(folder, pixels, mode_line='', image_mode='L', suffix='.pgm', **keys):
    """Write an image and its YAML; return the YAML path."""
    image = folder / f'm{suffix}'
    PIL.fromarray(np.asarray(pixels), image_mode).save(image)
    fields = {'image': image.name, 'resolution': 0.1, 'origin': '[1.0, -2.0, 0.0]',
              'negate': 0, 'occupied_thresh': 0.65, 'free_thresh': 0.25, **keys}
    text = ''.join(f'{k}: {v}\n' for k, v in fields.items()) + mode_line
    (folder / 'm.yaml').write_text(text)
    return folder / 'm.yaml'


# Grey pixels and their occ = 1 - p / 255: 0 -> 1.0, 60 -> 0.765, 100 -> 0.608,
# 150 -> 0.412, 200 -> 0.216, 254 -> 0.004.
GREYS = np.array([[0, 60, 100], [150, 200, 254]], dtype=np.uint8)


def test_trinary_classification_and_the_flip(tmp_path):
    grid, info = load_map(write_map(tmp_path, GREYS))
    # Image row 0 is the top of the map: grid row 1.
    np.testing.assert_array_equal(grid.values(), [[-1, 0, 0], [100, 100, -1]])
    np.testing.assert_array_equal(grid.occupied, [[False, False, False], [True, True, False]])
    assert grid.resolution == 0.1 and grid.origin == (1.0, -2.0, 0.0)
    assert info['mode'] == 'trinary' and info['image'] == str(tmp_path / 'm.pgm')


def test_negate_scale_and_raw(tmp_path):
    grid, _ = load_map(write_map(tmp_path, GREYS, negate=1))
    # occ = p / 255: 0, 0.235, 0.392, 0.588, 0.784, 0.996.
    np.testing.assert_array_equal(grid.values(), [[-1, 100, 100], [0, 0, -1]])
    grid, _ = load_map(write_map(tmp_path, GREYS, 'mode: scale\n'))
    # Between the thresholds: rint(100 (occ - 0.25) / 0.4): 0.608 -> 89, 0.412 -> 40.
    np.testing.assert_array_equal(grid.values(), [[40, 0, 0], [100, 100, 89]])
    assert grid.occupied.sum() == 2
    grid, _ = load_map(write_map(tmp_path, GREYS, 'mode: raw\n'))
    # Raw: the pixel value itself where 0..100, else unknown.
    np.testing.assert_array_equal(grid.values(), [[-1, -1, -1], [0, 60, 100]])
    assert grid.occupied.sum() == 1


def test_png_with_alpha(tmp_path):
    rgba = np.zeros((1, 3, 4), dtype=np.uint8)
    rgba[0, 0] = (255, 255, 255, 255)   # white, opaque: free
    rgba[0, 1] = (0, 0, 0, 255)         # black, opaque: occupied
    rgba[0, 2] = (255, 255, 255, 0)     # white, transparent
    path = write_map(tmp_path, rgba, image_mode='RGBA', suffix='.png')
    grid, _ = load_map(path)
    # Trinary averages opacity in as a fourth channel: (3 * 1 + 0) / 4 -> occ 0.25: unknown.
    np.testing.assert_array_equal(grid.values(), [[0, 100, -1]])
    grid, _ = load_map(write_map(tmp_path, rgba, 'mode: scale\n', image_mode='RGBA',
                                 suffix='.png'))
    # Scale: a pixel that is not opaque is unknown.
    np.testing.assert_array_equal(grid.values(), [[0, 100, -1]])
    rgb = np.array([[[255, 0, 0], [10, 20, 30]]], dtype=np.uint8)   # mean 85 -> 0.667; 20
    grid, _ = load_map(write_map(tmp_path, rgb, image_mode='RGB', suffix='.png'))
    np.testing.assert_array_equal(grid.values(), [[100, 100]])


def test_sixteen_bit_pgm(tmp_path):
    write_map(tmp_path, GREYS)
    # A binary PGM with maxval 65535, written by hand: big-endian 16-bit samples.
    (tmp_path / 'm.pgm').write_bytes(b'P5\n3 1\n65535\n' +
                                     np.array([0, 30000, 65535], dtype='>u2').tobytes())
    grid, _ = load_map(tmp_path / 'm.yaml')
    # occ = 1 - p / 65535: 1.0, 0.542 (unknown), 0.0.
    np.testing.assert_array_equal(grid.values(), [[100, -1, 0]])


def test_sample_map_is_the_room_with_a_box_and_a_pillar():
    grid, info = load_map(REPO / 'config' / 'sample_map.yaml')
    assert (grid.width, grid.height, grid.resolution) == (200, 160, 0.05)
    # Room walls from the middle, along the axes and diagonals that miss box and pillar.
    angles = np.array([0.5 * math.pi, math.pi, -0.5 * math.pi, 0.75 * math.pi])
    got = cast_rays(grid, (0.0, 0.0), angles, 20.0)
    expected = [scenes.room_distance(0.0, 0.0, a) for a in angles]
    np.testing.assert_allclose(got, expected, atol=1e-9)
    # The box's west face at x = 2.0 and the pillar (radius 0.4 at (-2, -1.5)).
    assert cast_rays(grid, (0.0, 1.25), [0.0], 20.0)[0] == pytest.approx(2.0, abs=1e-9)
    pillar = cast_rays(grid, (0.0, -1.5), [math.pi], 20.0)[0]
    assert abs(pillar - 1.6) <= 0.05
    # The unknown corner reads -1 and is free: a ray passes through it to the wall.
    assert grid.values()[10, 190] == -1 and not grid.occupied[10, 190]
    ray = cast_rays(grid, (4.5, -3.5), [0.0], 20.0)[0]
    assert ray == pytest.approx(0.3, abs=1e-9)


@pytest.mark.parametrize('text, match', [
    (None, 'does not exist'),
    ('image: [unclosed\n', 'not valid YAML at line'),
    ('- a\n- b\n', 'YAML mapping'),
    ('image: m.pgm\nresolution: 0.1\n', 'missing origin'),
    ('image: m.pgm\nresolution: -1\norigin: [0, 0, 0]\n', 'resolution must be > 0'),
    ('image: m.pgm\nresolution: fine\norigin: [0, 0, 0]\n', 'resolution must be a finite'),
    ('image: m.pgm\nresolution: 0.1\norigin: [0, 0]\n', r'origin must be \[x, y, yaw\]'),
    ('image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nfree_thresh: 0.7\n',
     'free_thresh < occupied_thresh'),
    ('image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nmode: fuzzy\n', 'mode must be one of'),
    ('image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 2\n', 'negate must be'),
    ('image: nothere.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n', 'does not exist'),
    ('image: m.yaml\nresolution: 0.1\norigin: [0, 0, 0]\n', 'not a readable image'),
])
def test_bad_map_files_say_what_in_one_line(tmp_path, text, match):
    PIL.fromarray(GREYS, 'L').save(tmp_path / 'm.pgm')
    path = tmp_path / 'm.yaml'
    if text is not None:
        path.write_text(text)
    with pytest.raises(MapFileError, match=match) as err:
        load_map(path)
    assert '\n' not in str(err.value) and ('m.yaml' in str(err.value) or
                                           'nothere' in str(err.value))
