"""Typed configs of the planning modules: occupancy grid, next waypoint, anytime RRT*.

They live apart from the algorithms so a scenario can be loaded and validated without
compiling anything (the algorithms import numba). ``car_half_width`` is the car's
(``CarParams.half_width``): a scenario derives it from ``car:``, never states it twice.
"""

from __future__ import annotations

import math

from pydantic import Field, model_validator

from sbamp_twin.config_model import ConfigModel
from sbamp_twin.params import F1TENTH


class GridConfig(ConfigModel):
    """Parameters of the occupancy grid and of its inflated view."""

    resolution: float = Field(0.05, ge=0.005, le=1.0)
    """m per cell."""
    car_half_width: float = Field(F1TENTH.half_width, gt=0.0, le=5.0)
    """m, the car's half width (derived from ``car.width`` in a scenario)."""
    inflation_margin: float = Field(0.15, ge=0.0, le=2.0)
    """m of extra safety added to the half width. 0.15 m keeps planned paths far enough
    from obstacles that the controller's clearance-based slow-down (ackermann) does not
    stall the car."""
    rolling_window_m: float = Field(20.0, ge=1.0, le=1000.0)
    """m, side of the square window when no extent is known (on the car) or the track is
    too large for one grid (``max_track_cells``)."""
    max_track_cells: int = Field(1_000_000, ge=0, le=10**9)
    """The grid covers the whole track only up to this many cells (2,500 m^2 at 5 cm, more
    than every built-in track); on a larger map (a real race track) it is a rolling window
    of ``rolling_window_m`` around the car, the paper's local occupancy grid: every
    collision snapshot, RRT*'s sampling area and each scan's bookkeeping then scale with
    the window, not with the map."""
    l_hit: float = Field(1.5, gt=0.0, le=100.0)
    """Log-odds added to a beam's end cell (one hit marks it occupied)."""
    l_miss: float = Field(-0.45, ge=-100.0, le=0.0)
    """Log-odds added to each cell a beam passes through."""
    l_min: float = Field(-1.0, ge=-100.0, le=0.0)
    """Clamp: a free cell becomes occupied again after one hit."""
    l_max: float = Field(2.0, ge=0.0, le=100.0)
    """Clamp: an occupied cell clears after 4 scans of misses."""
    l_occupied: float = Field(0.4, ge=-100.0, le=100.0)
    """Log-odds above which a cell counts as occupied."""
    prior_occupied_logodds: float = Field(2.0, ge=-100.0, le=100.0)
    """Log-odds of a prior map's occupied cells."""
    prior_free_logodds: float = Field(-0.45, ge=-100.0, le=100.0)
    """Log-odds of a prior map's free cells."""
    max_carve_range_m: float = Field(10.0, gt=0.0, le=1000.0)
    """m, beams clear free space this far at most (returns farther away still mark their
    end cell occupied)."""
    carve_no_return: bool = True
    """Let +inf beams (no return within range_max) clear cells."""
    unknown_is_free: bool = True
    """The planner is optimistic about cells never seen."""
    occupied_percent: int = Field(65, ge=1, le=100)
    """An OccupancyGrid cell >= this is occupied (map_server's 0.65)."""

    @model_validator(mode="after")
    def _log_odds_order(self) -> GridConfig:
        if not self.l_min < self.l_occupied < self.l_max:
            raise ValueError("grid: need l_min < l_occupied < l_max")
        return self

    @property
    def inflation_radius(self) -> float:
        """Radius (m) by which occupied cells are grown for point collision checks."""
        return self.car_half_width + self.inflation_margin


class WaypointConfig(ConfigModel):
    """Parameters of the next-waypoint selector."""

    lookahead_m: float = Field(2.0, ge=0.0, le=100.0)
    """m of arc length from the car's projection to the goal."""
    relocalize_distance_m: float = Field(1.0, gt=0.0, le=100.0)
    """m; a move larger than this between calls triggers a global search."""
    track_window_m: float = Field(3.0, gt=0.0, le=1000.0)
    """m; while tracking, search only this far (arc) around the last arc length."""
    ambiguity_margin_m: float = Field(0.5, ge=0.0, le=100.0)
    """m; another stretch within this of the nearest makes the choice ambiguous."""
    ambiguity_separation_m: float = Field(3.0, ge=0.0, le=1000.0)
    """m of arc for a stretch to count as "another"."""
    heading_ambiguity_rad: float = Field(math.pi / 3, ge=0.0, le=math.pi)
    """rad; a heading off the line by more is ambiguous."""
    skip_step_m: float = Field(0.1, gt=0.0, le=10.0)
    """m, arc step when walking past blocked goal points."""
    max_skip_m: float = Field(4.0, ge=0.0, le=1000.0)
    """m; give up skipping after this much arc length."""
    lateral_step_m: float = Field(0.2, gt=0.0, le=10.0)
    """m; lateral offsets tried at each arc length, in steps of this."""
    car_half_width: float = Field(F1TENTH.half_width, gt=0.0, le=5.0)
    """m; lateral offsets keep this far inside the track widths (``car.width`` / 2)."""


class RRTStarConfig(ConfigModel):
    """Parameters of the anytime RRT*."""

    step_size: float = Field(0.5, gt=0.0, le=100.0)
    """m, longest edge grown towards a sample."""
    goal_bias: float = Field(0.1, ge=0.0, lt=1.0)
    """Probability of sampling the goal itself."""
    gamma: float | None = Field(None, gt=0.0, le=1e6)
    """Rewiring constant; None: 1.1 x the RRT* bound for the area being sampled (the free
    area, or the informed ellipse once a path is known)."""
    eta: float = Field(1.5, gt=0.0, le=100.0)
    """m, largest rewiring radius."""
    max_iterations: int | None = Field(300, ge=1, le=10_000_000)
    """Samples per plan() call; None: time budget only."""
    time_budget_s: float | None = Field(None, gt=0.0, le=3600.0)
    """s of wall clock per call; None: iterations only."""
    goal_tolerance: float = Field(0.15, ge=0.0, le=100.0)
    """m; a node this close to the goal (and seeing it) reaches it."""
    reuse_tree: bool = True
    """Keep, re-root and prune the tree between calls."""
    shortcut: bool = True
    """Greedy shortcutting of the best path, applied as tree rewires."""
    informed: bool = True
    """After a solution, sample the ellipse that can still improve it."""
    max_nodes: int = Field(4000, ge=2, le=10_000_000)
    """Tree capacity; when full, nodes that cannot improve are pruned."""
    prune_margin_m: float = Field(1.0, ge=0.0, allow_inf_nan=True)
    """m; each cycle, drop nodes whose cost-to-come plus distance to the goal exceeds the
    best path's cost by more (.inf: prune only when the tree is full)."""
    escape_radius: float = Field(0.5, ge=0.0, le=100.0)
    """m, search radius for a free cell when the start is blocked."""
    chunk_iterations: int = Field(64, ge=1, le=1_000_000)
    """Iterations between time-budget checks (and RNG draws)."""
    report_tree_edges: bool = True
    """Fill PlanResult.tree_edges (visualisation only)."""

    @model_validator(mode="after")
    def _some_budget(self) -> RRTStarConfig:
        if self.max_iterations is None and self.time_budget_s is None:
            raise ValueError("planner needs max_iterations or time_budget_s (or both)")
        return self


class SpeedProfileConfig(ConfigModel):
    """How much of the car's g-g limits the plans' speed profile uses, and how far ahead
    the plans reach (``planning/speed_profile.py``). Both arms read the same profile, so
    they differ only in how they follow the path."""

    lateral_fraction: float = Field(0.8, gt=0.0, le=1.0)
    """Share of the car's peak lateral acceleration (the rest is tracking slack)."""
    accel_fraction: float = Field(1.0, gt=0.0, le=1.0)
    """Share of the car's drive acceleration."""
    brake_fraction: float = Field(0.6, gt=0.0, le=1.0)
    """Share of the car's braking: the profile never plans the hardest stop; AEB keeps the
    rest."""
    reaction_s: float = Field(0.35, ge=0.0, le=10.0)
    """s driven before a newer plan takes over: a planner period (0.25 s) and its latency."""
    horizon_margin_m: float = Field(1.0, ge=0.0, le=100.0)
    """m beyond the stopping and reaction distances."""
    spacing_m: float = Field(0.1, gt=0.0, le=5.0)
    """m between profile points along a path."""
