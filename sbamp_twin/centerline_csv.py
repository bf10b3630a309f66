"""Reading centerline CSVs as other tools write them.

The f1tenth_racetracks layout is ``# x_m, y_m, w_tr_right_m, w_tr_left_m``, but files met
in the wild differ: a header without ``#`` (pandas, TUM's tools), columns named in
another order (``s_m; x_m; y_m; ...`` race lines), semicolons, tabs or spaces between
fields, a UTF-8 byte-order mark (Windows editors), CRLF ends, blank lines, a trailing
comma, the first point repeated at the end, a point written twice. This reader takes all
of them; anything it cannot read is one line naming the file, the line and the reason.

Columns are found by name when a header names them (``x``/``x_m``, ``y``/``y_m``, and
``w_tr_right_m``/``w_right``... for the widths); without names, by position:
x, y, right width, left width. A file without widths (a race line, logged waypoints) says
so (``has_widths``): the track then measures them from its walls.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sbamp_twin.errors import TrackError
from sbamp_twin.messages import FloatArray

DEFAULT_HALF_WIDTH_M = 1.0  # free width either side when the file has no widths
_FIELD_SPLIT = re.compile(r"\s*[,;]\s*|\s+")
_X_NAMES = {"x", "x_m", "x_ref_m", "pos_x", "x_pos"}
_Y_NAMES = {"y", "y_m", "y_ref_m", "pos_y", "y_pos"}
_RIGHT_NAMES = {"w_tr_right_m", "w_tr_right", "w_right", "w_right_m", "width_right",
                "width_right_m", "right_width", "w_r", "wr", "d_right", "right"}
_LEFT_NAMES = {"w_tr_left_m", "w_tr_left", "w_left", "w_left_m", "width_left",
               "width_left_m", "left_width", "w_l", "wl", "d_left", "left"}
LAYOUT = "x_m, y_m, w_tr_right_m, w_tr_left_m"


def _fields(text: str) -> list[str]:
    fields = _FIELD_SPLIT.split(text.strip())
    while fields and fields[-1] == "":  # a trailing comma
        fields.pop()
    return fields


def _columns(header: list[str]) -> tuple[int, int, int | None, int | None] | None:
    """(x, y, right, left) column indices named by a header, or None if it names no x/y."""
    names = [h.strip().strip("\"'").lower() for h in header]

    def find(options: set[str]) -> int | None:
        return next((i for i, n in enumerate(names) if n in options), None)

    x, y = find(_X_NAMES), find(_Y_NAMES)
    if x is None or y is None:
        return None
    return x, y, find(_RIGHT_NAMES), find(_LEFT_NAMES)


def _number(text: str, path: Path, line: int, what: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise TrackError(f"{path}: line {line}: {what} {text!r} is not a number "
                         f"(a centerline CSV has {LAYOUT})") from None


@dataclass(frozen=True)
class CenterlineRows:
    """What a centerline CSV holds (consecutive repeated points dropped)."""

    points: FloatArray  # (N, 2)
    w_right: FloatArray  # (N,), DEFAULT_HALF_WIDTH_M where the file has no widths
    w_left: FloatArray  # (N,)
    repeated: bool  # the first point is repeated at the end (a loop)
    has_widths: bool  # the file gives the widths (else they are the default)


def read_centerline_csv(path: Path) -> CenterlineRows:
    """The rows of a centerline CSV, checked (one-line errors naming the line)."""
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise TrackError(f"{path}: not UTF-8 text (byte {exc.start}): not a centerline "
                         "CSV") from None
    except OSError as exc:
        raise TrackError(f"{path}: cannot read ({exc.strerror or exc})") from None
    columns: tuple[int, int, int | None, int | None] | None = None
    rows: list[tuple[int, list[str]]] = []  # (line number, fields)
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            if not rows:  # the last comment naming x and y before the data is the header
                columns = _columns(_fields(line.lstrip("#"))) or columns
            continue
        fields = _fields(line)
        if not rows and columns is None and not _numeric(fields[0]):
            columns = _columns(fields)
            if columns is None:
                raise TrackError(f"{path}: line {number}: header {line[:60]!r} names no x "
                                 f"and y columns (a centerline CSV has {LAYOUT})")
            continue
        rows.append((number, fields))
    if not rows:
        raise TrackError(f"{path}: no data rows (a centerline CSV has {LAYOUT})")
    x_col, y_col, r_col, l_col = columns if columns is not None else (0, 1, 2, 3)
    width = len(rows[0][1])
    need = max(x_col, y_col) + 1
    if width < need:
        raise TrackError(f"{path}: line {rows[0][0]}: {width} field(s), a centerline needs "
                         f"x and y ({LAYOUT})")
    if columns is None:  # by position: widths only if present
        r_col = 2 if width > 2 else None
        l_col = 3 if width > 3 else None
    out = np.empty((len(rows), 4))
    for k, (number, fields) in enumerate(rows):
        if len(fields) != width:
            raise TrackError(f"{path}: line {number}: {len(fields)} field(s), but line "
                             f"{rows[0][0]} has {width}")
        x = _number(fields[x_col], path, number, "x")
        y = _number(fields[y_col], path, number, "y")
        if not (math.isfinite(x) and math.isfinite(y)):
            raise TrackError(f"{path}: line {number}: x and y must be finite, got "
                             f"{fields[x_col]}, {fields[y_col]}")
        wr = DEFAULT_HALF_WIDTH_M if r_col is None else _number(fields[r_col], path, number,
                                                                 "the right width")
        wl = wr if l_col is None else _number(fields[l_col], path, number, "the left width")
        for side, w in (("right", wr), ("left", wl)):
            if not (math.isfinite(w) and w >= 0.0):
                raise TrackError(f"{path}: line {number}: the {side} width must be a finite "
                                 f"number >= 0 m, got {w:g}")
        out[k] = x, y, wr, wl
    # A point written twice in a row is a zero-length segment: keep the first.
    keep = np.ones(len(out), dtype=bool)
    keep[1:] = np.any(out[1:, :2] != out[:-1, :2], axis=1)
    out = out[keep]
    repeated = bool(len(out) > 2 and np.all(out[-1, :2] == out[0, :2]))
    if repeated:
        out = out[:-1]
    return CenterlineRows(out[:, :2].copy(), out[:, 2].copy(), out[:, 3].copy(), repeated,
                          has_widths=r_col is not None)


def _numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


__all__ = ["DEFAULT_HALF_WIDTH_M", "CenterlineRows", "read_centerline_csv"]
