"""How each thing in ``recording.rrd`` looks: colours, line widths, draw heights, series names.

One palette for the whole layout (Okabe and Ito's colour-blind-safe set, plus greys), chosen
to stand out on the grid's light-grey free cells: nothing white, no two near-identical
hues in one plot. Lines that are drawn over each other (a command and the measured value)
differ in width too, so the one below still shows.
"""

from __future__ import annotations

Rgb = tuple[int, int, int]

ORANGE: Rgb = (230, 159, 0)
SKY: Rgb = (86, 180, 233)
GREEN: Rgb = (0, 158, 115)
YELLOW: Rgb = (240, 228, 66)
BLUE: Rgb = (0, 114, 178)
VERMILLION: Rgb = (213, 94, 0)
PURPLE: Rgb = (204, 121, 167)
BLACK: Rgb = (20, 20, 24)
DARK_GREY: Rgb = (80, 80, 90)

# Map elements.
COLOR: dict[str, Rgb] = {
    "wall": (110, 110, 125),
    "centerline": SKY,
    "car": (200, 30, 45),
    "trail": (200, 30, 45),
    "scan": VERMILLION,
    "tree": DARK_GREY,
    "path": GREEN,
    "segment": ORANGE,
    "attractor": PURPLE,
    "waypoint": BLUE,
    "waypoint_ambiguous": VERMILLION,
    "field": (120, 60, 200),
    "odom": BLUE,
    "obstacle": (160, 70, 30),
    "disturbance": (120, 40, 160),
    "collision": (220, 20, 20),
}

# Heights above z = 0 (the map view looks straight down): overlays stay above the grid.
Z_GRID = -0.02
Z_CENTERLINE = 0.002
Z_TRAIL = 0.006
Z_TREE = 0.01
Z_PATH = 0.02
Z_DS = 0.03
Z_POINTS = 0.04
Z_MARKER = 0.0  # on the ground: the car and the tree stay visible over it

# Radii (m) of points and lines on the map.
RADIUS = {
    "scan": 0.025,
    "odom": 0.015,
    "attractor": 0.07,
    "segment": 0.02,
    "field": 0.008,
    "tree": 0.006,
    "path": 0.035,
    "goal": 0.07,
    "waypoint": 0.08,
    "trail": 0.02,
    "centerline": 0.012,
    "marker": 0.14,
}

# Longest DS field arrow, as a fraction of the car's length: the field shows directions
# and relative speeds around the car, it must not dwarf it.
FIELD_ARROW_OF_CAR_LENGTH = 0.5

# Time series: entity -> (legend name, colour, line width in px).
SERIES: dict[str, tuple[str, Rgb, float]] = {
    "series/speed/actual": ("actual", BLUE, 3.0),
    "series/speed/odom": ("odometry", GREEN, 1.0),
    "series/speed/cmd": ("cmd", ORANGE, 1.5),
    "series/steering/actual": ("actual", BLUE, 3.0),
    "series/steering/cmd": ("cmd", ORANGE, 1.5),
    "series/lyapunov/V": ("V(xi)", PURPLE, 1.5),
    "series/planner/latency_ms": ("latency", VERMILLION, 1.5),
    "series/planner/tree_size": ("tree nodes", BLUE, 2.0),
    "series/planner/iterations": ("iterations", ORANGE, 1.5),
    "series/planner/cost": ("path cost", GREEN, 2.0),
    "series/planner/solved": ("solved (1 = yes)", BLACK, 1.5),
    "series/scalars/clearance_m": ("clearance", BLUE, 1.5),
}


__all__ = ["COLOR", "FIELD_ARROW_OF_CAR_LENGTH", "RADIUS", "SERIES"]
