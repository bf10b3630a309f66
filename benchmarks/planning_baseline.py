"""The planning cycle's and the mapping path's Python as they were before their upkeep moved
into compiled kernels (3c925c4), kept as the baseline ``bench_planning`` times.

Each class overrides only the methods that changed and uses the package's kernels for the
rest (the traversal, the rewiring); the growth kernel is the former one (``legacy_grow``). A
replay through these and through the package must give identical results; the benchmark
checks that it does. Only the benchmark imports this module.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from scipy.ndimage import convolve

from sbamp_twin.messages import (
    FloatArray,
    FreeSpace,
    Odometry,
    Path,
    PlanResult,
    PlanStatus,
    Pose2D,
    Waypoint,
    wrap_angle,
)
from sbamp_twin.planning.collision_map import CollisionMap
from sbamp_twin.planning.neighbor_grid import grid_build, grid_insert, grid_nearest, grid_within
from sbamp_twin.planning.next_waypoint import NextWaypointSelector
from sbamp_twin.planning.occupancy_grid import OccupancyGridMapper
from sbamp_twin.planning.raycast import segment_clear
from sbamp_twin.planning.rrt_star import RRTStar, _radius
from sbamp_twin.planning.tree_kernels import (
    _link,
    _reachable,
    _rebuild,
    _reparent,
    _rewire_to_root,
    _shift_subtree,
    _unlink,
)


@nb.njit(cache=True, nogil=True)
def legacy_grow(xy, parent, cost, child, sib, is_goal, n, root, U, blocked, ox, oy, res, free_cells,
          goal, goal_tol, step, gamma, free_area, eta, goal_bias, informed, best, best_cost, stack,
          near, near_d, grid_next):
    """``rrt_star._grow`` before the goal-node list: a rewire rescans the whole tree."""
    cap = xy.shape[0]
    h, w = blocked.shape
    nf = free_cells.shape[0]
    gx, gy = goal[0], goal[1]
    it = 0
    cell = _radius(xy, n, root, gx, gy, gamma, free_area, eta, informed, best, best_cost,
                   goal_tol)
    head, meta = grid_build(xy, n, ox, oy, ox + w * res, oy + h * res, cell,
                            np.empty(0, dtype=np.int64), grid_next)
    for it in range(U.shape[0]):
        if n >= cap:
            return n, it, best, best_cost
        u0, u1, u2, u3 = U[it, 0], U[it, 1], U[it, 2], U[it, 3]
        if u0 < goal_bias:
            sx, sy = gx, gy
        elif informed and best >= 0:
            rx, ry = xy[root, 0], xy[root, 1]
            c_min = math.hypot(gx - rx, gy - ry)
            a = 0.5 * (best_cost + goal_tol)
            b = math.sqrt(max(a * a - 0.25 * c_min * c_min, 0.0))
            rho = math.sqrt(u1)
            phi = 2.0 * math.pi * u2
            ex, ey = a * rho * math.cos(phi), b * rho * math.sin(phi)
            ct = (gx - rx) / c_min if c_min > 0 else 1.0
            st = (gy - ry) / c_min if c_min > 0 else 0.0
            sx = 0.5 * (rx + gx) + ct * ex - st * ey
            sy = 0.5 * (ry + gy) + st * ex + ct * ey
        else:
            if nf == 0:
                continue
            idx = free_cells[min(int(u1 * nf), nf - 1)]
            sx = ox + (idx % w + u2) * res
            sy = oy + (idx // w + u3) * res
        i_near, d_best = grid_nearest(meta, head, grid_next, xy, n, sx, sy)
        d_best = math.sqrt(d_best)
        if d_best < 1e-9:
            continue
        t = min(1.0, step / d_best)
        px = xy[i_near, 0] + t * (sx - xy[i_near, 0])
        py = xy[i_near, 1] + t * (sy - xy[i_near, 1])
        c, r = math.floor((px - ox) / res), math.floor((py - oy) / res)
        if c < 0 or r < 0 or c >= w or r >= h or blocked[r, c] != 0:
            continue
        radius = _radius(xy, n, root, gx, gy, gamma, free_area, eta, informed, best, best_cost,
                         goal_tol)
        m = grid_within(meta, head, grid_next, xy, n, px, py, radius, i_near, near)
        for k in range(m):
            i = near[k]
            near_d[k] = math.sqrt((xy[i, 0] - px) ** 2 + (xy[i, 1] - py) ** 2)
        # Choose the best parent: try candidates in order of cost through them.
        through = np.empty(m)
        for k in range(m):
            through[k] = cost[near[k]] + near_d[k]
        order = np.argsort(through)
        p_best = -1
        for k in order:
            j = near[k]
            if segment_clear(blocked, ox, oy, res, xy[j, 0], xy[j, 1], px, py):
                p_best = k
                break
        if p_best < 0:
            continue
        new = n
        n += 1
        xy[new, 0] = px
        xy[new, 1] = py
        child[new] = -1
        sib[new] = -1
        _link(child, sib, parent, new, near[p_best])
        cost[new] = through[p_best]
        is_goal[new] = False
        grid_insert(meta, head, grid_next, xy, new)
        # Rewire: route neighbours through the new node where that is shorter.
        rewired = False
        for k in range(m):
            j = near[k]
            if k == p_best or j == root:
                continue
            c_via = cost[new] + near_d[k]
            if c_via < cost[j] - 1e-12 and segment_clear(
                blocked, ox, oy, res, px, py, xy[j, 0], xy[j, 1]
            ):
                _unlink(child, sib, parent, j)
                _link(child, sib, parent, j, new)
                _shift_subtree(child, sib, cost, j, c_via - cost[j], stack)
                rewired = True
        d_goal = math.hypot(px - gx, py - gy)
        if d_goal <= goal_tol and segment_clear(blocked, ox, oy, res, px, py, gx, gy):
            is_goal[new] = True
            if cost[new] + d_goal < best_cost:
                best_cost = cost[new] + d_goal
                best = new
        if rewired:
            # Rewiring may have lowered any goal node's cost (costs never rise while growing).
            for i in range(n):
                if is_goal[i]:
                    cg = cost[i] + math.hypot(xy[i, 0] - gx, xy[i, 1] - gy)
                    if cg < best_cost:
                        best_cost = cg
                        best = i
    return n, U.shape[0], best, best_cost


class LegacyRRTStar(RRTStar):
    """Tree upkeep as numpy passes between the compiled growth calls."""

    def _keep_only(self, keep: np.ndarray) -> None:
        reach = np.zeros(self.config.max_nodes, dtype=np.bool_)
        full_keep = np.zeros(self.config.max_nodes, dtype=np.bool_)
        full_keep[: self._n] = keep
        _reachable(self._child, self._sib, self._root, full_keep, reach, self._stack)
        idx = np.flatnonzero(reach[: self._n])
        if idx.size == self._n:
            return
        remap = np.full(self._n + 1, -1, dtype=np.int64)
        remap[idx] = np.arange(idx.size)
        m = idx.size
        self._xy[:m] = self._xy[idx]
        self._parent[:m] = remap[self._parent[idx]]
        self._is_goal[:m] = self._is_goal[idx]
        self._root = int(remap[self._root])
        self._best = int(remap[self._best]) if self._best >= 0 else -1
        self._n = m
        _rebuild(self._parent, m, self._root, self._child, self._sib, self._cost, self._xy,
                 self._stack)

    def _reroot(self, root_xy: FloatArray, free: CollisionMap) -> bool:
        n = self._n
        if np.linalg.norm(self._xy[self._root] - root_xy) < 1e-9:
            return True
        if n >= self.config.max_nodes:
            return False
        i = int(np.argmin(np.linalg.norm(self._xy[:n] - root_xy, axis=1)))
        if not free.segment_free(root_xy, self._xy[i]):
            return False
        self._xy[n] = root_xy
        prev, cur = n, i
        while cur >= 0:
            nxt = int(self._parent[cur])
            self._parent[cur] = prev
            prev, cur = cur, nxt
        self._parent[n] = -1
        self._root, self._n = n, n + 1
        _rebuild(self._parent, self._n, n, self._child, self._sib, self._cost, self._xy,
                 self._stack)
        _rewire_to_root(self._xy, self._parent, self._cost, self._child, self._sib, self._n,
                        self._root, self.config.eta, free.blocked, free.origin.x, free.origin.y,
                        free.resolution, self._stack, self._near_d)
        return True

    def _refresh_goal(self, goal: FloatArray, free: CollisionMap) -> None:
        n = self._n
        d = np.linalg.norm(self._xy[:n] - goal, axis=1)
        near = d <= self.config.goal_tolerance
        if near.any():
            idx = np.flatnonzero(near)
            near[idx] = free.segments_free(self._xy[idx], np.repeat(goal[None], idx.size, 0))
        self._is_goal[:n] = near
        total = np.where(near, self._cost[:n] + d, np.inf)
        self._best = int(np.argmin(total)) if near.any() else -1
        self._best_cost = float(total[self._best]) if near.any() else math.inf
        self._goal = goal.copy()

    def _prepare(self, root_xy: FloatArray, goal: FloatArray, free: CollisionMap) -> None:
        if not self.config.reuse_tree or self._n == 0:
            self._init_tree(root_xy)
        else:
            if free is not self._map:
                n = self._n
                kids = np.flatnonzero(self._parent[:n] >= 0)
                keep = np.ones(n, dtype=np.bool_)
                keep[kids] = free.segments_free(self._xy[self._parent[kids]], self._xy[kids])
                keep &= free.points_free(self._xy[:n])
                self._keep_only(keep)
            if self._n == 0 or not self._reroot(root_xy, free):
                self._init_tree(root_xy)
        self._map = free
        self._refresh_goal(goal, free)
        self._prune_to_margin(free)

    def _prune_to_margin(self, free: CollisionMap) -> None:
        if self._best < 0 or not math.isfinite(self.config.prune_margin_m):
            return
        n = self._n
        f = self._cost[:n] + np.linalg.norm(self._xy[:n] - self._goal, axis=1)
        keep = f <= self._best_cost + self.config.prune_margin_m
        if not keep.all():
            self._keep_only(keep)
            self._refresh_goal(self._goal, free)

    def _bound_tree(self, free: CollisionMap) -> bool:
        if self._best < 0:
            return False
        n = self._n
        f = self._cost[:n] + np.linalg.norm(self._xy[:n] - self._goal, axis=1)
        keep = f <= self._best_cost + 1e-9
        if keep.all():
            return False
        self._keep_only(keep)
        self._refresh_goal(self._goal, free)
        return True

    def _shortcut(self, free: CollisionMap) -> None:
        chain = self._legacy_chain()
        i = 0
        while i < len(chain) - 2:
            rest = np.asarray(chain[i + 2 :])
            ok = free.segments_free(np.repeat(self._xy[chain[i]][None], rest.size, 0),
                                    self._xy[rest])
            if not ok.any():
                i += 1
                continue
            j = i + 2 + int(np.flatnonzero(ok)[-1])
            _reparent(self._child, self._sib, self._parent, self._cost, self._xy,
                      chain[j], chain[i], self._stack)
            i = j
        g = self._best
        self._best_cost = float(self._cost[g] + np.linalg.norm(self._xy[g] - self._goal))

    def _legacy_chain(self) -> list[int]:
        out = [self._best]
        while self._parent[out[-1]] >= 0:
            out.append(int(self._parent[out[-1]]))
        return out[::-1]

    def _run(self, free: CollisionMap, t0: float) -> int:
        import time

        cfg = self.config
        area = free.free_cells().size * free.resolution**2
        gamma = cfg.gamma if cfg.gamma is not None else -1.0
        done = 0
        while True:
            k = cfg.chunk_iterations
            if cfg.max_iterations is not None:
                k = min(k, cfg.max_iterations - done)
            if k <= 0:
                break
            if cfg.time_budget_s is not None and time.perf_counter() - t0 >= cfg.time_budget_s:
                break
            u = self._rng.random((k, 4))
            self._n, it, self._best, self._best_cost = legacy_grow(
                self._xy, self._parent, self._cost, self._child, self._sib, self._is_goal,
                self._n, self._root, u, free.blocked, free.origin.x, free.origin.y,
                free.resolution, free.free_cells(), self._goal, cfg.goal_tolerance,
                cfg.step_size, gamma, area, cfg.eta, cfg.goal_bias, cfg.informed, self._best,
                self._best_cost, self._stack, self._near, self._near_d, self._grid_next)
            done += it
            if it < k and not self._bound_tree(free):
                break
        return done

    def plan(self, start: Pose2D, goal: FloatArray, free: CollisionMap,
             stamp: float) -> PlanResult:
        import time

        t0 = time.perf_counter()
        g = np.asarray(goal, dtype=np.float64).reshape(-1)
        goal_out = g[:2].copy() if g.size >= 2 else np.full(2, np.nan)

        def result(status: PlanStatus, path: Path | None = None,
                   iterations: int = 0) -> PlanResult:
            edges = np.zeros((0, 2, 2))
            if self.config.report_tree_edges and self._n > 1 and status != "start_off_map":
                kids = np.flatnonzero(self._parent[: self._n] >= 0)
                edges = np.stack((self._xy[self._parent[kids]], self._xy[kids]), axis=1)
            return PlanResult(stamp, status, path, goal_out, iterations, self._n,
                              time.perf_counter() - t0,
                              path.length() if path is not None else math.inf, edges)

        if g.size != 2 or not free.contains(g)[0]:
            return result("goal_off_map")
        if not start.is_finite() or not free.contains(start.xy)[0]:
            return result("start_off_map")
        status: PlanStatus = "solved"
        root_xy = start.xy
        if not free.points_free(root_xy)[0]:
            status = "start_in_collision"
            esc = free.nearest_free(root_xy, self.config.escape_radius)
            if esc is None:
                return result(status)
            root_xy = esc
        if not free.points_free(g)[0]:
            moved = free.nearest_free(g, self.config.goal_tolerance)
            if moved is None:
                return result("goal_in_collision")
            g = moved
        self._prepare(root_xy, g, free)
        iterations = self._run(free, t0)
        if self._best < 0:
            return result("no_path" if status == "solved" else status, None, iterations)
        if self.config.shortcut:
            self._shortcut(free)
        self._prune_to_margin(free)
        pts = self._xy[self._legacy_chain()]
        if np.linalg.norm(pts[-1] - g) > 1e-9:
            pts = np.vstack((pts, g))
        if status == "start_in_collision":
            pts = np.vstack((start.xy, pts))
        return result(status, Path(stamp, pts), iterations)


class LegacyMapper(OccupancyGridMapper):
    """Footprint clearing, snapshots and inflation recounts as numpy passes."""

    def _recount(self) -> None:
        self._occ[:] = (self._logodds > self.config.l_occupied).astype(np.uint8)
        dr, dc = self._disk
        k = int(max(np.abs(dr).max(), np.abs(dc).max()))
        kernel = np.zeros((2 * k + 1, 2 * k + 1), dtype=np.int32)
        kernel[dr + k, dc + k] = 1
        self._infl = convolve(self._occ.astype(np.int32), kernel, mode="constant", cval=0)

    def clear_footprint(self, pose: Pose2D, rear: float, front: float,
                        half_width: float) -> int:
        if not pose.is_finite():
            return 0
        res = self.config.resolution
        x0, x1, hw = -rear, front, half_width
        if x1 <= x0 or hw <= 0.0:
            return 0
        corners = pose.transform_points(np.array([[x0, -hw], [x1, -hw], [x1, hw], [x0, hw]]))
        h, w = self._logodds.shape
        c0, r0 = np.floor((corners.min(axis=0) - self._origin) / res).astype(int)
        c1, r1 = np.ceil((corners.max(axis=0) - self._origin) / res).astype(int)
        c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, w), min(r1, h)
        if c0 >= c1 or r0 >= r1:
            return 0
        cols, rows = np.meshgrid(np.arange(c0, c1), np.arange(r0, r1))
        cx = self._origin[0] + (cols + 0.5) * res - pose.x
        cy = self._origin[1] + (rows + 0.5) * res - pose.y
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        lx, ly = c * cx + s * cy, -s * cx + c * cy
        inside = (lx >= x0) & (lx <= x1) & (np.abs(ly) <= hw)
        rows, cols = rows[inside], cols[inside]
        cfg = self.config
        self._logodds[rows, cols] = np.minimum(self._logodds[rows, cols], cfg.l_min)
        self._known[rows, cols] = True
        flipped = self._occ[rows, cols] > 0
        if not flipped.any():
            return 0
        fr, fc = rows[flipped], cols[flipped]
        self._occ[fr, fc] = 0
        dr, dc = self._disk
        rr, cc = (fr[:, None] + dr[None, :]).ravel(), (fc[:, None] + dc[None, :]).ravel()
        ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        np.subtract.at(self._infl, (rr[ok], cc[ok]), 1)
        self._snapshot = None
        return int(flipped.sum())

    def collision_map(self) -> CollisionMap:
        if self._snapshot is None:
            blocked = self._infl > 0
            if not self.config.unknown_is_free:
                blocked |= ~self._known
            self._snapshot = CollisionMap(blocked, self._occ.astype(bool),
                                          self.config.resolution, self.origin)
        return self._snapshot


class LegacySelector(NextWaypointSelector):
    """The car's projection on every segment and the goal point as numpy arrays."""

    def _arc_diff(self, s_from: FloatArray | float, s_to: FloatArray | float) -> FloatArray:
        d = np.asarray(s_to) - np.asarray(s_from)
        if self.centerline.closed:
            total = self.centerline.length
            d = (d + 0.5 * total) % total - 0.5 * total
        return np.asarray(d, dtype=np.float64)

    def _index_at(self, s: float) -> int:
        _, _, i = self._frame_at(np.array([s]))
        k = int(i[0])
        s_w = float(self._wrap_s(np.array(s)))
        frac = (s_w - self._s0[k]) / max(self._len[k], 1e-12)
        return self.centerline.wrap_index(k + 1 if frac > 0.5 else k)

    def _localize(self, xy: FloatArray, theta: float) -> tuple[float, bool]:
        cfg = self.config
        len2 = np.maximum(self._len**2, 1e-12)
        t = np.clip(np.einsum("ij,ij->i", xy - self._a, self._seg) / len2, 0.0, 1.0)
        foot = self._a + t[:, None] * self._seg
        dist, s_foot = np.linalg.norm(xy - foot, axis=1), self._s0 + t * self._len
        last_s = self._last_s
        if (last_s is not None and self._last_xy is not None
                and float(np.linalg.norm(xy - self._last_xy)) <= cfg.relocalize_distance_m):
            window = np.abs(self._arc_diff(last_s, s_foot)) <= cfg.track_window_m
            i = int(np.argmin(np.where(window, dist, np.inf))) if window.any() else None
        else:
            i = None
        ambiguous = False
        if i is None:
            i = int(np.argmin(dist))
            close = dist <= dist[i] + cfg.ambiguity_margin_m
            apart = np.abs(self._arc_diff(s_foot[i], s_foot)) > cfg.ambiguity_separation_m
            ambiguous = bool(np.any(close & apart))
        if abs(wrap_angle(theta - float(self._heading[i]))) > cfg.heading_ambiguity_rad:
            ambiguous = True
        return float(s_foot[i]), ambiguous

    def select(self, odom: Odometry, free: FreeSpace | None = None,
               horizon_m: float = 0.0) -> Waypoint:
        cfg = self.config
        lookahead = max(cfg.lookahead_m, horizon_m)
        pose = odom.pose
        if not pose.is_finite():
            return super().select(odom, free, horizon_m)
        xy = pose.xy
        s_car, ambiguous = self._localize(xy, pose.theta)
        self._last_s, self._last_xy = s_car, xy
        s_goal = s_car + lookahead
        if not self.centerline.closed:
            s_goal = min(s_goal, self.centerline.length)
        p, s_pick = self._frame_at(np.array([s_goal]))[0][0], s_goal
        if free is not None and not free.points_free(p[None])[0]:
            cand, s_cand = self._candidates(s_goal)
            ok = np.flatnonzero(free.points_free(cand))
            k = int(ok[0]) if ok.size else 0
            p, s_pick = cand[k], float(s_cand[k])
        return Waypoint(odom.stamp, float(p[0]), float(p[1]), self._index_at(s_pick),
                        ambiguous=ambiguous)
