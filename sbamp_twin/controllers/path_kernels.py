"""Compiled single-point queries on a path for the control step: the numpy expressions of
``pure_pursuit`` (nearest point, point at an arc length) and ``np.interp`` of one value,
written out as the same float64 operations in the same order, so their results are
bit-identical and a query costs one call instead of a dozen numpy calls on 2-vectors.

Why they are identical: numpy's element-wise ufuncs are IEEE operations; a sum over the two
coordinates (``(d * d).sum(1)``, the row norm, ``einsum("ij,ij->i")``) adds two products
once; ``argmin`` and ``searchsorted`` pick the first minimum and the count of values <= s,
as the loops do; and ``np.interp`` of one value is numpy's own sequence (clamp at the ends,
the interval with xp[j] <= x < xp[j + 1], the value at an exact knot, then
slope * (x - xp[j]) + fp[j], retried from the right end on NaN).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

import sbamp_twin.kernel_cache  # noqa: F401  (before the kernels: a wheel ships them compiled)


@nb.njit(cache=True, nogil=True)
def nearest_on_path(px: float, py: float, path: np.ndarray,
                    cum: np.ndarray) -> tuple[float, bool]:
    """(arc length of the path point nearest to (px, py), whether the car is past the end):
    the first segment of the smallest distance, its foot clipped to the segment."""
    n_seg = path.shape[0] - 1
    best = math.inf
    jb = 0
    ub = 0.0
    l2b = 0.0
    rawb = 0.0
    for j in range(n_seg):
        ax = path[j, 0]
        ay = path[j, 1]
        dx = path[j + 1, 0] - ax
        dy = path[j + 1, 1] - ay
        l2 = dx * dx + dy * dy
        if not l2 >= 1e-12:  # np.maximum(l2, 1e-12): NaN stays NaN
            l2 = l2 if l2 != l2 else 1e-12
        raw = ((px - ax) * dx + (py - ay) * dy) / l2
        u = min(max(raw, 0.0), 1.0) if raw == raw else raw
        ex = ax + u * dx - px
        ey = ay + u * dy - py
        dist = math.sqrt(ex * ex + ey * ey)
        if dist != dist:  # argmin takes the first NaN
            jb, ub, l2b, rawb = j, u, l2, raw
            break
        if dist < best:
            best, jb, ub, l2b, rawb = dist, j, u, l2, raw
    return cum[jb] + ub * math.sqrt(l2b), jb == n_seg - 1 and rawb > 1.0


@nb.njit(cache=True, nogil=True, inline="always")
def _count_le(a: np.ndarray, x: float) -> int:
    """How many of the sorted ``a`` are <= ``x`` (``searchsorted(a, x, side="right")``
    for a non-NaN ``x``), by bisection."""
    lo = 0
    hi = a.shape[0]
    while lo < hi:
        mid = (lo + hi) >> 1
        if x >= a[mid]:
            lo = mid + 1
        else:
            hi = mid
    return lo


@nb.njit(cache=True, nogil=True)
def point_at_arc(s: float, path: np.ndarray, cum: np.ndarray) -> tuple[float, float]:
    """The path point at arc length ``s`` (clamped to the path), linear along its segment."""
    # Python's min(max(s, 0.0), cum[-1]): the first argument unless the other is beyond it
    if 0.0 > s:
        s = 0.0
    if cum[-1] < s:
        s = cum[-1]
    n = cum.shape[0]
    # searchsorted(cum, s, side="right") - 1: the last knot <= s (NaN sorts last)
    if s != s:
        j = n - 1
    else:
        j = _count_le(cum, s) - 1
    j = min(max(j, 0), n - 2)
    seg = cum[j + 1] - cum[j]
    u = 0.0 if seg <= 0 else (s - cum[j]) / seg
    return (path[j, 0] + u * (path[j + 1, 0] - path[j, 0]),
            path[j, 1] + u * (path[j + 1, 1] - path[j, 1]))


@nb.njit(cache=True, nogil=True)
def interp_one(x: float, xp: np.ndarray, fp: np.ndarray) -> float:
    """``np.interp(x, xp, fp)`` for one float ``x`` (``xp`` non-decreasing)."""
    n = xp.shape[0]
    if x != x:
        return x
    if n == 1:  # left, right and the value are all fp[0]
        return fp[0]
    if x > xp[n - 1]:
        return fp[n - 1]
    if x < xp[0]:
        return fp[0]
    j = _count_le(xp, x) - 1
    if j == n - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    res = slope * (x - xp[j]) + fp[j]
    if res != res:
        res = slope * (x - xp[j + 1]) + fp[j + 1]
        if res != res and fp[j] == fp[j + 1]:
            res = fp[j]
    return res


def as_path(points: np.ndarray) -> np.ndarray:
    """``points`` as the C-contiguous float64 (N, 2) array the kernels take."""
    return np.ascontiguousarray(points, dtype=np.float64)
