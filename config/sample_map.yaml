# A map_server map (image made by tools/make_sample_map.py): a 10 m x 8 m room with 0.2 m
# walls, a 1 m x 0.5 m box at x 2..3, y 1..1.5 and a pillar of radius 0.4 m at (-2, -1.5).
#   ./robodyn sim --ros-args -p map:=config/sample_map.yaml -p footprint_radius:=0.2
image: sample_map.pgm
mode: trinary
resolution: 0.05
origin: [-5.0, -4.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
