"""The compiled polyline kernels give the numpy expressions' results bit for bit."""

from __future__ import annotations

import numpy as np

from sbamp_twin.centerline import Centerline
from sbamp_twin.metrics import point_to_polyline_distance


def _numpy_project(cl: Centerline, p: np.ndarray) -> tuple[float, float, int]:
    """Projection on every segment, as numpy expressions (the former implementation)."""
    a = cl.points if cl.closed else cl.points[:-1]
    nxt = np.roll(cl.points, -1, axis=0) if cl.closed else cl.points[1:]
    seg = nxt - a
    seg_len2 = np.maximum(np.einsum("ij,ij->i", seg, seg), 1e-12)
    t = np.clip(np.einsum("ij,ij->i", p - a, seg) / seg_len2, 0.0, 1.0)
    foot = a + t[:, None] * seg
    d2 = np.einsum("ij,ij->i", p - foot, p - foot)
    k = int(np.argmin(d2))
    s = float(cl._s[k] + t[k] * np.sqrt(seg_len2[k]))
    cross = seg[k, 0] * (p[1] - a[k, 1]) - seg[k, 1] * (p[0] - a[k, 0])
    return s, float(np.sign(cross) * np.sqrt(d2[k])), k


def _numpy_distance(p: np.ndarray, line: np.ndarray) -> float:
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab),
                                                                 1e-12), 0.0, 1.0)
    foot = a + t[:, None] * ab
    return float(np.sqrt(np.min(np.einsum("ij,ij->i", p - foot, p - foot))))


def _wiggly(rng: np.random.Generator, closed: bool) -> Centerline:
    u = np.linspace(0.0, 2.0 * np.pi, 80, endpoint=not closed)
    r = 5.0 + rng.normal(0.0, 0.3, u.size)
    pts = np.column_stack((r * np.cos(u), r * np.sin(u))) if closed else \
        np.column_stack((u * 3.0, np.sin(u) + rng.normal(0.0, 0.1, u.size)))
    return Centerline(pts, np.full(u.size, 10.0), np.full(u.size, 10.0), closed)


def test_projection_matches_the_numpy_expressions_exactly():
    rng = np.random.default_rng(11)
    for closed in (True, False):
        cl = _wiggly(rng, closed)
        for _ in range(3000):
            p = rng.uniform(cl.points.min(0) - 2.0, cl.points.max(0) + 2.0)
            if rng.random() < 0.05:
                p = cl.points[rng.integers(len(cl))].copy()  # exactly on a vertex
            assert cl.project(p) == _numpy_project(cl, p)


def test_distance_to_polyline_matches_the_numpy_expressions_exactly():
    rng = np.random.default_rng(12)
    for _ in range(3000):
        line = rng.normal(size=(int(rng.integers(2, 30)), 2)) * 3.0
        p = line[0].copy() if rng.random() < 0.05 else rng.normal(size=2) * 3.0
        assert point_to_polyline_distance(p, line) == _numpy_distance(p, line)
