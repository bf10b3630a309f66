"""What the safety layer checks before it trusts a lidar scan or an odometry message.

A scan is *usable* (it refreshes the watchdog and feeds the map and AEB) only if

1. its header is finite and sane: a finite stamp, ``angle_min``, ``angle_increment``
   (non-zero), ``range_min`` >= 0 and ``range_max`` > ``range_min``, at least one beam,
   a field of view of at most one turn;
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

import numpy as np
from numpy.typing import NDArray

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


def check_header(scan: Scan, spec: LidarSpec | None) -> ScanVerdict | None:
    """A refusal for a broken or mismatching header, or None if the header is fine."""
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
    if spec is None:
        return None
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
    bad = check_header(scan, spec)
    if bad is not None:
        return bad
    valid = valid_beams(scan.ranges, scan.range_min, scan.range_max)
    n = valid.shape[0]
    share = float(np.count_nonzero(valid)) / n
    if share < min_valid_fraction:
        return ScanVerdict("too_few_valid_beams",
                           f"{share:.0%} of {n} beams valid (< {min_valid_fraction:.0%})",
                           header_ok=True)
    ahead = np.abs(scan.angles()) <= front_sector_rad
    if ahead.any():
        share_ahead = float(np.count_nonzero(valid & ahead)) / float(np.count_nonzero(ahead))
        if share_ahead < min_valid_fraction:
            return ScanVerdict("too_few_valid_beams_ahead",
                               f"{share_ahead:.0%} of the beams ahead valid "
                               f"(< {min_valid_fraction:.0%})", header_ok=True)
    return ScanVerdict(None, header_ok=True)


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
    if not _finite(odom.stamp):
        return "non_finite_stamp", f"odometry stamp is {odom.stamp!r}"
    p, tw = odom.pose, odom.twist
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
