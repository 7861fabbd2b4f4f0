"""
robodyn_ros.maps: map_server map files (YAML + PGM / PNG image) read into a core grid.

Outside ``core`` because it reads files with PyYAML and Pillow; node (the ``map`` parameter)
and the bag tools call it, and get a ``robodyn_ros.core.world.OccupancyGrid``.
"""

from robodyn_ros.maps.errors import MapFileError
from robodyn_ros.maps.loader import load_map, MODES

__all__ = ['MapFileError', 'load_map', 'MODES']
