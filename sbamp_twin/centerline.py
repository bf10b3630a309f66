"""Track centerlines in the f1tenth_racetracks CSV format.

``# x_m, y_m, w_tr_right_m, w_tr_left_m``: one row per centerline point, with the free
width to the right and to the left of the line. The simulator, the planner, the metrics and
the car all share this one reader (projection runs in a compiled kernel, loaded on first use).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path as FsPath

import numpy as np
from numpy.typing import NDArray

from sbamp_twin.centerline_csv import read_centerline_csv
from sbamp_twin.errors import TrackError
from sbamp_twin.messages import FloatArray
from sbamp_twin.planning.polyline_kernels import project_near, project_on

# (points (N, 2), unit left normals (N, 2)) -> free width to the right and to the left (N,)
WidthsFn = Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]]


@dataclass(frozen=True)
class Centerline:
    """A polyline along the track with its free widths.

    ``closed`` loops wrap: index ``n`` is index ``0`` again and arc length is periodic.
    """

    points: FloatArray  # (N, 2)
    w_right: FloatArray  # (N,)
    w_left: FloatArray  # (N,)
    closed: bool
    # Derived in __post_init__ (not arguments, not compared).
    _seg_len: FloatArray = field(init=False, repr=False, compare=False)  # (M,) segment lengths
    _s: FloatArray = field(init=False, repr=False, compare=False)  # (M + 1,) arc length at vertices
    _a: FloatArray = field(init=False, repr=False, compare=False)  # (M, 2) segment starts
    _seg: FloatArray = field(init=False, repr=False, compare=False)  # (M, 2) segment vectors
    _all: NDArray[np.intp] = field(init=False, repr=False, compare=False)  # 0..M-1
    _wl: FloatArray = field(init=False, repr=False, compare=False)  # w_left, contiguous float64
    _wr: FloatArray = field(init=False, repr=False, compare=False)  # w_right, contiguous float64

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
            raise TrackError(f"a centerline needs at least 2 points of (x, y), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise TrackError("centerline points must be finite")
        object.__setattr__(self, "points", pts)
        seg = self._segments()
        lengths = np.linalg.norm(seg, axis=1)
        object.__setattr__(self, "_seg_len", lengths)
        object.__setattr__(self, "_s", np.concatenate(([0.0], np.cumsum(lengths))))
        # Projection inputs, computed once (project() runs at odometry rate).
        object.__setattr__(self, "_a", np.ascontiguousarray(pts if self.closed else pts[:-1]))
        object.__setattr__(self, "_seg", np.ascontiguousarray(seg))
        object.__setattr__(self, "_all", np.arange(len(self._a)))
        # contiguous float64 copies for the compiled kernel (one signature, compiled at install)
        object.__setattr__(self, "_wl", np.ascontiguousarray(self.w_left, dtype=np.float64))
        object.__setattr__(self, "_wr", np.ascontiguousarray(self.w_right, dtype=np.float64))

    # -- construction -------------------------------------------------------------------
    @classmethod
    def from_csv(cls, path: str | FsPath, closed: bool | None = None,
                 measure_widths: WidthsFn | None = None) -> Centerline:
        """Read a centerline CSV (f1tenth_racetracks' layout, or another tool's: see
        ``centerline_csv``).

        ``closed=None`` infers a loop when the file repeats its first point at the end, or
        when the last point lies within 1.5x the median point spacing of the first (the
        racetracks files do not repeat the first point). A file without width columns
        gets its widths from ``measure_widths(points, left_normals) -> (right, left)``
        when given (the track's walls), else 1 m either side.
        """
        path = FsPath(path)
        if not path.is_file():
            raise TrackError(f"centerline file not found: {path}")
        rows = read_centerline_csv(path)
        pts = rows.points
        n = pts.shape[0]
        if n < 2:
            raise TrackError(f"{path}: a centerline needs at least 2 distinct points, got {n}")
        if closed is None:
            spacing = np.median(np.linalg.norm(np.diff(pts, axis=0), axis=1))
            closed = rows.repeated or bool(
                n > 2 and np.linalg.norm(pts[-1] - pts[0]) <= 1.5 * spacing)
        line = cls(pts, rows.w_right, rows.w_left, closed)
        if rows.has_widths or measure_widths is None:
            return line
        heading = line.headings()
        w_r, w_l = measure_widths(pts, np.column_stack((-np.sin(heading), np.cos(heading))))
        return cls(pts, np.asarray(w_r, np.float64), np.asarray(w_l, np.float64), closed)

    def to_csv(self, path: str | FsPath) -> None:
        rows = np.column_stack((self.points, self.w_right, self.w_left))
        np.savetxt(path, rows, delimiter=",", fmt="%.4f",
                   header="x_m, y_m, w_tr_right_m, w_tr_left_m", comments="# ")

    # -- geometry -----------------------------------------------------------------------
    def __len__(self) -> int:
        return int(self.points.shape[0])

    def _segments(self) -> FloatArray:
        nxt = np.roll(self.points, -1, axis=0) if self.closed else self.points[1:]
        return nxt - (self.points if self.closed else self.points[:-1])

    @property
    def length(self) -> float:
        """Total arc length (including the closing segment of a loop)."""
        return float(self._s[-1])

    @property
    def arc_length(self) -> FloatArray:
        """Arc length at each point, (N,)."""
        return self._s[: len(self)]

    def headings(self) -> FloatArray:
        """Direction of travel at each point, (N,)."""
        seg = self._segments()
        if not self.closed:
            seg = np.vstack((seg, seg[-1:]))
        return np.arctan2(seg[:, 1], seg[:, 0])

    def wrap_index(self, index: int) -> int:
        n = len(self)
        return index % n if self.closed else int(np.clip(index, 0, n - 1))

    def project(self, xy: FloatArray, hint: int | None = None,
                window: int = 30) -> tuple[float, float, int]:
        """Project a point onto the polyline.

        Returns ``(s, lateral, segment_index)``: arc length of the foot point, signed
        lateral offset (left of the direction of travel positive) and the segment index.
        With ``hint`` (the segment index of a previous projection) only ``window``
        segments either side are searched first; unless the foot point lies inside that
        window and the point within the track's width there (else the car was teleported,
        say), the whole line is searched.
        """
        # The compiled kernels do the numpy arithmetic of the original expressions
        # (bit-identical); with a hint, window and fallback are one call.
        p = np.asarray(xy, dtype=np.float64).reshape(2)
        px, py = float(p[0]), float(p[1])
        n = len(self._a)
        if hint is not None and 2 * window + 1 < n:
            if not self.closed and not -window <= hint < n + window:
                raise ValueError(f"projection hint {hint} is off the centerline ({n} segments)")
            return project_near(px, py, self._a, self._seg, self._s, self._wl, self._wr,
                                int(hint), window, self.closed)
        return project_on(px, py, self._a, self._seg, self._s, self._all)

    def point_at(self, s: float) -> FloatArray:
        """The point at arc length ``s`` (wrapped on loops, clamped on open lines)."""
        total = self.length
        s = s % total if self.closed else float(np.clip(s, 0.0, total))
        arc: FloatArray = self._s
        i = int(np.searchsorted(arc, s, side="right")) - 1
        i = min(max(i, 0), len(self._seg_len) - 1)
        a = self.points[i]
        b = self.points[(i + 1) % len(self)]
        seg_len = self._seg_len[i]
        t = 0.0 if seg_len <= 0 else (s - self._s[i]) / seg_len
        return a + t * (b - a)

    def progress(self, s_from: float, s_to: float) -> float:
        """Signed arc length travelled from ``s_from`` to ``s_to`` (shortest way on loops)."""
        d = s_to - s_from
        if self.closed:
            total = self.length
            d = (d + 0.5 * total) % total - 0.5 * total
        return float(d)
