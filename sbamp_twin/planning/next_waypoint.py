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

import bisect

import numpy as np
from numpy.typing import NDArray

from sbamp_twin.centerline import Centerline
from sbamp_twin.errors import UserInputError
from sbamp_twin.messages import FloatArray, FreeSpace, Odometry, Waypoint, wrap_angle
from sbamp_twin.planning.config import WaypointConfig
from sbamp_twin.planning.polyline_kernels import locate_on


class NextWaypointSelector:
    """Chooses the goal for the planner from the centerline and the car's odometry."""

    def __init__(self, centerline: Centerline, config: WaypointConfig = WaypointConfig()) -> None:
        if not config.lookahead_m >= 0 or not config.skip_step_m > 0:
            raise UserInputError(f"WaypointConfig needs lookahead_m >= 0 and skip_step_m > 0, "
                                 f"got {config}")
        self.centerline = centerline
        self.config = config
        cl = centerline
        self._a = np.ascontiguousarray(cl.points if cl.closed else cl.points[:-1])
        self._seg = (np.roll(cl.points, -1, axis=0) if cl.closed else cl.points[1:]) - self._a
        self._len = np.linalg.norm(self._seg, axis=1)
        self._s0 = np.concatenate(([0.0], np.cumsum(self._len)))[: len(self._len)]
        self._heading = np.arctan2(self._seg[:, 1], self._seg[:, 0])
        self._len2 = np.maximum(self._len**2, 1e-12)
        self._s0_list = self._s0.tolist()  # for bisect: one goal per cycle, no array call
        self._last_s: float | None = None
        self._last_xy: FloatArray | None = None

    def reset(self) -> None:
        """Forget the tracked position (the next call re-localises globally)."""
        self._last_s = None
        self._last_xy = None

    # -- geometry -------------------------------------------------------------------------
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

    def _point_at(self, s: float) -> tuple[FloatArray, int]:
        """``_frame_at`` of one arc length without the normals, in scalars: (point, segment)."""
        total = self.centerline.length
        s_w = s % total if self.centerline.closed else min(max(s, 0.0), total)
        i = min(max(bisect.bisect_right(self._s0_list, s_w) - 1, 0), len(self._len) - 1)
        seg_len = float(self._len[i])
        t = (s_w - self._s0_list[i]) / max(seg_len, 1e-12) if seg_len > 0 else 0.0
        a, seg = self._a[i], self._seg[i]
        return np.array([a[0] + t * seg[0], a[1] + t * seg[1]]), i

    def _index_at(self, s: float) -> int:
        """The centerline point index nearest to arc length ``s``."""
        _, k = self._point_at(s)
        total = self.centerline.length
        s_w = s % total if self.centerline.closed else min(max(s, 0.0), total)
        frac = (s_w - self._s0_list[k]) / max(float(self._len[k]), 1e-12)
        return self.centerline.wrap_index(k + 1 if frac > 0.5 else k)

    # -- selection ------------------------------------------------------------------------
    def _localize(self, xy: FloatArray, theta: float) -> tuple[float, bool]:
        cfg = self.config
        last_s = self._last_s
        tracking = (last_s is not None and self._last_xy is not None
                    and float(np.linalg.norm(xy - self._last_xy)) <= cfg.relocalize_distance_m)
        i, s, ambiguous = locate_on(
            float(xy[0]), float(xy[1]), self._a, self._seg, self._len2, self._len, self._s0,
            self.centerline.length, self.centerline.closed, tracking,
            last_s if last_s is not None else 0.0, cfg.track_window_m, cfg.ambiguity_margin_m,
            cfg.ambiguity_separation_m)
        if abs(wrap_angle(theta - float(self._heading[i]))) > cfg.heading_ambiguity_rad:
            ambiguous = True
        return s, ambiguous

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
        p, s_pick = self._point_at(s_goal)[0], s_goal
        if free is not None:
            if not free.points_free(p[None])[0]:
                # The nominal goal (the first candidate) is blocked: walk on and sideways.
                cand, s_cand = self._candidates(s_goal)
                ok = np.flatnonzero(free.points_free(cand))
                # Nothing free within reach: keep the nominal goal; the planner will say so.
                k = int(ok[0]) if ok.size else 0
                p, s_pick = cand[k], float(s_cand[k])
        return Waypoint(odom.stamp, float(p[0]), float(p[1]), self._index_at(s_pick),
                        ambiguous=ambiguous)
