"""What the safety layer checks before it trusts a lidar scan or an odometry message.

A scan is *usable* (it refreshes the watchdog and feeds the map and AEB) only if

1. its header is finite and sane: a finite stamp, ``angle_min``, ``angle_increment``
   (non-zero), ``range_min`` >= 0 and ``range_max`` > ``range_min``, at least one beam,
   a field of view of at most one turn that spans the sector ahead (a single beam, or
   812 beams bunched into a hundredth of a degree by a wrong increment, sees nothing to
   the sides of the path);
2. the header matches the configured lidar (``LidarSpec``: beam count, first angle,
   increment, range limits), when one is configured;
3. enough beams are valid: at least ``min_valid_fraction`` of all beams and of the beams
   in the sector ahead of the car. A valid beam is a reading in [range_min, range_max]
   or one of REP 117's codes (``+inf``: nothing within range, ``-inf``: closer than
   range_min). NaN is not a reading, and a finite value outside the limits is a broken
   one (a driver following REP 117 would have sent +-inf).

Every refusal has a short, stable name (``ScanVerdict.reason``) that the safety layer
counts and reports. Obstacles are extracted even from a scan that fails 3: a reading of
-inf or below range_min is something touching the sensor, and AEB must see it whatever
the other beams say.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

import sbamp_twin.kernel_cache  # noqa: F401  (before the kernels: a wheel ships them compiled)
from sbamp_twin.controllers.config import LidarSpec
from sbamp_twin.messages import Odometry, Scan

_REL_TOL = 1e-4  # relative tolerance of header fields against the configured lidar
_ANGLE_TOL = 1e-4  # rad, tolerance of angle_min


@dataclass(frozen=True)
class ScanVerdict:
    """The result of checking one scan."""

    reason: str | None
    """None if the scan is usable, else why not (e.g. ``too_few_valid_beams``)."""
    detail: str = ""
    """A human-readable line for logs."""
    header_ok: bool = False
    """The header is sane and matches: its obstacles may be trusted even if ``reason``."""

    @property
    def usable(self) -> bool:
        return self.reason is None


def check_header(scan: Scan, spec: LidarSpec | None,
                 front_sector_rad: float | None = None) -> ScanVerdict | None:
    """A refusal for a broken or mismatching header, or None if the header is fine. With
    ``front_sector_rad``, the beams must span that half-angle to each side of ahead."""
    try:  # the usual header: five finite numbers, checked without conversions
        finite = (math.isfinite(scan.stamp) and math.isfinite(scan.angle_min)
                  and math.isfinite(scan.angle_increment) and math.isfinite(scan.range_min)
                  and math.isfinite(scan.range_max))
    except (TypeError, ValueError):  # not a number (a malformed message): named below
        finite = False
    if not finite:
        fields = {"stamp": scan.stamp, "angle_min": scan.angle_min,
                  "angle_increment": scan.angle_increment, "range_min": scan.range_min,
                  "range_max": scan.range_max}
        for name, value in fields.items():
            if not _finite(value):
                return ScanVerdict(f"non_finite_{name}", f"scan {name} is {value!r}")
    n = scan.num_beams
    if n == 0:
        return ScanVerdict("no_beams", "scan has no beams")
    if scan.angle_increment == 0.0 or abs(scan.angle_increment) * (n - 1) > 2.0 * math.pi + 1e-6:
        return ScanVerdict("bad_angle_increment",
                           f"scan angle_increment {scan.angle_increment!r} for {n} beams")
    if not 0.0 <= scan.range_min < scan.range_max:
        return ScanVerdict("bad_range_limits",
                           f"scan range limits [{scan.range_min!r}, {scan.range_max!r}]")
    if spec is not None:
        mismatch = _spec_mismatch(scan, spec)
        if mismatch is not None:
            return mismatch
    if front_sector_rad and not spans_sector(scan.angle_min, scan.angle_increment, n,
                                             front_sector_rad):
        last = scan.angle_min + scan.angle_increment * (n - 1)
        return ScanVerdict("narrow_field_of_view",
                           f"scan beams span {scan.angle_min:.3f}..{last:.3f} rad, not the "
                           f"sector ahead (+-{front_sector_rad:g} rad)")
    return None


def _spec_mismatch(scan: Scan, spec: LidarSpec) -> ScanVerdict | None:
    n = scan.num_beams
    if n != spec.num_beams:
        return ScanVerdict("header_mismatch_num_beams",
                           f"scan has {n} beams, the configured lidar {spec.num_beams}")
    if abs(scan.angle_min - spec.angle_min) > _ANGLE_TOL:
        return ScanVerdict("header_mismatch_angle_min",
                           f"scan angle_min {scan.angle_min:.5f}, configured {spec.angle_min:.5f}")
    for name in ("angle_increment", "range_min", "range_max"):
        got, want = float(getattr(scan, name)), float(getattr(spec, name))
        if abs(got - want) > _REL_TOL * max(abs(want), 1e-3):
            return ScanVerdict(f"header_mismatch_{name}",
                               f"scan {name} {got:.6g}, configured {want:.6g}")
    return None


def spans_sector(angle_min: float, angle_increment: float, n: int, half_angle: float) -> bool:
    """Whether ``n`` beams from ``angle_min`` in steps of ``angle_increment`` span the
    angles within ``half_angle`` of ahead (0 rad, modulo a turn: a lidar may count its
    angles from 0 to 2 pi), give or take one increment at each edge."""
    step = abs(angle_increment)
    last = angle_min + angle_increment * (n - 1)
    lo, hi = min(angle_min, last) - step, max(angle_min, last) + step
    if hi - lo >= 2.0 * math.pi:
        return True
    turns = math.ceil((lo + half_angle) / (2.0 * math.pi))  # the first -half_angle >= lo
    return half_angle + 2.0 * math.pi * turns <= hi


def valid_beams(ranges: NDArray[np.floating], range_min: float,
                range_max: float) -> NDArray[np.bool_]:
    """Beams holding a reading: in [range_min, range_max], or +-inf (REP 117 codes)."""
    r = np.asarray(ranges)
    finite = np.isfinite(r)
    with np.errstate(invalid="ignore"):
        in_range = (r >= range_min) & (r <= range_max)
    return np.isinf(r) | (finite & in_range)


def check_scan(scan: Scan, spec: LidarSpec | None, min_valid_fraction: float,
               front_sector_rad: float) -> ScanVerdict:
    """Whether ``scan`` may be trusted (see the module doc)."""
    bad = check_header(scan, spec, front_sector_rad)
    if bad is not None:
        return bad
    valid = valid_beams(scan.ranges, scan.range_min, scan.range_max)
    ahead = np.abs(scan.angles()) <= front_sector_rad
    return verdict_of_counts(valid.shape[0], int(np.count_nonzero(valid)),
                             int(np.count_nonzero(ahead)),
                             int(np.count_nonzero(valid & ahead)), min_valid_fraction)


def verdict_of_counts(n: int, n_valid: int, n_ahead: int, n_valid_ahead: int,
                      min_valid_fraction: float) -> ScanVerdict:
    """The verdict on a scan with a sane header from its counts of beams: all, valid, in
    the sector ahead, valid in the sector ahead."""
    share = float(n_valid) / n
    if share < min_valid_fraction:
        return ScanVerdict("too_few_valid_beams",
                           f"{share:.0%} of {n} beams valid (< {min_valid_fraction:.0%})",
                           header_ok=True)
    if n_ahead:
        share_ahead = float(n_valid_ahead) / float(n_ahead)
        if share_ahead < min_valid_fraction:
            return ScanVerdict("too_few_valid_beams_ahead",
                               f"{share_ahead:.0%} of the beams ahead valid "
                               f"(< {min_valid_fraction:.0%})", header_ok=True)
    return ScanVerdict(None, header_ok=True)


def weak_limit(ranges: NDArray[np.floating], limit: float) -> float:
    """``limit`` as numpy compares it with ``ranges``: a Python float is cast to the
    array's dtype (NEP 50), so a float32 scan is checked against the float32 limit (an
    integer array is compared in float64)."""
    dtype = np.asarray(ranges).dtype
    return float(dtype.type(limit)) if np.issubdtype(dtype, np.floating) else float(limit)


@nb.njit(cache=True, nogil=True)
def scan_pass(ranges: np.ndarray, valid_lo: float, valid_hi: float, range_min: float,
              range_max: float, ahead: np.ndarray, cos_t: np.ndarray, sin_t: np.ndarray,
              exit_t: np.ndarray, lidar_x: float) -> tuple:
    """One pass over a scan with a sane header: the counts of ``check_scan`` (valid beams,
    in [valid_lo, valid_hi] = ``weak_limit`` of the range limits or +-inf; and of those in
    the sector ``ahead``) and AEB's obstacle beams (``aeb_selection`` in float64: -inf and
    readings below range_min at range_min, readings within the limits as they are) with
    their cos, range to the body (``max(r - exit, 0)`` as ``np.maximum``) and point in
    base_link. Returns (n_valid, n_ahead, n_valid_ahead, cos, to_contact, x, y)."""
    n = ranges.shape[0]
    n_valid = 0
    n_ahead = 0
    n_valid_ahead = 0
    out_c = np.empty(n)
    out_d = np.empty(n)
    out_x = np.empty(n)
    out_y = np.empty(n)
    m = 0
    for i in range(n):
        r = float(ranges[i])
        finite = math.isfinite(r)
        valid = math.isinf(r) or (finite and r >= valid_lo and r <= valid_hi)
        if valid:
            n_valid += 1
        if ahead[i]:
            n_ahead += 1
            if valid:
                n_valid_ahead += 1
        close = r == -math.inf or (finite and r < range_min)
        if close or (finite and r >= range_min and r <= range_max):
            if close:
                r = range_min
            c = cos_t[i]
            d = r - exit_t[i]
            out_c[m] = c
            out_d[m] = d if d > 0.0 or d != d else 0.0
            out_x[m] = lidar_x + r * c
            out_y[m] = r * sin_t[i]
            m += 1
    return (n_valid, n_ahead, n_valid_ahead, out_c[:m], out_d[:m], out_x[:m], out_y[:m])


def aeb_beams(scan: Scan) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(angles, ranges) of the beams that show an obstacle, for emergency braking.

    Readings in [range_min, range_max] are kept; -inf and finite readings below
    range_min become obstacles at range_min (something is touching the sensor); +inf,
    NaN and readings beyond range_max show nothing.
    """
    keep, ranges = aeb_selection(scan)
    return scan.angles()[keep], ranges


def aeb_selection(scan: Scan) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """``aeb_beams`` as (mask of the obstacle beams, their ranges): the angles' functions
    can then be taken from a table made once per header."""
    r = np.asarray(scan.ranges, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        close = (r == -np.inf) | (np.isfinite(r) & (r < scan.range_min))
        hit = np.isfinite(r) & (r >= scan.range_min) & (r <= scan.range_max)
    keep = close | hit
    return keep, np.where(close, scan.range_min, r)[keep]


def check_odometry(odom: Odometry) -> tuple[str, str] | None:
    """(reason, detail) if the odometry cannot be used, else None."""
    p, tw = odom.pose, odom.twist
    try:  # the usual message: seven finite numbers, checked without conversions
        if (math.isfinite(odom.stamp) and math.isfinite(p.x) and math.isfinite(p.y)
                and math.isfinite(p.theta) and math.isfinite(tw.vx) and math.isfinite(tw.vy)
                and math.isfinite(tw.omega)):
            return None
    except (TypeError, ValueError):  # not a number (a malformed message): named below
        pass
    if not _finite(odom.stamp):
        return "non_finite_stamp", f"odometry stamp is {odom.stamp!r}"
    if not all(_finite(v) for v in (p.x, p.y, p.theta)):
        return "non_finite_pose", "odometry pose is not finite"
    if not all(_finite(v) for v in (tw.vx, tw.vy, tw.omega)):
        return "non_finite_twist", "odometry twist is not finite"
    return None


def _finite(value: Any) -> bool:  # anything a malformed message may carry
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False
