"""The compiled tree upkeep (planning/tree_kernels.py) gives, bit for bit, what the numpy
expressions it replaced gave: written out here as the reference, on random trees and grids."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sbamp_twin.planning import tree_kernels as tk
from sbamp_twin.planning.collision_map import CollisionMap
from sbamp_twin.planning.raycast import segments_clear
from tests.planning.conftest import box_grid

CAP = 600


def _random_tree(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """n nodes in a 6 m x 4 m box grown as RRT grows them: each a short random step from a
    random earlier node (node 0 the root), blind to the walls."""
    xy = np.zeros((CAP, 2))
    parent = np.full(CAP, -1, dtype=np.int64)
    xy[0] = rng.uniform((0.5, 0.5), (5.5, 3.5))
    for i in range(1, n):
        parent[i] = rng.integers(0, i)
        xy[i] = np.clip(xy[parent[i]] + rng.uniform(-0.4, 0.4, 2), 0.1, (5.9, 3.9))
    t = dict(xy=xy, parent=parent, cost=np.zeros(CAP), child=np.full(CAP, -1, dtype=np.int64),
             sib=np.full(CAP, -1, dtype=np.int64), is_goal=np.zeros(CAP, dtype=np.bool_),
             stack=np.empty(CAP + 1, dtype=np.int64))
    tk._rebuild(parent, n, 0, t["child"], t["sib"], t["cost"], xy, t["stack"])
    return t


def _map() -> CollisionMap:
    return CollisionMap.from_grid(box_grid(6.0, 4.0, boxes=[(2.0, 1.0, 2.6, 2.2),
                                                             (4.0, 2.5, 4.4, 3.5)]))


def _scratch():
    return (np.zeros(CAP, dtype=np.bool_), np.zeros(CAP, dtype=np.bool_),
            np.empty(CAP, dtype=np.int64))


def _args(free: CollisionMap):
    return free.blocked, free.origin.x, free.origin.y, free.resolution


def _reference_refresh(t, n, goal, tol, free):
    """RRTStar._refresh_goal as numpy computed it."""
    d = np.linalg.norm(t["xy"][:n] - goal, axis=1)
    near = d <= tol
    if near.any():
        idx = np.flatnonzero(near)
        near[idx] = free.segments_free(t["xy"][idx], np.repeat(goal[None], idx.size, 0))
    total = np.where(near, t["cost"][:n] + d, np.inf)
    best = int(np.argmin(total)) if near.any() else -1
    return near, best, float(total[best]) if near.any() else math.inf


@pytest.mark.parametrize("seed", range(12))
def test_goal_refresh_and_margin_prune_match_the_numpy_expressions(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 400))
    free = _map()
    t = _random_tree(rng, n)
    goal = rng.uniform((0.5, 0.5), (5.5, 3.5))
    tol = float(rng.uniform(0.1, 1.5))
    margin = float(rng.choice([0.0, 0.5, 2.0, math.inf]))
    ref = {k: v.copy() for k, v in t.items()}
    near, best, best_cost = _reference_refresh(ref, n, goal, tol, free)
    ref_n = n
    if best >= 0 and math.isfinite(margin):  # RRTStar._prune_to_margin, then a refresh
        f = ref["cost"][:n] + np.linalg.norm(ref["xy"][:n] - goal, axis=1)
        keep = f <= best_cost + margin
        if not keep.all():
            reach = np.zeros(CAP, dtype=np.bool_)
            full = np.zeros(CAP, dtype=np.bool_)
            full[:n] = keep
            tk._reachable(ref["child"], ref["sib"], 0, full, reach, ref["stack"])
            idx = np.flatnonzero(reach[:n])
            remap = np.full(n + 1, -1, dtype=np.int64)
            remap[idx] = np.arange(idx.size)
            m = idx.size
            ref["xy"][:m] = ref["xy"][idx]
            ref["parent"][:m] = remap[ref["parent"][idx]]
            ref_n = m
            tk._rebuild(ref["parent"], m, 0, ref["child"], ref["sib"], ref["cost"], ref["xy"],
                        ref["stack"])
            near, best, best_cost = _reference_refresh(ref, m, goal, tol, free)
    n2, root, best2, cost2 = tk.goal_and_margin(
        t["xy"], t["parent"], t["cost"], t["child"], t["sib"], t["is_goal"], n, 0,
        float(goal[0]), float(goal[1]), tol, margin, *_args(free), *_scratch(), t["stack"])
    assert (n2, root, best2, cost2) == (ref_n, 0, best, best_cost)
    np.testing.assert_array_equal(t["is_goal"][:n2], near)
    for k in ("xy", "parent", "cost"):
        np.testing.assert_array_equal(t[k][:n2], ref[k][:n2])


@pytest.mark.parametrize("seed", range(12))
def test_pruning_on_a_new_grid_and_rerooting_match_the_numpy_expressions(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(2, 400))
    free = _map()
    t = _random_tree(rng, n)
    # The reference: what RRTStar._prepare did with numpy before growing.
    kids = np.flatnonzero(t["parent"][:n] >= 0)
    keep = np.ones(n, dtype=np.bool_)
    keep[kids] = free.segments_free(t["xy"][t["parent"][kids]], t["xy"][kids])
    keep &= free.points_free(t["xy"][:n])
    reach = np.zeros(CAP, dtype=np.bool_)
    full = np.zeros(CAP, dtype=np.bool_)
    full[:n] = keep
    tk._reachable(t["child"], t["sib"], 0, full, reach, t["stack"])
    kept = t["xy"][:n][reach[:n]]
    car = rng.uniform((0.2, 0.2), (5.8, 3.8))
    ok, n2, root, _ = tk.prune_and_reroot(
        t["xy"], t["parent"], t["cost"], t["child"], t["sib"], t["is_goal"], n, 0, -1, True,
        False, float(car[0]), float(car[1]), 1.5, *_args(free), *_scratch(), t["stack"],
        np.empty(CAP))
    if not reach[0]:
        assert not ok  # the root itself went: a new tree
        return
    np.testing.assert_array_equal(t["xy"][: len(kept)], kept)
    nearest = int(np.argmin(np.linalg.norm(kept - car, axis=1)))
    if not free.segment_free(car, kept[nearest]):
        assert not ok
        return
    assert ok and n2 == len(kept) + 1 and root == len(kept)
    np.testing.assert_array_equal(t["xy"][root], car)
    # A tree again: every node reaches the new root, costs are the path lengths.
    for i in range(n2):
        k, length = i, 0.0
        for _ in range(n2):
            if t["parent"][k] < 0:
                break
            p = t["parent"][k]
            length += math.hypot(*(t["xy"][k] - t["xy"][p]))
            k = p
        assert k == root
        assert t["cost"][i] == pytest.approx(length, abs=1e-9)
    # and every edge is clear on the grid
    kids = np.flatnonzero(t["parent"][:n2] >= 0)
    assert segments_clear(free.blocked, free.origin.x, free.origin.y, free.resolution,
                          t["xy"][t["parent"][kids]], t["xy"][kids]).all()


@pytest.mark.parametrize("seed", range(8))
def test_shortcut_chain_and_edges_match_the_numpy_expressions(seed: int) -> None:
    rng = np.random.default_rng(200 + seed)
    n = int(rng.integers(3, 300))
    free = _map()
    t = _random_tree(rng, n)
    best = int(rng.integers(1, n))
    ref = {k: v.copy() for k, v in t.items()}
    chain = [best]
    while ref["parent"][chain[-1]] >= 0:
        chain.append(int(ref["parent"][chain[-1]]))
    chain = chain[::-1]
    buf = np.empty(CAP, dtype=np.int64)
    m = tk.chain_to(t["parent"], best, buf)
    assert buf[:m].tolist() == chain
    edges = tk.tree_edges(t["xy"], t["parent"], n)
    kids = np.flatnonzero(t["parent"][:n] >= 0)
    np.testing.assert_array_equal(
        edges, np.stack((t["xy"][t["parent"][kids]], t["xy"][kids]), axis=1))
    i = 0  # RRTStar._shortcut as numpy did it
    while i < len(chain) - 2:
        rest = np.asarray(chain[i + 2:])
        ok = free.segments_free(np.repeat(ref["xy"][chain[i]][None], rest.size, 0),
                                ref["xy"][rest])
        if not ok.any():
            i += 1
            continue
        j = i + 2 + int(np.flatnonzero(ok)[-1])
        tk._reparent(ref["child"], ref["sib"], ref["parent"], ref["cost"], ref["xy"], chain[j],
                     chain[i], ref["stack"])
        i = j
    tk.shortcut_path(t["xy"], t["parent"], t["cost"], t["child"], t["sib"], best,
                     *_args(free), buf, t["stack"])
    for k in ("parent", "cost", "child", "sib"):
        np.testing.assert_array_equal(t[k][:n], ref[k][:n])


def test_where_on_map_is_contains_and_points_free_of_one_point() -> None:
    rng = np.random.default_rng(5)
    free = _map()
    xmin, ymin, xmax, ymax = free.bounds
    res = free.resolution
    edges = [xmin, xmax, ymin, ymax, np.nextafter(xmax, -np.inf), np.nextafter(ymax, -np.inf)]
    pts = [rng.uniform((xmin - 0.5, ymin - 0.5), (xmax + 0.5, ymax + 0.5)) for _ in range(3000)]
    pts += [np.array([x, y]) for x in edges for y in edges]
    pts += [rng.integers(-2, 130, 2) * res for _ in range(500)]  # on cell edges
    pts += [np.array([math.nan, 1.0]), np.array([1.0, math.inf]), np.array([-math.inf, 1.0])]
    for p in pts:
        expected = (bool(free.contains(p)[0]), bool(free.points_free(p)[0]))
        assert tk.where_on_map(*_args(free), float(p[0]), float(p[1])) == expected, p
