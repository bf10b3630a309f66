"""Compiled maintenance of the RRT* tree between growth calls (``rrt_star``).

The tree is a set of arrays: positions ``xy``, ``parent`` pointers, ``cost`` to come, and
child lists as ``child`` (first child) / ``sib`` (next sibling). Between cycles the planner
prunes what a new grid blocks, re-roots the tree at the car, finds the nodes that reach the
goal and drops those that cannot come close to the best path; afterwards it shortcuts the
best path. Each of those used to be a handful of numpy passes over the tree (a few hundred
microseconds of call overhead per cycle); here each is one loop, with the same float64
arithmetic in the same order as the numpy expressions it replaced (``sqrt(dx * dx + dy *
dy)`` for a row norm, the first minimum for ``argmin``), so the trees are bit for bit the
same. A 1-D ``np.linalg.norm`` goes through BLAS (a fused multiply-add), so the two places
that use one stay in Python.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

import sbamp_twin.kernel_cache  # noqa: F401  (before the kernels: a wheel ships them compiled)
from sbamp_twin.planning.raycast import segment_clear


# nogil (here and in every planning/controller kernel): on the car the planner thread runs
# these while the control timer runs Python on the other core.
@nb.njit(cache=True, nogil=True)
def _unlink(child, sib, parent, j):
    p = parent[j]
    if p < 0:
        return
    if child[p] == j:
        child[p] = sib[j]
    else:
        k = child[p]
        while sib[k] != j:
            k = sib[k]
        sib[k] = sib[j]
    sib[j] = -1


@nb.njit(cache=True, nogil=True)
def _link(child, sib, parent, j, p):
    parent[j] = p
    sib[j] = child[p]
    child[p] = j


@nb.njit(cache=True, nogil=True)
def _shift_subtree(child, sib, cost, j, delta, stack):
    """Add ``delta`` to the cost of node j and all of its descendants."""
    top = 0
    stack[0] = j
    top = 1
    while top > 0:
        top -= 1
        k = stack[top]
        cost[k] += delta
        c = child[k]
        while c >= 0:
            stack[top] = c
            top += 1
            c = sib[c]


@nb.njit(cache=True, nogil=True)
def _reparent(child, sib, parent, cost, xy, j, p, stack):
    new_cost = cost[p] + math.hypot(xy[j, 0] - xy[p, 0], xy[j, 1] - xy[p, 1])
    _unlink(child, sib, parent, j)
    _link(child, sib, parent, j, p)
    _shift_subtree(child, sib, cost, j, new_cost - cost[j], stack)


@nb.njit(cache=True, nogil=True)
def _rebuild(parent, n, root, child, sib, cost, xy, stack):
    """Rebuild child lists from ``parent`` and recompute every cost from the root."""
    for i in range(n):
        child[i] = -1
        sib[i] = -1
    for i in range(n):
        if parent[i] >= 0:
            _link(child, sib, parent, i, parent[i])
    cost[root] = 0.0
    top = 1
    stack[0] = root
    while top > 0:
        top -= 1
        k = stack[top]
        c = child[k]
        while c >= 0:
            cost[c] = cost[k] + math.hypot(xy[c, 0] - xy[k, 0], xy[c, 1] - xy[k, 1])
            stack[top] = c
            top += 1
            c = sib[c]


@nb.njit(cache=True, nogil=True)
def _rewire_to_root(xy, parent, cost, child, sib, n, root, eta, blocked, ox, oy, res, stack,
                    edge):
    """Hang every node within ``eta`` of the root directly on it where that is shorter.

    ``cost`` is the tree's cost before any of these rewires, an upper bound afterwards (a
    rewire only lowers costs), so most nodes are rejected without work; the others get their
    current cost by walking up to the root, summing the edge lengths (kept in ``edge``,
    scratch of n floats) from the node up. Child lists and costs are rebuilt once at the end
    rather than shifting a subtree per rewire, which in a dense tree near the car is quadratic.
    """
    rx, ry = xy[root, 0], xy[root, 1]
    for k in range(n):
        p = parent[k]
        if p >= 0:
            edge[k] = math.hypot(xy[k, 0] - xy[p, 0], xy[k, 1] - xy[p, 1])
    changed = False
    for j in range(n):
        if j == root:
            continue
        d = math.hypot(xy[j, 0] - rx, xy[j, 1] - ry)
        if not (0.0 < d <= eta) or d >= cost[j] - 1e-12:
            continue
        now = 0.0
        k = j
        while parent[k] >= 0:
            now += edge[k]
            k = parent[k]
        if d < now - 1e-12 and segment_clear(blocked, ox, oy, res, rx, ry, xy[j, 0], xy[j, 1]):
            parent[j] = root
            edge[j] = d  # what hypot gives for the new edge j -> root
            changed = True
    if changed:
        _rebuild(parent, n, root, child, sib, cost, xy, stack)


@nb.njit(cache=True, nogil=True)
def _reachable(child, sib, root, keep, out, stack):
    """Mark in ``out`` the nodes reachable from the root through kept nodes only."""
    out[:] = False
    if not keep[root]:
        return
    stack[0] = root
    top = 1
    while top > 0:
        top -= 1
        k = stack[top]
        out[k] = True
        c = child[k]
        while c >= 0:
            if keep[c]:
                stack[top] = c
                top += 1
            c = sib[c]


# -- one cycle's maintenance ----------------------------------------------------------------
@nb.njit(cache=True, nogil=True, inline="always")
def _free_at(blocked, ox, oy, res, x, y):
    """``CollisionMap.points_free`` of one point: on the map and its cell not blocked."""
    h, w = blocked.shape
    if not (x >= ox and x < ox + w * res and y >= oy and y < oy + h * res):
        return False
    c = min(max(math.floor((x - ox) / res), 0), w - 1)
    r = min(max(math.floor((y - oy) / res), 0), h - 1)
    return blocked[r, c] == 0


@nb.njit(cache=True, nogil=True)
def where_on_map(blocked, ox, oy, res, x, y):
    """(``CollisionMap.contains``, ``CollisionMap.points_free``) of one point, in one call."""
    h, w = blocked.shape
    on = x >= ox and x < ox + w * res and y >= oy and y < oy + h * res
    return on, on and _free_at(blocked, ox, oy, res, x, y)


@nb.njit(cache=True, nogil=True, inline="always")
def _row_norm(xy, i, gx, gy):
    """``np.linalg.norm(xy[i] - g)`` as a row of ``norm(..., axis=1)`` computes it."""
    dx = xy[i, 0] - gx
    dy = xy[i, 1] - gy
    return math.sqrt(dx * dx + dy * dy)


@nb.njit(cache=True, nogil=True)
def _keep_nodes(xy, parent, cost, child, sib, is_goal, n, root, best, keep, reach, remap,
                stack):
    """Drop every node not in ``keep`` (its first n entries), with its subtree, and compact
    the arrays; costs are recomputed when anything went. Returns (n, root, best).

    ``best`` becomes -1 when it went; the caller refreshes the goal nodes. An empty tree
    (the root went) returns n = 0 untouched: the caller starts a new one.
    """
    for i in range(n, keep.shape[0]):
        keep[i] = False
    _reachable(child, sib, root, keep, reach, stack)
    m = 0
    for i in range(n):
        if reach[i]:
            remap[i] = m
            m += 1
        else:
            remap[i] = -1
    if m == n:
        return n, root, best
    if m == 0:
        return 0, -1, -1
    k = 0
    for i in range(n):  # in place: node i moves to k <= i, read before it is written
        if reach[i]:
            xy[k, 0] = xy[i, 0]
            xy[k, 1] = xy[i, 1]
            p = parent[i]
            parent[k] = remap[p] if p >= 0 else -1
            is_goal[k] = is_goal[i]
            k += 1
    root = remap[root]
    best = remap[best] if best >= 0 else -1
    _rebuild(parent, m, root, child, sib, cost, xy, stack)
    return m, root, best


@nb.njit(cache=True, nogil=True)
def _refresh_goal(xy, cost, is_goal, n, gx, gy, goal_tol, blocked, ox, oy, res):
    """Mark the nodes within ``goal_tol`` of the goal that see it; returns (best, cost) of
    the cheapest through them ((-1, inf) if none)."""
    any_near = False
    best = 0
    best_total = math.inf
    for i in range(n):
        d = _row_norm(xy, i, gx, gy)
        near = d <= goal_tol and segment_clear(blocked, ox, oy, res, xy[i, 0], xy[i, 1], gx,
                                               gy)
        is_goal[i] = near
        total = cost[i] + d if near else math.inf
        any_near = any_near or near
        # argmin: the first minimum (a NaN is the minimum)
        if i == 0 or total < best_total or (total != total and best_total == best_total):
            best = i
            best_total = total
    if not any_near:
        return -1, math.inf
    return best, best_total


@nb.njit(cache=True, nogil=True)
def _prune_blocked(xy, parent, n, blocked, ox, oy, res, keep):
    """``keep[i]``: node i is free and the edge from its parent is clear on this grid."""
    for i in range(n):
        ok = _free_at(blocked, ox, oy, res, xy[i, 0], xy[i, 1])
        p = parent[i]
        if ok and p >= 0:
            ok = segment_clear(blocked, ox, oy, res, xy[p, 0], xy[p, 1], xy[i, 0], xy[i, 1])
        keep[i] = ok


@nb.njit(cache=True, nogil=True)
def prune_and_reroot(xy, parent, cost, child, sib, is_goal, n, root, best, new_map, at_root,
                     rx, ry, eta, blocked, ox, oy, res, keep, reach, remap, stack, edge):
    """Before growing on a new grid or from a new car position: drop the nodes and edges
    ``blocked`` covers (``new_map``), then make (rx, ry) the root (unless ``at_root``: it is
    the root already), connected to the nearest node if the segment is clear, and rewire
    its neighbourhood. Returns (ok, n, root, best); not ok: start a new tree. ``keep``,
    ``reach``, ``remap``, ``stack`` and ``edge`` are scratch arrays of the tree's capacity.
    """
    if new_map:
        _prune_blocked(xy, parent, n, blocked, ox, oy, res, keep)
        n, root, best = _keep_nodes(xy, parent, cost, child, sib, is_goal, n, root, best,
                                    keep, reach, remap, stack)
        if n == 0:
            return False, n, root, best
    if at_root:
        return True, n, root, best
    if n >= xy.shape[0]:
        return False, n, root, best
    i = 0
    d_min = math.inf
    for k in range(n):
        d = _row_norm(xy, k, rx, ry)
        if k == 0 or d < d_min or (d != d and d_min == d_min):
            i = k
            d_min = d
    if not segment_clear(blocked, ox, oy, res, rx, ry, xy[i, 0], xy[i, 1]):
        return False, n, root, best
    xy[n, 0] = rx
    xy[n, 1] = ry
    prev, cur = n, i
    while cur >= 0:  # reverse the parent pointers from i up to the old root
        nxt = parent[cur]
        parent[cur] = prev
        prev, cur = cur, nxt
    parent[n] = -1
    root = n
    n += 1
    _rebuild(parent, n, root, child, sib, cost, xy, stack)
    # Rewire the neighbourhood of the new root: the old tree was shortest from elsewhere.
    _rewire_to_root(xy, parent, cost, child, sib, n, root, eta, blocked, ox, oy, res, stack,
                    edge)
    return True, n, root, best


@nb.njit(cache=True, nogil=True)
def bound_by_cost(xy, parent, cost, child, sib, is_goal, n, root, best, best_cost, gx, gy,
                  slack, goal_tol, blocked, ox, oy, res, keep, reach, remap, stack):
    """Drop the nodes whose cost-to-come plus distance to the goal exceeds ``best_cost +
    slack``, then refresh the goal nodes. Returns (pruned, n, root, best, best_cost);
    nothing changes when every node is within the bound."""
    bound = best_cost + slack
    all_kept = True
    for i in range(n):
        k = cost[i] + _row_norm(xy, i, gx, gy) <= bound
        keep[i] = k
        all_kept = all_kept and k
    if all_kept:
        return False, n, root, best, best_cost
    n, root, best = _keep_nodes(xy, parent, cost, child, sib, is_goal, n, root, best, keep,
                                reach, remap, stack)
    best, best_cost = _refresh_goal(xy, cost, is_goal, n, gx, gy, goal_tol, blocked, ox, oy,
                                    res)
    return True, n, root, best, best_cost


@nb.njit(cache=True, nogil=True)
def goal_and_margin(xy, parent, cost, child, sib, is_goal, n, root, gx, gy, goal_tol,
                    margin, blocked, ox, oy, res, keep, reach, remap, stack):
    """Refresh the goal nodes for the goal (gx, gy), then, if one reaches it and ``margin``
    is finite, drop the nodes that cannot come within ``margin`` of the best path's cost
    (``RRTStar._prune_to_margin``). Returns (n, root, best, best_cost)."""
    best, best_cost = _refresh_goal(xy, cost, is_goal, n, gx, gy, goal_tol, blocked, ox, oy,
                                    res)
    if best >= 0 and math.isfinite(margin):
        _, n, root, best, best_cost = bound_by_cost(
            xy, parent, cost, child, sib, is_goal, n, root, best, best_cost, gx, gy, margin,
            goal_tol, blocked, ox, oy, res, keep, reach, remap, stack)
    return n, root, best, best_cost


@nb.njit(cache=True, nogil=True)
def chain_to(parent, best, out):
    """Fill ``out`` with the node indices from the root down to ``best``; returns the count."""
    m = 0
    k = best
    while k >= 0:
        out[m] = k
        m += 1
        k = parent[k]
    for i in range(m // 2):
        out[i], out[m - 1 - i] = out[m - 1 - i], out[i]
    return m


@nb.njit(cache=True, nogil=True)
def shortcut_path(xy, parent, cost, child, sib, best, blocked, ox, oy, res, chain, stack):
    """Greedy shortcut of the path to ``best``, applied as rewires so the tree keeps it: from
    each kept node, hang the farthest later node of the path it sees directly on it."""
    m = chain_to(parent, best, chain)
    i = 0
    while i < m - 2:
        a = chain[i]
        j = -1
        for k in range(m - 1, i + 1, -1):  # the farthest clear one
            b = chain[k]
            if segment_clear(blocked, ox, oy, res, xy[a, 0], xy[a, 1], xy[b, 0], xy[b, 1]):
                j = k
                break
        if j < 0:
            i += 1
            continue
        _reparent(child, sib, parent, cost, xy, chain[j], a, stack)
        i = j


@nb.njit(cache=True, nogil=True)
def tree_edges(xy, parent, n):
    """(m, 2, 2) segments parent -> child of every non-root node, in node order."""
    m = 0
    for i in range(n):
        if parent[i] >= 0:
            m += 1
    out = np.empty((m, 2, 2))
    k = 0
    for i in range(n):
        p = parent[i]
        if p >= 0:
            out[k, 0, 0] = xy[p, 0]
            out[k, 0, 1] = xy[p, 1]
            out[k, 1, 0] = xy[i, 0]
            out[k, 1, 1] = xy[i, 1]
            k += 1
    return out
