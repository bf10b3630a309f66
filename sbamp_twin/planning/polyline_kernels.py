"""Compiled nearest-point-on-polyline kernels for the centerline and the metrics.

The odometer projects the car onto the centerline and the metrics measure the distance to
the active path at every odometry and control step, on a few dozen segments each time:
numpy spends most of that in call overhead. These kernels do the same float64 arithmetic
in the same order (``a + t * seg``, ``dx * sx + dy * sy``, clip, first minimum), so the
results are bit-identical to the numpy expressions they replace.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

import sbamp_twin.kernel_cache  # noqa: F401  (before the kernels: a wheel ships them compiled)


@nb.njit(cache=True, nogil=True, inline="always")
def _foot(px: float, py: float, a: np.ndarray, seg: np.ndarray,
          j: int) -> tuple[float, float, float]:
    """(squared distance, parameter t in [0, 1], squared length) of the foot of (px, py)
    on segment ``a[j] -> a[j] + seg[j]``."""
    sx = seg[j, 0]
    sy = seg[j, 1]
    l2 = max(sx * sx + sy * sy, 1e-12)
    t = ((px - a[j, 0]) * sx + (py - a[j, 1]) * sy) / l2
    t = min(max(t, 0.0), 1.0)
    ex = px - (a[j, 0] + t * sx)
    ey = py - (a[j, 1] + t * sy)
    return ex * ex + ey * ey, t, l2


@nb.njit(cache=True, nogil=True)
def project_on(px: float, py: float, a: np.ndarray, seg: np.ndarray, s: np.ndarray,
               idx: np.ndarray) -> tuple[float, float, int]:
    """Foot of (px, py) on the segments ``a[j] -> a[j] + seg[j]`` for j in ``idx``.

    Returns (arc length of the foot, signed lateral offset, segment index); ``s`` holds
    the arc length at each vertex. The first of equally near segments wins.
    """
    best = math.inf
    kb = 0
    tb = 0.0
    l2b = 0.0
    for k in range(idx.shape[0]):
        d2, t, l2 = _foot(px, py, a, seg, idx[k])
        if d2 < best:
            best, kb, tb, l2b = d2, k, t, l2
    i = idx[kb]
    arc = s[i] + tb * math.sqrt(l2b)
    cross = seg[i, 0] * (py - a[i, 1]) - seg[i, 1] * (px - a[i, 0])
    sign = 1.0 if cross > 0.0 else (-1.0 if cross < 0.0 else 0.0)
    return arc, sign * math.sqrt(best), i


@nb.njit(cache=True, nogil=True)
def project_near(px: float, py: float, a: np.ndarray, seg: np.ndarray, s: np.ndarray,
                 w_left: np.ndarray, w_right: np.ndarray, hint: int, window: int,
                 closed: bool) -> tuple[float, float, int]:
    """``Centerline.project`` with a search hint, as one call.

    First the ``window`` segments either side of ``hint`` (wrapped on a closed line, cut
    at the ends of an open one), in the order ``project_on`` would visit them; that foot
    is kept if it lies inside the window (or on an open line's end segment) and within
    the track's width there. Otherwise every segment is searched. Same arithmetic as
    ``project_on`` over the same index arrays, so the results are bit-identical.
    """
    n = seg.shape[0]
    if closed:
        lo, count = hint - window, 2 * window + 1
    else:
        lo = max(hint - window, 0)
        count = min(hint + window + 1, n) - lo
    best = math.inf
    kb = 0
    tb = 0.0
    l2b = 0.0
    for k in range(count):
        d2, t, l2 = _foot(px, py, a, seg, (lo + k) % n if closed else lo + k)
        if d2 < best:
            best, kb, tb, l2b = d2, k, t, l2
    i = (lo + kb) % n if closed else lo + kb
    first = lo % n if closed else lo
    last = (lo + count - 1) % n if closed else lo + count - 1
    inside = (i != first and i != last) or (not closed and (i == 0 or i == n - 1))
    cross = seg[i, 0] * (py - a[i, 1]) - seg[i, 1] * (px - a[i, 0])
    sign = 1.0 if cross > 0.0 else (-1.0 if cross < 0.0 else 0.0)
    lateral = sign * math.sqrt(best)
    if inside and abs(lateral) <= max(w_left[i], w_right[i]):
        return s[i] + tb * math.sqrt(l2b), lateral, i
    return project_on(px, py, a, seg, s, np.arange(n))


@nb.njit(cache=True, nogil=True)
def distance_to_polyline(px: float, py: float, line: np.ndarray) -> float:
    """Distance from (px, py) to a polyline of (N >= 2, 2) vertices."""
    best = math.inf
    for j in range(line.shape[0] - 1):
        ax = line[j, 0]
        ay = line[j, 1]
        abx = line[j + 1, 0] - ax
        aby = line[j + 1, 1] - ay
        t = ((px - ax) * abx + (py - ay) * aby) / max(abx * abx + aby * aby, 1e-12)
        t = min(max(t, 0.0), 1.0)
        ex = px - (ax + t * abx)
        ey = py - (ay + t * aby)
        d2 = ex * ex + ey * ey
        if d2 < best:
            best = d2
    return math.sqrt(best)


@nb.njit(cache=True, nogil=True)
def locate_on(px: float, py: float, a: np.ndarray, seg: np.ndarray, len2: np.ndarray,
              seg_len: np.ndarray, s0: np.ndarray, total: float, closed: bool, tracking: bool,
              last_s: float, window_m: float, margin_m: float,
              separation_m: float) -> tuple[int, float, bool]:
    """Where (px, py) lies on a centerline of segments ``a[j] -> a[j] + seg[j]`` (arc length
    ``s0[j]`` at each start, ``len2 = max(|seg|^2, 1e-12)``): (segment, arc length of the
    foot, ambiguous), as ``NextWaypointSelector`` defines them.

    ``tracking``: the nearest foot within ``window_m`` of arc of ``last_s``, if any;
    otherwise the nearest of all, ambiguous when another foot more than ``separation_m``
    of arc away is within ``margin_m`` as near. Arc differences wrap on a closed line.
    """
    n = a.shape[0]
    dist = np.empty(n)
    s_foot = np.empty(n)
    for j in range(n):
        dot = (px - a[j, 0]) * seg[j, 0] + (py - a[j, 1]) * seg[j, 1]
        t = min(max(dot / len2[j], 0.0), 1.0)
        ex = px - (a[j, 0] + t * seg[j, 0])
        ey = py - (a[j, 1] + t * seg[j, 1])
        dist[j] = math.sqrt(ex * ex + ey * ey)
        s_foot[j] = s0[j] + t * seg_len[j]
    i = -1
    if tracking:
        best = math.inf
        for j in range(n):
            if abs(_arc_diff(last_s, s_foot[j], total, closed)) <= window_m:
                if i < 0 or dist[j] < best:
                    i, best = j, dist[j]
    ambiguous = False
    if i < 0:  # global re-localisation
        i = 0
        for j in range(1, n):
            if dist[j] < dist[i]:
                i = j
        bound = dist[i] + margin_m
        for j in range(n):
            if dist[j] <= bound and abs(_arc_diff(s_foot[i], s_foot[j], total,
                                                 closed)) > separation_m:
                ambiguous = True
                break
    return i, s_foot[i], ambiguous


@nb.njit(cache=True, nogil=True, inline="always")
def _arc_diff(s_from: float, s_to: float, total: float, closed: bool) -> float:
    d = s_to - s_from
    if closed:
        d = (d + 0.5 * total) % total - 0.5 * total
    return d
