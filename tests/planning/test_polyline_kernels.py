"""The compiled polyline kernels give the numpy expressions' results bit for bit."""

from __future__ import annotations

import numpy as np

from sbamp_twin.centerline import Centerline
from sbamp_twin.messages import wrap_angle
from sbamp_twin.metrics import point_to_polyline_distance
from sbamp_twin.planning.config import WaypointConfig
from sbamp_twin.planning.next_waypoint import NextWaypointSelector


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


def _numpy_locate(sel: NextWaypointSelector, xy: np.ndarray, theta: float) -> tuple[float, bool]:
    """NextWaypointSelector._localize as numpy expressions (the former implementation)."""
    cfg, cl = sel.config, sel.centerline

    def arc_diff(s_from, s_to):
        d = np.asarray(s_to) - np.asarray(s_from)
        if cl.closed:
            d = (d + 0.5 * cl.length) % cl.length - 0.5 * cl.length
        return d

    len2 = np.maximum(sel._len**2, 1e-12)
    t = np.clip(np.einsum("ij,ij->i", xy - sel._a, sel._seg) / len2, 0.0, 1.0)
    dist = np.linalg.norm(xy - (sel._a + t[:, None] * sel._seg), axis=1)
    s_foot = sel._s0 + t * sel._len
    i = None
    if (sel._last_s is not None and sel._last_xy is not None
            and float(np.linalg.norm(xy - sel._last_xy)) <= cfg.relocalize_distance_m):
        window = np.abs(arc_diff(sel._last_s, s_foot)) <= cfg.track_window_m
        i = int(np.argmin(np.where(window, dist, np.inf))) if window.any() else None
    ambiguous = False
    if i is None:
        i = int(np.argmin(dist))
        close = dist <= dist[i] + cfg.ambiguity_margin_m
        apart = np.abs(arc_diff(s_foot[i], s_foot)) > cfg.ambiguity_separation_m
        ambiguous = bool(np.any(close & apart))
    if abs(wrap_angle(theta - float(sel._heading[i]))) > cfg.heading_ambiguity_rad:
        ambiguous = True
    return float(s_foot[i]), ambiguous


def test_waypoint_localisation_matches_the_numpy_expressions_exactly():
    rng = np.random.default_rng(13)
    for closed in (True, False):
        cl = _wiggly(rng, closed)
        for cfg in (WaypointConfig(), WaypointConfig(track_window_m=0.3, ambiguity_margin_m=4.0,
                                                     ambiguity_separation_m=1.0)):
            sel = NextWaypointSelector(cl, cfg)
            p = cl.points[0].copy()
            for _ in range(1500):
                p = p + rng.normal(0.0, 0.4, 2)  # tracking, with a jump now and then
                if rng.random() < 0.05:
                    p = rng.uniform(cl.points.min(0) - 2.0, cl.points.max(0) + 2.0)
                theta = float(rng.uniform(-4.0, 4.0))
                expected = _numpy_locate(sel, p, theta)
                assert sel._localize(p, theta) == expected
                sel._last_s, sel._last_xy = expected[0], p
