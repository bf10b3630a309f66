"""Anytime RRT* on the inflated occupancy grid (the paper's ``rrt_node``).

RRT* after Karaman and Frazzoli (2011): uniform samples over the free cells (goal-biased, and
drawn from the informed ellipse once a solution exists), a steering step, exact whole-edge
collision checks on the grid, choose-best-parent and rewiring within
r(n) = min(gamma sqrt(log n / n), eta), with every cost change propagated to the subtree.

The tree survives between cycles: it is re-rooted at the car (edges are undirected, so the
parent pointers from the node nearest the car up to the old root are reversed), edges that the
new grid blocks are pruned with their subtrees, and the returned path is shortcut *inside* the
tree (the shortcut is a rewire), so for a fixed grid, start and goal the best cost never rises.

The hot loop is compiled with numba, and so is the upkeep between its calls (``tree_kernels``:
pruning, re-rooting, goal nodes, shortcut); the uniforms the loop consumes are drawn
beforehand from the caller's ``np.random.Generator`` in blocks, so a run with an iteration
budget is reproducible bit for bit, and splitting a budget over several cycles draws the
same stream.
"""

from __future__ import annotations

import math
import time

import numba as nb
import numpy as np

import sbamp_twin.kernel_cache  # noqa: F401  (before the kernels: a wheel ships them compiled)
from sbamp_twin.errors import UserInputError
from sbamp_twin.messages import FloatArray, Path, PlanResult, PlanStatus, Pose2D
from sbamp_twin.planning import tree_kernels
from sbamp_twin.planning.collision_map import CollisionMap
from sbamp_twin.planning.config import RRTStarConfig
from sbamp_twin.planning.neighbor_grid import grid_build, grid_insert, grid_nearest, grid_within
from sbamp_twin.planning.raycast import segment_clear
from sbamp_twin.planning.tree_kernels import _link, _shift_subtree, _unlink


# -- the compiled growth kernel ---------------------------------------------------------------
# nogil (here and in every planning/controller kernel): on the car the planner thread runs
# these while the control timer runs Python on the other core; holding the GIL for a
# chunk of iterations would stall control steps for as long.
@nb.njit(cache=True, nogil=True)
def _radius(xy, n, root, gx, gy, gamma, free_area, eta, informed, best, best_cost, goal_tol):
    """The rewiring radius for a tree of n nodes (see ``_grow`` for the constant)."""
    g = gamma
    if g <= 0.0:
        area = free_area
        if informed and best >= 0:
            rx, ry = xy[root, 0], xy[root, 1]
            c_min = math.hypot(gx - rx, gy - ry)
            a = 0.5 * (best_cost + goal_tol)
            area = min(area, math.pi * a * math.sqrt(max(a * a - 0.25 * c_min * c_min, 0.0)))
        g = 1.1 * 2.0 * math.sqrt(1.5 * area / math.pi)
    return min(g * math.sqrt(math.log(n + 1.0) / (n + 1.0)), eta)


@nb.njit(cache=True, nogil=True)
def _grow(xy, parent, cost, child, sib, is_goal, n, root, U, blocked, ox, oy, res, free_cells,
          goal, goal_tol, step, gamma, free_area, eta, goal_bias, informed, best, best_cost, stack,
          near, near_d, grid_next):
    """Run RRT* iterations on the uniforms ``U`` (K, 4). Returns (n, iterations, best, cost).

    ``gamma > 0`` fixes the rewiring constant; otherwise it is 1.1 x the RRT* bound for the
    measure of the region being sampled: the free area, or the informed ellipse once it is
    smaller. With a short goal the ellipse is a few square metres and the tree dense in it, so
    the free-area constant would put most of the tree in every neighbourhood.

    Neighbour queries go through a bucket index (``neighbor_grid``) with cells of this call's
    first rewiring radius, the largest of the call (n only grows and the best cost only
    falls); it returns exactly what a linear scan of the tree would.
    """
    cap = xy.shape[0]
    h, w = blocked.shape
    nf = free_cells.shape[0]
    gx, gy = goal[0], goal[1]
    it = 0
    cell = _radius(xy, n, root, gx, gy, gamma, free_area, eta, informed, best, best_cost,
                   goal_tol)
    head, meta = grid_build(xy, n, ox, oy, ox + w * res, oy + h * res, cell,
                            np.empty(0, dtype=np.int64), grid_next)
    # The goal nodes in ascending order (new ones come last), so a rewire re-checks those
    # rather than scanning the whole tree for them.
    goals = np.empty(cap, dtype=np.int64)
    n_goals = 0
    for i in range(n):
        if is_goal[i]:
            goals[n_goals] = i
            n_goals += 1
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
            goals[n_goals] = new
            n_goals += 1
            if cost[new] + d_goal < best_cost:
                best_cost = cost[new] + d_goal
                best = new
        if rewired:
            # Rewiring may have lowered any goal node's cost (costs never rise while growing).
            for q in range(n_goals):
                i = goals[q]
                cg = cost[i] + math.hypot(xy[i, 0] - gx, xy[i, 1] - gy)
                if cg < best_cost:
                    best_cost = cg
                    best = i
    return n, U.shape[0], best, best_cost


# -- the planner ------------------------------------------------------------------------------
class RRTStar:
    """Anytime RRT* with tree reuse. One instance per car; call ``plan`` once per cycle.

    Status of the returned ``PlanResult``: "solved"; "no_path" (nothing reached the goal
    within the budget, or it is walled in); "goal_off_map"; "start_off_map";
    "goal_in_collision" (no free cell within ``goal_tolerance`` of the goal); and
    "start_in_collision": the car is inside the inflated obstacles, so the tree is grown
    from the nearest free cell within ``escape_radius`` and, if a path is found, it is
    returned with that escape point as its second waypoint (path is None if no free cell is
    that close). The path always starts at the car's position.
    """

    def __init__(self, config: RRTStarConfig = RRTStarConfig(), *,
                 rng: np.random.Generator) -> None:
        c = config
        if c.max_iterations is None and c.time_budget_s is None:
            raise UserInputError("RRTStarConfig needs max_iterations or time_budget_s (or both)")
        if not (c.step_size > 0 and c.eta > 0 and 0 <= c.goal_bias < 1 and c.max_nodes >= 2
                and c.goal_tolerance >= 0 and c.chunk_iterations >= 1
                and c.prune_margin_m >= 0):
            raise UserInputError(f"RRTStarConfig out of range: {c}; need step_size > 0, eta > 0, "
                                 "0 <= goal_bias < 1, max_nodes >= 2, goal_tolerance >= 0, "
                                 "prune_margin_m >= 0")
        if not isinstance(rng, np.random.Generator):
            raise UserInputError("RRTStar needs an explicit np.random.Generator as rng")
        self.config = config
        self._rng = rng
        self.reset()

    def reset(self) -> None:
        """Forget the tree (the next ``plan`` starts from scratch)."""
        cap = self.config.max_nodes
        self._xy = np.zeros((cap, 2))
        self._parent = np.full(cap, -1, dtype=np.int64)
        self._cost = np.zeros(cap)
        self._child = np.full(cap, -1, dtype=np.int64)
        self._sib = np.full(cap, -1, dtype=np.int64)
        self._is_goal = np.zeros(cap, dtype=np.bool_)
        self._stack = np.empty(cap + 1, dtype=np.int64)
        self._near = np.empty(cap, dtype=np.int64)
        self._near_d = np.empty(cap)
        self._grid_next = np.empty(cap, dtype=np.int64)
        # scratch of the maintenance kernels (tree_kernels)
        self._keep = np.zeros(cap, dtype=np.bool_)
        self._reach = np.zeros(cap, dtype=np.bool_)
        self._remap = np.empty(cap, dtype=np.int64)
        self._chain_buf = np.empty(cap, dtype=np.int64)
        self._n = 0
        self._root = -1
        self._map: CollisionMap | None = None
        self._goal = np.full(2, np.nan)
        self._best = -1
        self._best_cost = math.inf

    @property
    def tree_size(self) -> int:
        return self._n

    # -- tree maintenance (compiled: tree_kernels) ------------------------------------------
    def _init_tree(self, root_xy: FloatArray) -> None:
        self.reset()
        self._xy[0] = root_xy
        self._n, self._root = 1, 0

    def _prepare(self, root_xy: FloatArray, goal: FloatArray, free: CollisionMap) -> None:
        """Prune what the new grid blocks, re-root at the car (connected to the nearest node
        if the segment is clear, then its neighbourhood rewired), find the nodes that reach
        the goal and drop those beyond ``prune_margin_m`` (see ``_prune_to_margin``); a new
        tree when the old one cannot be reused."""
        if not self.config.reuse_tree or self._n == 0:
            self._init_tree(root_xy)
        else:
            # A 1-D norm: numpy's (BLAS) rounding, which the kernel's would not match.
            at_root = bool(np.linalg.norm(self._xy[self._root] - root_xy) < 1e-9)
            ok, self._n, self._root, self._best = tree_kernels.prune_and_reroot(
                self._xy, self._parent, self._cost, self._child, self._sib, self._is_goal,
                self._n, self._root, self._best, free is not self._map, at_root,
                float(root_xy[0]), float(root_xy[1]), self.config.eta, free.blocked,
                free.origin.x, free.origin.y, free.resolution, self._keep, self._reach,
                self._remap, self._stack, self._near_d)  # growth scratch, free between cycles
            if not ok:
                self._init_tree(root_xy)
        self._map = free
        self._goal = goal.copy()
        self._n, self._root, self._best, self._best_cost = tree_kernels.goal_and_margin(
            self._xy, self._parent, self._cost, self._child, self._sib, self._is_goal,
            self._n, self._root, float(goal[0]), float(goal[1]), self.config.goal_tolerance,
            self.config.prune_margin_m, free.blocked, free.origin.x, free.origin.y,
            free.resolution, self._keep, self._reach, self._remap, self._stack)

    def _prune_to_margin(self, free: CollisionMap) -> None:
        """Drop the nodes that cannot come within ``prune_margin_m`` of the best path's cost.

        Nodes far behind the car or off to the side cannot shorten this cycle's path; keeping
        them would only slow every neighbour search. Done after a cycle that found a path (the
        next goal is a little further on, so the margin keeps the nodes around it) and before
        growing when the tree already reaches the goal.
        """
        if self._best < 0 or not math.isfinite(self.config.prune_margin_m):
            return
        self._bound(free, self.config.prune_margin_m)

    def _bound(self, free: CollisionMap, slack: float) -> bool:
        pruned, self._n, self._root, self._best, self._best_cost = tree_kernels.bound_by_cost(
            self._xy, self._parent, self._cost, self._child, self._sib, self._is_goal,
            self._n, self._root, self._best, self._best_cost, float(self._goal[0]),
            float(self._goal[1]), slack, self.config.goal_tolerance, free.blocked,
            free.origin.x, free.origin.y, free.resolution, self._keep, self._reach,
            self._remap, self._stack)
        return bool(pruned)

    def _bound_tree(self, free: CollisionMap) -> bool:
        """When full, drop nodes that cannot lead to a better path. False if none could go."""
        if self._best < 0:
            return False
        return self._bound(free, 1e-9)

    def _shortcut(self, free: CollisionMap) -> None:
        """Greedy shortcut of the best path, applied as rewires so the tree keeps it."""
        tree_kernels.shortcut_path(self._xy, self._parent, self._cost, self._child, self._sib,
                                   self._best, free.blocked, free.origin.x, free.origin.y,
                                   free.resolution, self._chain_buf, self._stack)
        g = self._best
        self._best_cost = float(self._cost[g] + np.linalg.norm(self._xy[g] - self._goal))

    def _chain(self) -> np.ndarray:
        """Node indices from the root to the best goal node."""
        m = tree_kernels.chain_to(self._parent, self._best, self._chain_buf)
        return self._chain_buf[:m]

    # -- one planning cycle -------------------------------------------------------------------
    def _run(self, free: CollisionMap, t0: float) -> int:
        cfg = self.config
        free_cells = free.free_cells()
        area = free_cells.size * free.resolution**2
        gamma = cfg.gamma if cfg.gamma is not None else -1.0  # adaptive, see _grow
        blocked, ox, oy, res = free.blocked, free.origin.x, free.origin.y, free.resolution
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
            self._n, it, self._best, self._best_cost = _grow(
                self._xy, self._parent, self._cost, self._child, self._sib, self._is_goal,
                self._n, self._root, u, blocked, ox, oy, res, free_cells, self._goal,
                cfg.goal_tolerance, cfg.step_size, gamma, area, cfg.eta, cfg.goal_bias,
                cfg.informed, self._best, self._best_cost, self._stack, self._near,
                self._near_d, self._grid_next)
            done += it
            if it < k and not self._bound_tree(free):
                break  # the tree is full and nothing can be pruned
        return done

    def plan(self, start: Pose2D, goal: FloatArray, free: CollisionMap,
             stamp: float) -> PlanResult:
        """Grow the tree for one cycle's budget and return the best path from ``start``."""
        t0 = time.perf_counter()
        g = np.asarray(goal, dtype=np.float64).reshape(-1)
        goal_out = g[:2].copy() if g.size >= 2 else np.full(2, np.nan)

        def result(status: PlanStatus, path: Path | None = None,
                   iterations: int = 0) -> PlanResult:
            edges = np.zeros((0, 2, 2))
            if self.config.report_tree_edges and self._n > 1 and status != "start_off_map":
                edges = tree_kernels.tree_edges(self._xy, self._parent, self._n)
            return PlanResult(stamp, status, path, goal_out, iterations, self._n,
                              time.perf_counter() - t0,
                              path.length() if path is not None else math.inf, edges)

        grid = free.blocked, free.origin.x, free.origin.y, free.resolution
        goal_on, goal_free = (tree_kernels.where_on_map(*grid, float(g[0]), float(g[1]))
                              if g.size == 2 else (False, False))
        if not goal_on:
            return result("goal_off_map")
        start_on, start_free = (tree_kernels.where_on_map(*grid, float(start.x), float(start.y))
                                if start.is_finite() else (False, False))
        if not start_on:
            return result("start_off_map")
        status: PlanStatus = "solved"
        root_xy = start.xy
        if not start_free:
            status = "start_in_collision"
            esc = free.nearest_free(root_xy, self.config.escape_radius)
            if esc is None:
                return result(status)
            root_xy = esc
        if not goal_free:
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
        pts = self._xy[self._chain()]
        if np.linalg.norm(pts[-1] - g) > 1e-9:
            pts = np.vstack((pts, g))
        if status == "start_in_collision":
            pts = np.vstack((start.xy, pts))
        return result(status, Path(stamp, pts), iterations)
