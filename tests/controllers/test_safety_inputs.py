"""The safety layer trusts nothing it cannot check: broken scans, stamps and clocks stop
the car (with a named reason), and never reach the map or the controller."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sbamp_twin.centerline import Centerline
from sbamp_twin.controllers.safety import SafetyConfig, SafetyLayer
from sbamp_twin.controllers.scan_check import LidarSpec, check_scan, valid_beams
from sbamp_twin.messages import DriveCommand, Odometry, Pose2D, Scan, Twist2D
from sbamp_twin.params import F1TENTH
from sbamp_twin.runtime.config import StackConfig
from sbamp_twin.runtime.stack import Stack

N = 812
SPEC = LidarSpec()
AMIN, AINC = SPEC.angle_min, SPEC.angle_increment
CONTROL_DT = 1 / 60
STALE = SafetyConfig().stale_timeout_s
FRONT = F1TENTH.lr + 0.5 * F1TENTH.length  # bumper, m ahead of base_link


def corridor(stamp: float, wall_ahead: float | None = None) -> Scan:
    """A 2 m corridor (walls at y = +-1 in base_link) and an optional wall across it at
    x = ``wall_ahead`` (base_link), seen from the lidar."""
    a = AMIN + AINC * np.arange(N)
    c, s = np.cos(a), np.sin(a)
    r = np.full(N, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(s != 0, np.minimum(r, 1.0 / np.abs(s)), r)
        if wall_ahead is not None:
            d = (wall_ahead - F1TENTH.lidar_x) / c
            r = np.where((c > 0) & (d > 0), np.minimum(r, d), r)
    r = np.where(r <= 25.0, r, np.inf).astype(np.float32)
    return Scan(stamp, AMIN, AINC, 0.05, 25.0, r)


def odom(t: float, vx: float = 1.0) -> Odometry:
    return Odometry(t, Pose2D(0.0, 0.0, 0.0), Twist2D(vx, 0.0, 0.0))


def wall_beams(wall_ahead: float) -> np.ndarray:
    """Mask of the beams that hit the wall across the corridor."""
    good = corridor(0.0).ranges
    return corridor(0.0, wall_ahead).ranges < good


# Each defect turns a good scan into a broken one; "wall" ones put a wall 0.26 m ahead of
# the bumper and break only the beams that see it.
DEFECTS = {
    "all NaN": lambda s: replace(s, ranges=np.full(N, np.nan, np.float32)),
    "all 0.0": lambda s: replace(s, ranges=np.zeros(N, np.float32)),
    "all -1": lambda s: replace(s, ranges=np.full(N, -1.0, np.float32)),
    "50% NaN": lambda s: replace(s, ranges=np.where(np.arange(N) % 2 == 0, np.nan,
                                                    s.ranges).astype(np.float32)),
    "0 beams": lambda s: replace(s, ranges=np.zeros(0, np.float32)),
    "NaN angle_increment": lambda s: replace(s, angle_increment=math.nan),
    "NaN range_max": lambda s: replace(s, range_max=math.nan),
}
WALL_READS = {"wall read as 0.0": 0.0, "wall read as NaN": math.nan,
              "wall read as -inf": -math.inf}


def broken_scan(defect: str, stamp: float) -> Scan:
    if defect in DEFECTS:
        return DEFECTS[defect](corridor(stamp))
    wall = FRONT + 0.26
    scan = corridor(stamp, wall)
    ranges = np.where(wall_beams(wall), WALL_READS[defect], scan.ranges).astype(np.float32)
    return replace(scan, ranges=ranges)


@pytest.mark.parametrize("defect", [*DEFECTS, *WALL_READS])
def test_every_scan_defect_stops_the_car(defect: str) -> None:
    """Drive at 1 m/s on good scans, then every scan has the defect: the command is zero
    within stale_timeout_s + one control period of the first broken scan, and stays zero."""
    layer = SafetyLayer(SafetyConfig(lidar=SPEC), F1TENTH)
    onset, first_stop = 1.0, None
    t = 0.0
    for k in range(1, 150):
        t = k * CONTROL_DT
        if k % 4 == 0:  # 15 Hz lidar
            layer.on_scan(corridor(t) if t < onset else broken_scan(defect, t))
        layer.on_odometry(odom(t, 1.0))
        out = layer.filter(DriveCommand(t, 1.0, 0.0), t)
        if t < onset:
            assert out.speed > 0.5 or t < 0.5
        elif out.speed == 0.0 and first_stop is None:
            first_stop = t
        elif first_stop is not None:
            assert out.speed == 0.0, f"drove again at t={t:.3f}"
    assert first_stop is not None
    assert first_stop <= onset + STALE + CONTROL_DT + 1e-9
    assert sum(layer.stops.values()) >= 1
    assert layer.report()["stops"] == layer.stops


def test_a_wall_read_as_zero_or_minus_inf_brakes_at_once() -> None:
    for value in (0.0, -math.inf):
        layer = SafetyLayer(SafetyConfig(lidar=SPEC), F1TENTH)
        layer.on_scan(corridor(0.0))
        layer.on_odometry(odom(0.0))
        layer.filter(DriveCommand(0.0, 1.0, 0.0), 0.0)
        layer.on_scan(broken_scan("wall read as 0.0" if value == 0.0 else "wall read as -inf",
                                  0.05))
        assert layer.filter(DriveCommand(0.06, 1.0, 0.0), 0.06).speed == 0.0
        assert layer.last_stop_reason == "aeb"


def test_a_scan_of_another_lidar_is_refused_with_a_named_reason() -> None:
    layer = SafetyLayer(SafetyConfig(lidar=SPEC), F1TENTH)
    other = replace(corridor(0.0), range_max=10.0)
    assert layer.on_scan(other).reason == "header_mismatch_range_max"
    fewer = Scan(0.1, AMIN, AINC, 0.05, 25.0, np.ones(100, np.float32))
    assert layer.on_scan(fewer).reason == "header_mismatch_num_beams"
    assert layer.rejected == {"scan_header_mismatch_range_max": 1,
                              "scan_header_mismatch_num_beams": 1}
    layer.on_odometry(odom(0.1))
    assert layer.filter(DriveCommand(0.1, 1.0, 0.0), 0.1).speed == 0.0
    assert layer.last_stop_reason == "scan_header_mismatch_num_beams"


@pytest.mark.parametrize("stamp", [math.nan, 1000.0, math.inf])
@pytest.mark.parametrize("source", ["scan", "odometry"])
def test_nan_or_future_stamps_never_keep_the_watchdog_quiet(source: str, stamp: float) -> None:
    """One message stamped NaN or far ahead, then that input stops: the car stops within
    stale_timeout_s + one control period of the last good message."""
    layer = SafetyLayer(SafetyConfig(lidar=SPEC), F1TENTH)
    last_good = 0.5
    for k in range(1, 120):
        t = k * CONTROL_DT
        scan_ok = odom_ok = True
        if t > last_good:
            scan_ok, odom_ok = source != "scan", source != "odometry"
        if scan_ok:
            layer.on_scan(corridor(t))
        if odom_ok:
            layer.on_odometry(odom(t))
        if abs(t - (last_good + CONTROL_DT)) < 1e-9:  # the bad one
            if source == "scan":
                layer.on_scan(corridor(stamp))
            else:
                layer.on_odometry(odom(stamp))
        out = layer.filter(DriveCommand(t, 1.0, 0.0), t)
        if t > last_good + STALE + CONTROL_DT + 1e-9:
            assert out.speed == 0.0, f"t={t:.3f}: still driving"
    reason = layer.last_stop_reason
    assert reason is not None and reason.startswith(source)


def test_a_future_stamp_does_not_block_the_correct_ones() -> None:
    layer = SafetyLayer(SafetyConfig(lidar=SPEC), F1TENTH)
    layer.on_scan(corridor(1000.0))
    layer.on_odometry(odom(1000.0))
    outs = []
    for k in range(1, 60):
        t = k * CONTROL_DT
        layer.on_scan(corridor(t))
        layer.on_odometry(odom(t))
        outs.append(layer.filter(DriveCommand(t, 1.0, 0.0), t).speed)
    assert outs[0] == 0.0 and outs[-1] > 0.5
    assert layer.rejected["scan_future_stamp"] == 1
    assert layer.rejected["odometry_future_stamp"] == 1


def driving_layer(t_end: float = 1.0) -> SafetyLayer:
    layer = SafetyLayer(SafetyConfig(lidar=SPEC), F1TENTH)
    for k in range(1, round(t_end / CONTROL_DT) + 1):
        t = k * CONTROL_DT
        layer.on_scan(corridor(t))
        layer.on_odometry(odom(t))
        layer.filter(DriveCommand(t, 1.0, 0.0), t)
    return layer


def test_a_nan_clock_stops_the_car() -> None:
    layer = driving_layer()
    out = layer.filter(DriveCommand(0.0, 1.0, 0.0), math.nan)
    assert out.speed == 0.0 and math.isfinite(out.stamp)
    assert layer.last_stop_reason == "clock_not_finite"


@pytest.mark.parametrize("jump", [0.0, -0.5, -1000.0])
def test_a_clock_that_does_not_advance_stops_and_never_freezes_the_rate_limiter(
        jump: float) -> None:
    layer = driving_layer()
    t = 1.0 + jump
    out = layer.filter(DriveCommand(t, 1.0, 0.0), t)
    assert out.speed == 0.0
    assert layer.stops["clock_not_advancing"] == 1
    # The clock runs again from where it jumped: the car accelerates from the stop
    # (inputs re-stamped on the new clock), within the acceleration limit.
    speeds = []
    for k in range(1, 30):
        tk = t + k * CONTROL_DT
        layer.on_scan(corridor(tk + 1000.0 if jump < -100 else tk))  # ignored if ahead
        layer.on_odometry(odom(tk))
        speeds.append(layer.filter(DriveCommand(tk, 1.0, 0.0), tk).speed)
    steps = np.diff([0.0, *speeds])
    assert np.all(steps <= 9.51 * CONTROL_DT + 1e-9)


def test_refused_odometry_and_scans_never_reach_the_map_or_the_controller() -> None:
    cl = Centerline(np.array([[0.0, 0.0], [20.0, 0.0]]), np.full(2, 1.0), np.full(2, 1.0),
                    closed=False)
    stack = Stack(StackConfig(), cl, bounds=(-2.0, -2.0, 22.0, 2.0))
    stack.on_odometry(odom(0.0))
    before = stack.mapper.message(0.0).data.copy()
    for defect in ("all 0.0", "all -1", "NaN angle_increment", "NaN range_max"):
        stack.on_scan(broken_scan(defect, 0.01))
    assert np.array_equal(stack.mapper.message(0.0).data, before)
    stack.on_odometry(Odometry(0.02, Pose2D(math.nan, 0.0, 0.0), Twist2D(1.0)))
    stack.on_odometry(Odometry(math.nan, Pose2D(5.0, 0.0, 0.0), Twist2D(1.0)))
    request = stack.plan_request(0.03)
    assert request is not None and request.start == Pose2D(0.0, 0.0, 0.0)
    command, _ = stack.control(0.04)
    assert command.speed == 0.0 and math.isfinite(command.steering_angle)
    assert stack.safety.rejected["odometry_non_finite_pose"] == 1


# -- arbitrary scans ---------------------------------------------------------------------
readings = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32),
                     st.sampled_from([0.0, -1.0, math.nan, math.inf, -math.inf, 1.5]))
header = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.just(None))


@st.composite
def arbitrary_scans(draw: st.DrawFn) -> Scan:
    n = draw(st.sampled_from([0, 1, 2, 100, N]))
    base = draw(st.sampled_from([math.nan, math.inf, -math.inf, 0.0, 1.0, 2.0, 5.0]))
    ranges = np.full(n, base, dtype=np.float32)
    for i, v in draw(st.lists(st.tuples(st.integers(0, max(n - 1, 0)), readings),
                              max_size=20)):
        if n:
            ranges[i] = v
    fields = {}
    for name, good in (("angle_min", AMIN), ("angle_increment", AINC), ("range_min", 0.05),
                       ("range_max", 25.0), ("stamp", 1.0)):
        value = draw(header)
        fields[name] = good if value is None else value
    return Scan(ranges=ranges, **fields)


@settings(max_examples=300, deadline=None)
@given(arbitrary_scans(), st.floats(-3.0, 5.0))
def test_on_any_scan_the_command_is_finite_and_a_refused_one_never_refreshes(
        scan: Scan, speed: float) -> None:
    layer = SafetyLayer(SafetyConfig(lidar=SPEC), F1TENTH)
    layer.on_scan(corridor(0.95))
    layer.on_odometry(odom(0.95))
    layer.filter(DriveCommand(0.95, 1.0, 0.0), 0.95)
    verdict = layer.on_scan(scan)
    layer.on_odometry(odom(1.0))
    out = layer.filter(DriveCommand(1.0, speed, 0.1), 1.0)
    assert math.isfinite(out.speed) and math.isfinite(out.steering_angle)
    # The oracle: what a usable scan is, written out independently of the layer.
    n = scan.num_beams
    header_ok = (all(math.isfinite(v) for v in (scan.stamp, scan.angle_min,
                                                 scan.angle_increment, scan.range_min,
                                                 scan.range_max))
                 and n == N and abs(scan.angle_min - AMIN) < 1e-4
                 and abs(scan.angle_increment - AINC) < 1e-8
                 and abs(scan.range_min - 0.05) < 1e-5 and abs(scan.range_max - 25.0) < 1e-3)
    if not header_ok:
        assert not verdict.usable
    else:
        valid = valid_beams(scan.ranges, scan.range_min, scan.range_max)
        ahead = np.abs(scan.angles()) <= 0.5
        enough = valid.mean() >= 0.75 and valid[ahead].mean() >= 0.75
        assert verdict.usable == (enough and scan.stamp > 0.95)
        touching = ((scan.ranges == -np.inf) | (np.isfinite(scan.ranges)
                                                & (scan.ranges < 0.05)))
        if (touching & (np.abs(scan.angles()) < 1.0)).any() and speed > 0.2:
            assert out.speed == 0.0  # something touches the sensor ahead: brake
    # Whatever the scan was, once the last good one is stale and only this one came, the
    # car stops unless this one was usable.
    t = 0.95 + STALE + 1e-3
    layer.on_odometry(odom(t))
    late = layer.filter(DriveCommand(t, 1.0, 0.0), t)
    if not verdict.usable:
        assert late.speed == 0.0
        assert layer.last_stop_reason == f"scan_{verdict.reason}"


def test_check_scan_accepts_the_simulated_lidar_and_a_few_dropouts() -> None:
    scan = corridor(0.0)
    assert check_scan(scan, SPEC, 0.75, 0.5).usable
    drop = scan.ranges.copy()
    drop[::10] = np.nan
    assert check_scan(replace(scan, ranges=drop), SPEC, 0.75, 0.5).usable


def test_the_one_pass_scan_check_gives_check_scan_and_aebs_beams_bit_for_bit() -> None:
    """``SafetyLayer.on_scan`` counts beams and selects AEB's obstacles in one compiled pass:
    the verdict of ``check_scan`` and the beams of the numpy formulas, whatever the ranges
    (REP 117 codes, NaN, readings on the float32 limits, beyond them) and the header."""
    from sbamp_twin.controllers.safety import beam_exit_distance
    from sbamp_twin.controllers.scan_check import aeb_selection

    rng = np.random.default_rng(21)
    lo32, hi32 = float(np.float32(SPEC.range_min)), float(np.float32(SPEC.range_max))
    specials = np.array([np.inf, -np.inf, np.nan, 0.0, -0.0, SPEC.range_min, lo32,
                         SPEC.range_max, hi32, np.nextafter(lo32, 0), 40.0, -1.0])
    for it in range(200):
        scan = corridor(1.0 + it * 0.07)
        r = scan.ranges.astype(np.float64)
        k = int(rng.integers(0, SPEC.num_beams))
        r[rng.integers(0, SPEC.num_beams, k)] = rng.choice(specials, k)
        if it % 4 == 0:  # whole stretches of dropouts, some ahead
            a = int(rng.integers(0, SPEC.num_beams))
            r[a: a + int(rng.integers(1, 500))] = rng.choice([np.nan, np.inf, -np.inf])
        scan = replace(scan, ranges=r.astype(np.float32))
        if it % 9 == 0:
            scan = replace(scan, range_min=0.0)
        for spec in (SPEC, None):
            cfg = SafetyConfig(lidar=spec, min_valid_beam_fraction=float(rng.uniform(0.3, 0.9)))
            layer = SafetyLayer(cfg)
            got = layer.on_scan(scan)
            want = check_scan(scan, spec, cfg.min_valid_beam_fraction, cfg.front_sector_rad)
            assert got == want
            if not got.header_ok:  # e.g. range_min 0 against the configured lidar
                assert layer._aeb_usable.cos.shape == layer._aeb_refused.cos.shape == (0,)
                continue
            beams = layer._aeb_usable if got.usable else layer._aeb_refused
            keep, ranges = aeb_selection(scan)
            angles = scan.angles()[keep]
            cos, sin = np.cos(scan.angles())[keep], np.sin(scan.angles())[keep]
            exit_d = beam_exit_distance(scan.angles(), layer.lidar_x, layer.car)[keep]
            assert angles.shape == beams.cos.shape
            for a, b in ((cos, beams.cos), (np.maximum(ranges - exit_d, 0.0), beams.to_contact),
                         (layer.lidar_x + ranges * cos, beams.x), (ranges * sin, beams.y)):
                assert a.dtype == b.dtype and a.tobytes() == b.tobytes()


def test_odometry_check_names_the_same_reason_for_any_value_it_may_carry() -> None:
    from sbamp_twin.controllers.scan_check import check_odometry

    def finite(v) -> bool:
        try:
            return math.isfinite(float(v))
        except (TypeError, ValueError):
            return False

    def reference(o: Odometry):  # every field converted with float() first
        if not finite(o.stamp):
            return "non_finite_stamp"
        if not all(finite(v) for v in (o.pose.x, o.pose.y, o.pose.theta)):
            return "non_finite_pose"
        if not all(finite(v) for v in (o.twist.vx, o.twist.vy, o.twist.omega)):
            return "non_finite_twist"
        return None

    rng = np.random.default_rng(22)
    values = [0.0, 1.5, -3, True, np.float32(2.0), np.float64(np.nan), math.inf, -math.inf,
              math.nan, "1.0", "x", None, np.array(1.0)]
    for _ in range(3000):
        v = [values[int(i)] if rng.random() < 0.3 else float(rng.normal())
             for i in rng.integers(0, len(values), 7)]
        o = Odometry(v[0], Pose2D(v[1], v[2], v[3]), Twist2D(v[4], v[5], v[6]))
        got = check_odometry(o)
        assert (None if got is None else got[0]) == reference(o)


# -- the lidar's field of view must span the sector ahead ------------------------------------
NARROW = {  # (angle_min, angle_increment, beams): a scan that cannot see beside the path
    "one beam": (0.0, 0.01, 1),
    "812 beams in a hundredth of a degree (a wrong increment)": (-1e-4, 2.5e-7, 812),
    "a lidar facing backwards": (math.pi - 2.0, 4.0 / 811, 812),
    "only the left side": (0.1, 2.2 / 811, 812),
}
WIDE = {  # other lidars' headers that do
    "Hokuyo UST-10LX (1081 beams)": (-2.35619, 4.71239 / 1080, 1081),
    "a 360 deg lidar counting 0..2 pi": (0.0, 2 * math.pi / 720, 720),
    "a 270 deg lidar scanning clockwise": (2.35619, -4.71239 / 811, 812),
    "a 60 deg depth camera": (-0.52, 1.04 / 639, 640),
}


@pytest.mark.parametrize("name", NARROW)
def test_a_scan_that_does_not_span_the_sector_ahead_is_refused_and_stops_the_car(
        name: str) -> None:
    amin, inc, n = NARROW[name]
    layer = SafetyLayer(SafetyConfig(aeb_enabled=False), F1TENTH)
    layer.on_scan(corridor(0.0))
    for k in range(1, 20):
        t = k * CONTROL_DT
        verdict = layer.on_scan(Scan(t, amin, inc, 0.05, 25.0, np.full(n, 3.0, np.float32)))
        assert verdict.reason == "narrow_field_of_view", verdict
        layer.on_odometry(odom(t))
        out = layer.filter(DriveCommand(t, 1.0, 0.0), t)
    assert out.speed == 0.0 and layer.last_stop_reason == "scan_narrow_field_of_view"


@pytest.mark.parametrize("name", WIDE)
def test_other_lidars_that_span_the_sector_ahead_are_usable(name: str) -> None:
    amin, inc, n = WIDE[name]
    layer = SafetyLayer(SafetyConfig(), F1TENTH)
    assert layer.on_scan(Scan(0.1, amin, inc, 0.05, 25.0, np.full(n, np.inf, np.float32))).usable
