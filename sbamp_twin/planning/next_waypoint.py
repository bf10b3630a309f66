"""The next goal on the track centerline (the paper's ``next_waypoint_node``).

The car is located on the centerline by projection: near its previous arc length while it
moves smoothly (so a loop that passes close to itself never makes it jump), and globally when
it has been displaced far (a teleport, a push). The goal is the point ``lookahead_m`` further
along the line (wrapping on closed loops); if that point lies in inflated obstacles, the
selector walks on along the line, also trying lateral offsets within the track widths, and
takes the first free point. ``ambiguous`` flags a choice the car should not trust blindly:
another stretch of track almost as close, or a heading far from the direction of travel (the
paper's "waypoint misidentification" after a large rotation).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sbamp_twin.centerline import Centerline
from sbamp_twin.errors import UserInputError
from sbamp_twin.messages import FloatArray, FreeSpace, Odometry, Waypoint, wrap_angle
from sbamp_twin.planning.config import WaypointConfig


class NextWaypointSelector:
    """Chooses the goal for the planner from the centerline and the car's odometry."""

    def __init__(self, centerline: Centerline, config: WaypointConfig = WaypointConfig()) -> None:
        if not config.lookahead_m >= 0 or not config.skip_step_m > 0:
            raise UserInputError(f"WaypointConfig needs lookahead_m >= 0 and skip_step_m > 0, "
                                 f"got {config}")
        self.centerline = centerline
        self.config = config
        cl = centerline
        self._a = cl.points if cl.closed else cl.points[:-1]
        self._seg = (np.roll(cl.points, -1, axis=0) if cl.closed else cl.points[1:]) - self._a
        self._len = np.linalg.norm(self._seg, axis=1)
        self._s0 = np.concatenate(([0.0], np.cumsum(self._len)))[: len(self._len)]
        self._heading = np.arctan2(self._seg[:, 1], self._seg[:, 0])
        self._last_s: float | None = None
        self._last_xy: FloatArray | None = None

    def reset(self) -> None:
        """Forget the tracked position (the next call re-localises globally)."""
        self._last_s = None
        self._last_xy = None

    # -- geometry -------------------------------------------------------------------------
    def _project_all(self, p: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Distance from p to every segment and the arc length of each foot point."""
        len2 = np.maximum(self._len**2, 1e-12)
        t = np.clip(np.einsum("ij,ij->i", p - self._a, self._seg) / len2, 0.0, 1.0)
        foot = self._a + t[:, None] * self._seg
        return np.linalg.norm(p - foot, axis=1), self._s0 + t * self._len

    def _arc_diff(self, s_from: FloatArray | float, s_to: FloatArray | float) -> FloatArray:
        d = np.asarray(s_to) - np.asarray(s_from)
        if self.centerline.closed:
            total = self.centerline.length
            d = (d + 0.5 * total) % total - 0.5 * total
        return np.asarray(d, dtype=np.float64)

    def _wrap_s(self, s: FloatArray) -> FloatArray:
        total = self.centerline.length
        return s % total if self.centerline.closed else np.clip(s, 0.0, total)

    def _frame_at(self, s: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.intp]]:
        """Points, unit left normals and segment indices at arc lengths ``s`` (wrapped)."""
        s = self._wrap_s(np.asarray(s, dtype=np.float64))
        i = np.clip(np.searchsorted(self._s0, s, side="right") - 1, 0, len(self._len) - 1)
        t = np.where(self._len[i] > 0, (s - self._s0[i]) / np.maximum(self._len[i], 1e-12), 0.0)
        pts = self._a[i] + t[:, None] * self._seg[i]
        h = self._heading[i]
        normals = np.column_stack((-np.sin(h), np.cos(h)))
        return pts, normals, i

    def _index_at(self, s: float) -> int:
        """The centerline point index nearest to arc length ``s``."""
        _, _, i = self._frame_at(np.array([s]))
        k = int(i[0])
        s_w = float(self._wrap_s(np.array(s)))
        frac = (s_w - self._s0[k]) / max(self._len[k], 1e-12)
        return self.centerline.wrap_index(k + 1 if frac > 0.5 else k)

    # -- selection ------------------------------------------------------------------------
    def _localize(self, xy: FloatArray, theta: float) -> tuple[float, bool]:
        cfg = self.config
        dist, s_foot = self._project_all(xy)
        last_s = self._last_s
        if (last_s is not None and self._last_xy is not None
                and float(np.linalg.norm(xy - self._last_xy)) <= cfg.relocalize_distance_m):
            window = np.abs(self._arc_diff(last_s, s_foot)) <= cfg.track_window_m
            i = int(np.argmin(np.where(window, dist, np.inf))) if window.any() else None
        else:
            i = None
        ambiguous = False
        if i is None:  # global re-localisation
            i = int(np.argmin(dist))
            close = dist <= dist[i] + cfg.ambiguity_margin_m
            apart = np.abs(self._arc_diff(s_foot[i], s_foot)) > cfg.ambiguity_separation_m
            ambiguous = bool(np.any(close & apart))
        if abs(wrap_angle(theta - float(self._heading[i]))) > cfg.heading_ambiguity_rad:
            ambiguous = True
        return float(s_foot[i]), ambiguous

    def _candidates(self, s_goal: float) -> tuple[FloatArray, FloatArray]:
        """Goal candidates in order of preference: along the line, then lateral offsets."""
        cfg = self.config
        steps = np.arange(0.0, cfg.max_skip_m + 1e-9, cfg.skip_step_m)
        s = s_goal + steps
        if not self.centerline.closed:
            s = np.unique(np.clip(s, 0.0, self.centerline.length))
        pts, normals, i = self._frame_at(s)
        w_l = np.minimum(self.centerline.w_left[i], self.centerline.w_left[(i + 1) % len(
            self.centerline)]) - cfg.car_half_width
        w_r = np.minimum(self.centerline.w_right[i], self.centerline.w_right[(i + 1) % len(
            self.centerline)]) - cfg.car_half_width
        k_max = int(max(np.max(w_l, initial=0.0), np.max(w_r, initial=0.0)) / cfg.lateral_step_m)
        offs = [0.0]
        for k in range(1, k_max + 1):
            offs += [k * cfg.lateral_step_m, -k * cfg.lateral_step_m]
        off = np.asarray(offs)
        # (len(s), len(off)) grid of candidates, row-major: arc length first, then offset.
        valid = ((off[None, :] <= w_l[:, None] + 1e-9) & (-off[None, :] <= w_r[:, None] + 1e-9))
        valid[:, 0] = True
        cand = pts[:, None, :] + off[None, :, None] * normals[:, None, :]
        s_grid = np.broadcast_to(s[:, None], valid.shape)
        return cand[valid], s_grid[valid]

    def select(self, odom: Odometry, free: FreeSpace | None = None,
               horizon_m: float = 0.0) -> Waypoint:
        """The goal for this cycle, ``max(lookahead_m, horizon_m)`` ahead along the line (the
        caller's ``horizon_m`` grows with speed: the stopping distance plus a margin). A
        non-finite pose keeps the last goal, flagged ambiguous."""
        cfg = self.config
        lookahead = max(cfg.lookahead_m, horizon_m)
        pose = odom.pose
        if not pose.is_finite():
            s = self._last_s if self._last_s is not None else 0.0
            p = self._frame_at(np.array([s + lookahead]))[0][0]
            return Waypoint(odom.stamp, float(p[0]), float(p[1]),
                            self._index_at(s + lookahead), ambiguous=True)
        xy = pose.xy
        s_car, ambiguous = self._localize(xy, pose.theta)
        self._last_s, self._last_xy = s_car, xy
        s_goal = s_car + lookahead
        if not self.centerline.closed:
            s_goal = min(s_goal, self.centerline.length)
        if free is None:
            p = self._frame_at(np.array([s_goal]))[0][0]
            s_pick = s_goal
        else:
            p, s_pick = self._frame_at(np.array([s_goal]))[0][0], s_goal
            if not free.points_free(p[None])[0]:
                # The nominal goal (the first candidate) is blocked: walk on and sideways.
                cand, s_cand = self._candidates(s_goal)
                ok = np.flatnonzero(free.points_free(cand))
                # Nothing free within reach: keep the nominal goal; the planner will say so.
                k = int(ok[0]) if ok.size else 0
                p, s_pick = cand[k], float(s_cand[k])
        return Waypoint(odom.stamp, float(p[0]), float(p[1]), self._index_at(s_pick),
                        ambiguous=ambiguous)
