"""Regenerate the built-in tracks: ``python models/tracks/generate.py``.

Each track is described once here as a list of wall rectangles and a centerline; this
script writes ``NAME.xml`` (a MuJoCo world following the track contract: floor in geom
group 1, static walls in group 0 with contype 1 / conaffinity 3) and ``NAME.csv`` (the
centerline in the f1tenth_racetracks format, with the free width to each side measured
by casting the centerline normals against the walls). The files are committed; the test
suite checks that they match what this script produces, so edit the geometry here.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

WALL_HEIGHT = 0.3  # m: above the lidar (~0.12 m) and the car's roof, like hallway baseboards
WALL_THICKNESS = 0.1  # m
SPACING = 0.1  # m between centerline points


@dataclass(frozen=True)
class Rect:
    """An axis-aligned static geom seen from above: a box, or a cylinder (radius = hx)."""

    name: str
    x0: float
    y0: float
    x1: float
    y1: float
    shape: str = "box"
    comment: str = ""
    yaw: float = 0.0  # rad about the centre (boxes only): the walls of curved tracks

    @property
    def center(self) -> tuple[float, float]:
        return 0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1)

    @property
    def half(self) -> tuple[float, float]:
        return 0.5 * (self.x1 - self.x0), 0.5 * (self.y1 - self.y0)


@dataclass(frozen=True)
class TrackSpec:
    name: str
    purpose: str
    walls: list[Rect]
    centerline: np.ndarray  # (N, 2)
    closed: bool


def _enclosure(x0: float, y0: float, x1: float, y1: float, t: float = WALL_THICKNESS) -> list[Rect]:
    """Four walls whose inner faces are the rectangle [x0, x1] x [y0, y1]; the long
    south/north walls run over the corners so no gap is left for a beam to escape."""
    return [
        Rect("wall_south", x0 - t, y0 - t, x1 + t, y0),
        Rect("wall_north", x0 - t, y1, x1 + t, y1 + t),
        Rect("wall_west", x0 - t, y0, x0, y1),
        Rect("wall_east", x1, y0, x1 + t, y1),
    ]


def _line(a: tuple[float, float], b: tuple[float, float]) -> np.ndarray:
    """Points from a (included) towards b (excluded), about SPACING apart."""
    n = max(1, round(math.dist(a, b) / SPACING))
    t = np.arange(n) / n
    return np.asarray(a) + t[:, None] * (np.asarray(b) - np.asarray(a))


def _arc(c: tuple[float, float], r: float, a0: float, a1: float) -> np.ndarray:
    n = max(1, round(abs(a1 - a0) * r / SPACING))
    ang = a0 + (a1 - a0) * np.arange(n) / n
    return np.column_stack((c[0] + r * np.cos(ang), c[1] + r * np.sin(ang)))


def corridor_5x2() -> TrackSpec:
    walls = _enclosure(0.0, -1.0, 5.0, 1.0)
    xs = np.linspace(0.5, 4.5, 41)
    return TrackSpec(
        "corridor_5x2",
        "The paper's second experiment: a closed 5 m x 2 m corridor (inner faces x 0..5, "
        "y -1..1) for large translations, rotations up to 90 deg (the car then faces a "
        "wall 1 m away) and tight-corner entrapment. Open centerline x 0.5..4.5 on y = 0.",
        walls,
        np.column_stack((xs, np.zeros_like(xs))),
        closed=False,
    )


def straightaway() -> TrackSpec:
    # Inner half-width 3.5 m: a 2.75 m lateral teleport plus the car's 0.155 m half width
    # still leaves 0.595 m (>= 0.4 m) to the wall. Closed ends keep the car inside.
    walls = _enclosure(-2.0, -3.5, 42.0, 3.5)
    xs = np.linspace(0.0, 40.0, 201)
    return TrackSpec(
        "straightaway",
        "The paper's first experiment: a 40 m straight hallway, 7 m wide (inner faces "
        "y -3.5..3.5, x -2..42), for lateral teleports of 2.25-2.75 m at 1 m/s. "
        "Open centerline x 0..40 on y = 0.",
        walls,
        np.column_stack((xs, np.zeros_like(xs))),
        closed=False,
    )


def indoor_loop() -> TrackSpec:
    # A building-corridor loop around a solid core: outer inner faces x 0..24, y 0..12.
    # Hallways: south 2.0 m, east 2.0 m, north 2.4 m (the cluttered one), west 1.8 m.
    core = Rect("wall_core", 1.8, 2.0, 22.0, 9.6, comment="solid building core")
    clutter = [
        # Boxes against alternating walls of the north hallway (y 9.6..12, centerline
        # y = 10.8): each leaves >= 1.7 m of hallway and >= 0.45 m to the centerline.
        Rect("clutter_box_1", 18.0, 11.3, 18.8, 12.0, comment="crate on the north wall"),
        Rect("clutter_box_2", 14.5, 9.6, 15.1, 10.2, comment="cabinet on the core wall"),
        Rect("clutter_box_3", 11.0, 11.25, 12.0, 12.0, comment="cart on the north wall"),
        Rect("clutter_box_4", 7.5, 9.6, 8.1, 10.3, comment="box on the core wall"),
        Rect("clutter_bin_1", 4.3, 11.4, 4.7, 11.8, shape="cylinder", comment="bin, r 0.2"),
    ]
    walls = [*_enclosure(0.0, 0.0, 24.0, 12.0), core, *clutter]
    xl, xr, yb, yt, r = 0.9, 23.0, 1.0, 10.8, 1.0  # hallway middles; turn radius 1 m
    pieces = [
        _line((3.0, yb), (xr - r, yb)),
        _arc((xr - r, yb + r), r, -0.5 * math.pi, 0.0),
        _line((xr, yb + r), (xr, yt - r)),
        _arc((xr - r, yt - r), r, 0.0, 0.5 * math.pi),
        _line((xr - r, yt), (xl + r, yt)),
        _arc((xl + r, yt - r), r, 0.5 * math.pi, math.pi),
        _line((xl, yt - r), (xl, yb + r)),
        _arc((xl + r, yb + r), r, math.pi, 1.5 * math.pi),
        _line((xl + r, yb), (3.0, yb)),
    ]
    return TrackSpec(
        "indoor_loop",
        "The paper's hardware course: a hallway loop around a solid core (outer inner "
        "faces x 0..24, y 0..12) with 20 m straightaways, four tight 90 deg turns around "
        "sharp inner corners (centerline radius 1 m), hallways 1.8-2.4 m wide and a north "
        "hallway cluttered with four boxes and a bin. Closed CCW centerline (left = inside).",
        walls,
        np.vstack(pieces),
        closed=True,
    )


# Control points of the race circuit (m): a 25 m main straight, a 3 m-radius hairpin, an
# S-bend through the infield and a long sweeping left-hander back to the straight.
RACE_POINTS = ((0.0, 0.0), (12.0, 0.0), (24.0, 0.0), (31.0, 0.8), (34.5, 4.0), (33.0, 8.5),
               (28.0, 10.0), (24.0, 9.0), (20.0, 10.5), (15.0, 13.0), (11.0, 18.0),
               (5.0, 21.0), (-2.0, 20.0), (-7.0, 16.0), (-9.0, 10.0), (-8.0, 5.0), (-5.0, 1.2))
RACE_WIDTH = 3.5  # m between the walls' inner faces
RACE_SAGITTA = 0.02  # m: a straight wall piece departs at most this far from the curve


def _periodic_spline(points: tuple[tuple[float, float], ...], spacing: float) -> np.ndarray:
    """A closed C2 curve through ``points`` (periodic cubic spline in chord length),
    resampled every ~``spacing`` m of arc length."""
    from scipy.interpolate import CubicSpline

    q = np.vstack((points, points[:1]))
    d = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(q, axis=0).T))))
    spline = CubicSpline(d, q, bc_type="periodic")
    u = np.linspace(0.0, d[-1], 40001)
    xy = spline(u)
    s = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))))
    n = round(s[-1] / spacing)
    return spline(np.interp(np.arange(n) * s[-1] / n, s, u))


def _wall_pieces(curve: np.ndarray, name: str) -> list[Rect]:
    """Oriented boxes along a closed curve (the wall's inner face), each piece as long as
    keeps the curve within RACE_SAGITTA of it, overlapping at the joints."""
    seg = np.roll(curve, -1, axis=0) - curve
    head = np.arctan2(seg[:, 1], seg[:, 0])
    turn = np.abs((np.roll(head, -1) - head + math.pi) % (2 * math.pi) - math.pi)
    kappa = turn / np.maximum(np.hypot(*seg.T), 1e-9)
    walls, i, n = [], 0, len(curve)
    while i < n:
        j, length = i, 0.0
        while j < i + n // 4:  # grow the piece while the sagitta allows
            nxt = float(np.hypot(*seg[j % n]))
            k = float(kappa[i % n:j % n + 1].max()) if j % n >= i % n else float(kappa.max())
            if length > 0 and (length + nxt) ** 2 * k / 8.0 > RACE_SAGITTA:
                break
            length += nxt
            j += 1
        a, b = curve[i % n], curve[j % n]
        c, ab = 0.5 * (a + b), b - a
        yaw = math.atan2(ab[1], ab[0])
        normal = np.array([-math.sin(yaw), math.cos(yaw)])  # left of the piece
        c = c - 0.5 * WALL_THICKNESS * normal  # the box lies right of the face
        hx = 0.5 * float(np.hypot(*ab)) + 0.5 * WALL_THICKNESS
        hy = 0.5 * WALL_THICKNESS
        walls.append(Rect(f"{name}_{len(walls):03d}", c[0] - hx, c[1] - hy, c[0] + hx,
                          c[1] + hy, yaw=yaw))
        i = j
    return walls


def race_circuit() -> TrackSpec:
    line = _periodic_spline(RACE_POINTS, SPACING)
    seg = np.roll(line, -1, axis=0) - line
    left = np.column_stack((-seg[:, 1], seg[:, 0])) / np.hypot(*seg.T)[:, None]
    half = 0.5 * RACE_WIDTH
    # The outer wall runs counter-clockwise with the track on its left, the inner one
    # clockwise: each piece's box sits on the side away from the track.
    outer = line - half * left
    inner = (line + half * left)[::-1]
    walls = _wall_pieces(outer, "wall_outer") + _wall_pieces(inner, "wall_inner")
    return TrackSpec(
        "race_circuit",
        "A race-like closed circuit for racing speeds: ~109 m, 3.5 m wide, a 25 m main "
        "straight, a 3 m-radius hairpin, an S-bend and a long sweeping left-hander; walls "
        "are oriented boxes along the offset curves. Closed CCW centerline (left = inside).",
        walls,
        line,
        closed=True,
    )


SPECS = (corridor_5x2, straightaway, indoor_loop, race_circuit)


def _ray_to_walls(p: np.ndarray, d: np.ndarray, walls: list[Rect]) -> float:
    """Distance from p along unit d to the first wall (slab test; cylinders as circles)."""
    best = math.inf
    for w in walls:
        if w.shape == "cylinder":
            c = np.asarray(w.center)
            rad = w.half[0]
            oc = p - c
            b = float(oc @ d)
            disc = b * b - (float(oc @ oc) - rad * rad)
            if disc >= 0.0:
                t = -b - math.sqrt(disc)
                if t >= 0.0:
                    best = min(best, t)
            continue
        lo = np.array([w.x0, w.y0])
        hi = np.array([w.x1, w.y1])
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = (lo - p) / d
            t1 = (hi - p) / d
        tmin = np.nanmax(np.minimum(t0, t1))
        tmax = np.nanmin(np.maximum(t0, t1))
        if tmax >= max(tmin, 0.0):
            best = min(best, max(float(tmin), 0.0))
    return best


def _ray_to_oriented(p: np.ndarray, d: np.ndarray, walls: list[Rect]) -> float:
    """``_ray_to_walls`` for boxes with a yaw, all boxes at once (slab test in each box's
    frame)."""
    c = np.array([w.center for w in walls])
    h = np.array([w.half for w in walls])
    yaw = np.array([w.yaw for w in walls])
    cos, sin = np.cos(yaw), np.sin(yaw)
    rel = p - c
    lp = np.column_stack((cos * rel[:, 0] + sin * rel[:, 1], -sin * rel[:, 0] + cos * rel[:, 1]))
    ld = np.column_stack((cos * d[0] + sin * d[1], -sin * d[0] + cos * d[1]))
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (-h - lp) / ld
        t1 = (h - lp) / ld
    tmin = np.nanmax(np.minimum(t0, t1), axis=1)
    tmax = np.nanmin(np.maximum(t0, t1), axis=1)
    hit = tmax >= np.maximum(tmin, 0.0)
    return float(np.maximum(tmin[hit], 0.0).min()) if hit.any() else math.inf


def centerline_rows(spec: TrackSpec) -> np.ndarray:
    pts = spec.centerline
    nxt = np.roll(pts, -1, axis=0) if spec.closed else np.vstack((pts[1:], 2 * pts[-1] - pts[-2]))
    heading = np.arctan2(nxt[:, 1] - pts[:, 1], nxt[:, 0] - pts[:, 0])
    rows = []
    for (x, y), h in zip(pts, heading, strict=True):
        left = np.array([-math.sin(h), math.cos(h)])
        p = np.array([x, y])
        ray = _ray_to_oriented if any(w.yaw for w in spec.walls) else _ray_to_walls
        rows.append((x, y, ray(p, -left, spec.walls), ray(p, left, spec.walls)))
    return np.asarray(rows)


def _f(v: float) -> str:
    return f"{v:.4f}".rstrip("0").rstrip(".") if v != 0 else "0"


def track_xml(spec: TrackSpec) -> str:
    xs = [w.x0 for w in spec.walls] + [w.x1 for w in spec.walls]
    ys = [w.y0 for w in spec.walls] + [w.y1 for w in spec.walls]
    cx, cy = 0.5 * (min(xs) + max(xs)), 0.5 * (min(ys) + max(ys))
    hx, hy = 0.5 * (max(xs) - min(xs)) + 1.0, 0.5 * (max(ys) - min(ys)) + 1.0
    hz = 0.5 * WALL_HEIGHT
    lines = [
        f'<mujoco model="{spec.name}">',
        "  <!-- Generated by models/tracks/generate.py; edit the geometry there. -->",
        f"  <!-- {spec.purpose} -->",
        "  <!-- Track contract: floor in geom group 1; static walls (wall_*, clutter_*) in",
        "       group 0, contype 1 / conaffinity 3 so they collide with the car's geoms",
        "       (contype 2 / conaffinity 1); walls 0.3 m tall, 0.1 m thick. -->",
        '  <compiler angle="radian"/>',
        "  <asset>",
        '    <texture name="floor_tex" type="2d" builtin="checker" rgb1="0.55 0.55 0.55"'
        ' rgb2="0.48 0.48 0.48" width="64" height="64"/>',
        '    <material name="floor_mat" texture="floor_tex" texrepeat="1 1" texuniform="true"/>',
        '    <material name="wall_mat" rgba="0.82 0.80 0.74 1"/>',
        '    <material name="clutter_mat" rgba="0.70 0.45 0.20 1"/>',
        "  </asset>",
        "  <worldbody>",
        '    <light name="sun" directional="true" pos="0 0 10" dir="0 0 -1"/>',
        f'    <geom name="floor" type="plane" pos="{_f(cx)} {_f(cy)} 0"'
        f' size="{_f(hx)} {_f(hy)} 0.05" group="1" contype="1" conaffinity="3"'
        ' friction="1 0.005 0.0001" material="floor_mat"/>',
    ]
    for w in spec.walls:
        (wx, wy), (whx, why) = w.center, w.half
        mat = "clutter_mat" if w.name.startswith("clutter_") else "wall_mat"
        if w.comment:
            lines.append(f"    <!-- {w.comment} -->")
        if w.shape == "cylinder":
            geom = (f'type="cylinder" pos="{_f(wx)} {_f(wy)} {_f(hz)}"'
                    f' size="{_f(whx)} {_f(hz)}"')
        else:
            geom = (f'type="box" pos="{_f(wx)} {_f(wy)} {_f(hz)}"'
                    f' size="{_f(whx)} {_f(why)} {_f(hz)}"')
            if w.yaw:
                geom += f' euler="0 0 {_f(w.yaw)}"'
        lines.append(f'    <geom name="{w.name}" {geom} group="0" contype="1" conaffinity="3"'
                     f' material="{mat}"/>')
    lines += ["  </worldbody>", "</mujoco>", ""]
    return "\n".join(lines)


def centerline_csv(spec: TrackSpec) -> str:
    rows = centerline_rows(spec)
    out = ["# x_m, y_m, w_tr_right_m, w_tr_left_m"]
    out += [",".join(f"{v:.4f}" for v in row) for row in rows]
    return "\n".join(out) + "\n"


def render_all() -> dict[str, str]:
    """File name -> contents of every built-in track file."""
    files = {}
    for make in SPECS:
        spec = make()
        files[f"{spec.name}.xml"] = track_xml(spec)
        files[f"{spec.name}.csv"] = centerline_csv(spec)
    return files


def main(out_dir: Path) -> None:
    for name, text in render_all().items():
        (out_dir / name).write_text(text)
        print(f"wrote {out_dir / name}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent)
