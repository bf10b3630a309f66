"""Sensor and actuator faults: validated models, injection, and in the real simulator the
car stops in time when it cannot see and never collides."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pydantic import TypeAdapter, ValidationError

from sbamp_twin.errors import ScenarioError
from sbamp_twin.messages import DriveCommand, Odometry, Pose2D, Scan, Twist2D
from sbamp_twin.runtime.disturbances import schedule
from sbamp_twin.runtime.faults import (
    DEFECTS,
    FAULT_KINDS,
    Disturbance,
    FaultInjector,
    LidarFreeze,
    LostDrive,
    SteeringBias,
    break_scan,
    draw_fault,
)
from sbamp_twin.runtime.sim_runner import run_scenario
from sbamp_twin.scenario import _validate

ADAPTER = TypeAdapter(Disturbance)
CONTROL_DT = 1 / 60
STOP_BOUND = 0.1 + CONTROL_DT  # stale_timeout_s + one control period


class Record:  # the part of metrics.DisturbanceRecord the injector writes
    def __init__(self) -> None:
        self.details: dict = {}
        self.not_before = None
        self.recovered = False
        self.failed = None


def scan(t: float, n: int = 10) -> Scan:
    return Scan(t, -1.0, 0.2, 0.05, 25.0, np.full(n, 2.0, np.float32))


# -- models ---------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [
    {"kind": "lidar_blackout", "at": 1.0, "duration_s": math.nan},
    {"kind": "lidar_blackout", "at": 1.0, "duration_s": math.inf},
    {"kind": "lidar_blackout", "at": -1.0, "duration_s": 1.0},
    {"kind": "lidar_blackout", "at": 1.0, "duration_s": 0.0},
    {"kind": "beam_dropout", "at": 1.0, "duration_s": 1.0, "fraction": 1.5},
    {"kind": "beam_dropout", "at": 1.0, "duration_s": 1.0, "fraction": 0.5, "value": "zero"},
    {"kind": "scan_defect", "at": 1.0, "duration_s": 1.0, "defect": "all_purple"},
    {"kind": "pose_jump", "at": 1.0, "duration_s": 1.0, "dx": 1e9},
    {"kind": "planner_stall", "at": 1.0, "duration_s": 1.0, "delay_s": -0.1},
    {"kind": "steering_bias", "at": 1.0, "duration_s": 1.0, "bias_rad": math.nan},
    {"kind": "weak_motor", "at": 1.0, "duration_s": 1.0, "strength": 0.0},
    {"kind": "lost_drive", "at": 1.0, "duration_s": 1.0, "timeout_s": 1e9},
    {"kind": "lidar_blackout", "at": 1.0, "duration_s": 1.0, "colour": "red"},
    {"kind": "fault_campaign", "count": 0},
    {"kind": "fault_campaign", "count": 5, "kinds": ["meteor"]},
    {"kind": "fault_campaign", "count": 5, "min_spacing_s": 5.0, "max_spacing_s": 1.0},
])
def test_faults_refuse_non_finite_and_out_of_range_values(bad: dict) -> None:
    with pytest.raises(ValidationError):
        ADAPTER.validate_python(bad)


def test_a_scenario_names_the_field_of_a_bad_fault() -> None:
    data = {"name": "x", "track": "straightaway", "duration_s": 5.0,
            "disturbances": [{"kind": "lidar_blackout", "at": 1.0, "duration_s": "nan"}]}
    with pytest.raises(ScenarioError, match=r"disturbances\.0.*duration_s"):
        _validate(data, "x.yaml")


def test_every_fault_kind_can_be_drawn_within_its_ranges() -> None:
    rng = np.random.default_rng(0)
    for kind in FAULT_KINDS:
        for _ in range(20):
            fault = draw_fault(kind, 3.0, rng)
            assert fault.kind == kind and fault.at == 3.0
            ADAPTER.validate_python(fault.model_dump())  # drawn values pass validation


def test_a_fault_campaign_cycles_through_its_kinds_and_is_seeded() -> None:
    camp = ADAPTER.validate_python({"kind": "fault_campaign", "at": 2.0, "count": 24})
    a = schedule((camp,), None, np.random.default_rng(3))
    b = schedule((camp,), None, np.random.default_rng(3))
    assert [s.spec for s in a] == [s.spec for s in b]
    kinds = [s.spec.kind for s in a]
    assert set(kinds) == {"translation", "rotation", *FAULT_KINDS}
    assert all(kinds.count(k) == 2 for k in set(kinds))
    times = [s.at for s in a]
    assert times[0] == 2.0 and all(6.5 <= d <= 9.0 for d in np.diff(times))


# -- injection ------------------------------------------------------------------------------
@pytest.mark.parametrize("defect", DEFECTS)
def test_break_scan_makes_each_defect(defect: str) -> None:
    s = break_scan(scan(0.0), defect)
    assert s.stamp == 0.0
    if defect == "no_beams":
        assert s.num_beams == 0
    elif defect in ("nan_angle_increment", "nan_range_max"):
        assert math.isnan(s.angle_increment if "angle" in defect else s.range_max)
    else:
        assert not np.array_equal(s.ranges, scan(0.0).ranges)


def test_a_frozen_lidar_repeats_the_last_scan_with_its_old_stamp() -> None:
    inj = FaultInjector(np.random.default_rng(0))
    inj.scan(scan(0.9), 0.9)
    inj.start(LidarFreeze(kind="lidar_freeze", at=1.0, duration_s=0.5), 1.0, Record())
    assert inj.scan(scan(1.1), 1.1).stamp == 0.9
    assert inj.scan(scan(1.6), 1.6).stamp == 1.6  # over


def test_lost_drive_commands_stop_the_car_after_the_mux_timeout() -> None:
    inj = FaultInjector(np.random.default_rng(0))
    assert inj.drive(DriveCommand(0.0, 1.0, 0.1), 0.0, 9.51) is not None
    inj.start(LostDrive(kind="lost_drive", at=0.01, duration_s=1.0), 0.01, Record())
    outs = [inj.drive(DriveCommand(t, 1.0, 0.1), t, 9.51) for t in np.arange(1, 30) / 60]
    stops = [(k, o) for k, o in enumerate(outs) if o is not None]
    assert len(stops) == 1  # one zero-speed command, from the car's own timeout
    k, o = stops[0]
    assert o.speed == 0.0 and (k + 1) / 60 >= 0.2 > k / 60


def test_steering_bias_adds_to_the_command_while_it_lasts() -> None:
    inj = FaultInjector(np.random.default_rng(0))
    inj.start(SteeringBias(kind="steering_bias", at=0.0, duration_s=1.0, bias_rad=0.05), 0.0,
              Record())
    assert inj.drive(DriveCommand(0.5, 1.0, 0.1), 0.5, 9.51).steering_angle == pytest.approx(0.15)
    assert inj.drive(DriveCommand(1.5, 1.0, 0.1), 1.5, 9.51).steering_angle == 0.1


def test_a_pose_jump_offsets_odometry_only() -> None:
    inj = FaultInjector(np.random.default_rng(0))
    fault = ADAPTER.validate_python({"kind": "pose_jump", "at": 0.0, "duration_s": 1.0,
                                     "dx": 0.3, "dy": -0.2})
    inj.start(fault, 0.0, Record())
    out = inj.odometry(Odometry(0.5, Pose2D(1.0, 1.0, 0.0), Twist2D(1.0)), 0.5)
    assert (out.pose.x, out.pose.y) == pytest.approx((1.3, 0.8))


# -- in the real simulator ------------------------------------------------------------------
FAULTS = {
    "lidar_blackout": {},
    "lidar_freeze": {},
    "beam_dropout_nan": {"kind": "beam_dropout", "fraction": 0.5, "value": "nan"},
    "beam_dropout_minus_inf": {"kind": "beam_dropout", "fraction": 0.1, "value": "-inf"},
    "beam_dropout_few": {"kind": "beam_dropout", "fraction": 0.05, "value": "nan"},
    **{f"scan_defect_{d}": {"kind": "scan_defect", "defect": d} for d in DEFECTS},
    "odometry_dropout": {},
    "pose_jump": {"dx": 0.3, "dy": 0.3, "dtheta": 0.2},
    "planner_stall": {"delay_s": 1.0},
    "lost_drive": {},
    "steering_bias": {"bias_rad": 0.08},
    "weak_motor": {"strength": 0.4},
}
BLIND = {"lidar_blackout", "lidar_freeze", "beam_dropout_nan", "odometry_dropout",
         *(f"scan_defect_{d}" for d in DEFECTS)}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(FAULTS))
def test_every_fault_in_the_simulator_stops_a_blind_car_in_time_and_never_collides(
        tmp_path: Path, name: str) -> None:
    """SBAMP drives the straightaway at 1 m/s; the fault starts at 6 s for 1.5 s. A blind
    car gets a zero-speed command within stale_timeout_s + one control period of the
    onset and stands still until it sees again; every fault is recovered from, without a
    collision."""
    fault = {"kind": name, "at": 6.0, "duration_s": 1.5, **FAULTS[name]}
    data = {"name": f"fault_{name}", "track": "straightaway", "duration_s": 14.0,
            "disturbances": [fault], "recovery": {"timeout_s": 8.0},
            "record": {"rerun": False, "mcap": False}}
    metrics = run_scenario(_validate(data, "test"), None).metrics
    (rec,) = metrics["disturbances"]
    f = rec["fault"]
    assert metrics["collisions"] == 0 and f["collisions_during"] == 0
    assert f["blind"] == (name in BLIND)
    if name in BLIND:
        assert f["time_to_stop_command_s"] is not None
        assert f["time_to_stop_command_s"] <= STOP_BOUND + 1e-9, f
        assert f["time_to_standstill_s"] <= 0.6, f  # 1 m/s on rear-wheel braking
        assert f["distance_blind_m"] < 0.4, f
    elif name == "beam_dropout_minus_inf":
        assert f["time_to_stop_command_s"] <= CONTROL_DT + 1e-9  # AEB: touching obstacles
    elif name == "lost_drive":
        assert f["time_to_stop_command_s"] <= 0.2 + CONTROL_DT + 1e-9  # the car's timeout
    else:
        assert f["time_to_stop_command_s"] is None, f  # it could see: it kept driving
    assert rec["recovered"], rec
    assert metrics["progress_m"] > 8.0
    stops = metrics["safety_interventions"]["stops"]
    if name in BLIND:
        assert sum(stops.values()) >= 1, stops
