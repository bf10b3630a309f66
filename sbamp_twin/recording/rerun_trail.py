"""The path the car drove, for the map: thinned, in pieces, broken where the car jumped.

A piece holds at most ``PIECE`` points and is re-sent (as its own entity) while it grows, so
the trail costs O(run length) bytes, not O(length^2) as one ever-growing strip would; a
continued piece starts at the previous piece's last point. A step much longer than driving
allows (a teleport) starts a new piece without a segment across the jump.

``Trail`` builds the pieces in the run's thread; ``TrailSender`` (on the writer's side, see
``rerun_writer``) keeps a copy of the points, extended by what each batch adds, and sends
the queued rows.
"""

from __future__ import annotations

import functools
import struct
from array import array
from collections import defaultdict

import numpy as np
import rerun as rr

from sbamp_twin.recording.rerun_convert import ragged_strips
from sbamp_twin.recording.rerun_send import send_rows
from sbamp_twin.recording.rerun_style import COLOR, RADIUS, Z_TRAIL

TrailRow = tuple[float, int, int, int, int]  # sim time, step, piece, start, end
_POINT = struct.Struct("=3d").pack  # x, y, z as float64 bytes


@functools.cache
def _style() -> rr.LineStrips3D:
    return rr.LineStrips3D.from_fields(radii=RADIUS["trail"], colors=COLOR["trail"])


class Trail:
    EVERY = 10  # truth samples per trail point (10 Hz at 100 Hz truth)
    PIECE = 64  # points per trail entity (a full piece is never sent again)
    JUMP_M = 0.25  # a step this much longer than driving allows breaks the trail

    def __init__(self) -> None:
        self.points = array("d")  # x, y, z of every trail point (float64, 3 per point)
        self.pieces: list[list[int]] = []  # [start, end) into ``points``
        self._sent: list[int] = []  # end index last queued, per piece
        self._rows: list[TrailRow] = []
        self._taken = 0  # points handed over by ``take``
        self._settled = 0  # pieces before this one are final and queued
        self._last: tuple[float, float, float] | None = None  # t, x, y
        self._n = 0

    def add(self, t: float, x: float, y: float, speed: float) -> None:
        """One truth sample: extend the trail, or break it where the car jumped."""
        last, self._last = self._last, (t, x, y)
        jumped = False
        if last is not None:  # (100 Hz: squared distances, no call)
            v = abs(speed)
            reach = self.JUMP_M + 2.0 * (v if v > 1.0 else 1.0) * (t - last[0])
            dx, dy = x - last[1], y - last[2]
            jumped = reach < 0.0 or dx * dx + dy * dy > reach * reach
        keep = self._n % self.EVERY == 0
        self._n += 1
        if not (keep or jumped):
            return
        n = len(self.points) // 3
        if jumped or not self.pieces:
            self.pieces.append([n, n])
            self._sent.append(0)
        elif self.pieces[-1][1] - self.pieces[-1][0] >= self.PIECE:
            end = self.pieces[-1][1]  # continue from the last point of the full piece
            self.pieces.append([end - 1, end])
            self._sent.append(0)
        self.points.frombytes(_POINT(x, y, Z_TRAIL))
        self.pieces[-1][1] = n + 1

    def queue(self, t: float, step: int) -> int:
        """Queue a row for every piece grown since it was last queued; returns how many."""
        n = 0
        # only the last piece grows: the earlier ones were queued whole the last time
        for i in range(self._settled, len(self.pieces)):
            s, e = self.pieces[i]
            if e - s >= 2 and e != self._sent[i]:
                self._rows.append((t, step, i, s, e))
                self._sent[i] = e
                n += 1
        self._settled = max(0, len(self.pieces) - 1)
        return n

    def take(self) -> tuple[list[TrailRow], bytes]:
        """The rows queued and the points added (x, y, z float64 bytes) since the last
        take, for ``TrailSender.send``."""
        rows, self._rows = self._rows, []
        n = len(self.points)
        new, self._taken = self.points[self._taken:n].tobytes(), n
        return rows, new


class TrailSender:
    """The trail's rows to ``map/trail/NNNN`` entities, one per piece."""

    def __init__(self) -> None:
        self.points = array("d")  # a copy of ``Trail.points``, grown batch by batch
        self._styled = 0  # pieces whose static style is logged

    def send(self, rec: rr.RecordingStream, rows: list[TrailRow], new_points: bytes) -> None:
        """Send ``rows`` (from ``Trail.take``, with the points it added)."""
        self.points.frombytes(new_points)
        if not rows:
            return
        # a view: ragged_strips makes float32 copies of the rows' points alone (converting
        # the whole trail at every send grew with the run)
        points = np.frombuffer(self.points, dtype=np.float64).reshape(-1, 3)
        by_piece: dict[int, list[TrailRow]] = defaultdict(list)
        for row in rows:
            by_piece[row[2]].append(row)
        for piece, prow in by_piece.items():
            entity = f"map/trail/{piece:04d}"
            if piece >= self._styled:  # a new piece: its look, once
                self._styled = piece + 1
                rec.log(entity, _style(), static=True)
            cols = rr.LineStrips3D.columns(
                strips=ragged_strips([points[s:e] for _, _, _, s, e in prow]))
            send_rows(rec, entity, np.asarray(prow, dtype=np.float64), cols)


__all__ = ["Trail", "TrailRow", "TrailSender"]
