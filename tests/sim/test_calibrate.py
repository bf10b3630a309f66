"""Calibration recovers a profile from a log the twin recorded with that profile."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from sbamp_twin.sim.calibrate import NAMES
from sbamp_twin.sim.car_profile import load_profile

ROOT = Path(__file__).resolve().parents[2]


def _get(raw: dict, key: str) -> float:
    for part in key.split("."):
        raw = raw[part]
    return float(raw)  # type: ignore[arg-type]


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": "egl"}
    return subprocess.run([sys.executable, "-m", "sbamp_twin.cli", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_calibrate_recovers_a_different_profile_from_the_twins_log(tmp_path: Path):
    truth = load_profile("forzaeth_nuc2").model_dump(mode="json")
    truth["name"] = "truth"
    truth["tyres"]["front"].update(B=5.8, D=0.58)  # +21%, -11% from the NUC2 start
    truth["tyres"]["rear"]["B"] = 16.0  # -20%
    truth["steering"]["time_constant"] = 0.10  # -37%
    truth["drivetrain"].update(max_accel=7.0, max_decel=8.0)  # -23%, -12%
    truth_path = tmp_path / "truth.yaml"
    truth_path.write_text(yaml.safe_dump(truth))
    log = tmp_path / "excitation.mcap"
    rec = _cli("calibrate", "--record-excitation", str(log), "--profile", str(truth_path))
    assert rec.returncode == 0, rec.stderr
    out = tmp_path / "car.yaml"
    fit = _cli("calibrate", str(log), "--out", str(out))  # starts from forzaeth_nuc2
    assert fit.returncode == 0, fit.stderr
    assert "RMS yaw_rate" in fit.stdout and "tyres.front.B" in fit.stdout
    fitted = yaml.safe_load(out.read_text())
    for key in NAMES:
        assert _get(fitted, key) == pytest.approx(_get(truth, key), rel=0.10), key
        assert "calibrate" in fitted["sources"][key]
    assert load_profile(out).name == "car"  # a profile scenarios can name


def test_calibrate_without_a_log_is_a_one_line_error():
    res = _cli("calibrate")
    assert res.returncode == 2 and "give a LOG" in res.stderr and "Traceback" not in res.stderr


def test_excitation_csv_lists_the_manoeuvre(tmp_path: Path):
    path = tmp_path / "exc.csv"
    assert _cli("calibrate", "--excitation-csv", str(path)).returncode == 0
    rows = path.read_text().splitlines()
    assert rows[0] == "t,speed,steering_angle" and len(rows) > 10


def _write_car_bag(path: Path, *, drive_stamped: bool, drive_topics: tuple[str, ...] = ("/drive",)
                   ) -> tuple[np.ndarray, np.ndarray]:
    """A rosbag2 directory as a car's `ros2 bag record` writes it: odometry stamped on the
    sim clock (from 0), everything received on the wall clock 4 ms later, an IMU topic
    the fit does not read, and /drive from a teleop node that may not stamp its header."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from sbamp_twin.ros.convert import ros2_typestore

    ts = ros2_typestore()
    T = ts.types
    wall = 1_700_000_000 * 10**9 + 4_000_000
    odom_t = np.arange(0, 3_000_000_000, 10_000_000)  # 100 Hz, ns
    drive_t = np.arange(5_000_000, 3_000_000_000, 50_000_000)  # 20 Hz

    def header(ns: int, frame: str) -> Any:  # a rosbags message
        return T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=int(ns // 10**9),
                                                   nanosec=int(ns % 10**9)), frame_id=frame)

    vec = T["geometry_msgs/msg/Vector3"]
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        odom_c = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        drive_cs = [w.add_connection(topic, "ackermann_msgs/msg/AckermannDriveStamped",
                                     typestore=ts) for topic in drive_topics]
        imu_c = w.add_connection("/imu/data", "sensor_msgs/msg/Imu", typestore=ts)
        for k, ns in enumerate(odom_t):
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=0.01 * k, y=0.0, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
            twist = T["geometry_msgs/msg/Twist"](linear=vec(x=1.0, y=0.0, z=0.0),
                                                 angular=vec(x=0.0, y=0.0, z=0.0))
            msg = T["nav_msgs/msg/Odometry"](
                header=header(ns, "odom"), child_frame_id="base_footprint",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose,
                                                               covariance=np.zeros(36)),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist,
                                                                 covariance=np.zeros(36)))
            w.write(odom_c, int(wall + ns), ts.serialize_cdr(msg, msg.__msgtype__))
            imu = T["sensor_msgs/msg/Imu"](
                header=header(ns, "imu"), orientation=pose.orientation,
                orientation_covariance=np.zeros(9), angular_velocity=vec(x=0.0, y=0.0, z=0.0),
                angular_velocity_covariance=np.zeros(9),
                linear_acceleration=vec(x=0.0, y=0.0, z=9.81),
                linear_acceleration_covariance=np.zeros(9))
            w.write(imu_c, int(wall + ns), ts.serialize_cdr(imu, imu.__msgtype__))
        for ns in drive_t:
            msg = T["ackermann_msgs/msg/AckermannDriveStamped"](
                header=header(ns if drive_stamped else 0, ""),
                drive=T["ackermann_msgs/msg/AckermannDrive"](
                    steering_angle=0.1, steering_angle_velocity=0.0, speed=1.0,
                    acceleration=0.0, jerk=0.0))
            for drive_c in drive_cs:
                w.write(drive_c, int(wall + ns), ts.serialize_cdr(msg, msg.__msgtype__))
    return odom_t * 1e-9, drive_t * 1e-9


@pytest.mark.parametrize("drive_stamped", [True, False])
def test_a_car_bag_directory_with_unstamped_drive_commands_reads_on_one_clock(
        tmp_path: Path, drive_stamped: bool) -> None:
    from sbamp_twin.sim.calibrate import read_drive_log

    bag = tmp_path / "rosbag2_car"
    odom_t, drive_t = _write_car_bag(bag, drive_stamped=drive_stamped)
    notes: list[str] = []
    log = read_drive_log(bag, notes=notes)
    np.testing.assert_allclose(log.t, odom_t, atol=1e-9)
    # the commands are where they were sent, on odometry's clock (not all at t = 0)
    np.testing.assert_allclose(log.cmd_t, drive_t, atol=1e-6)
    assert bool(notes) != drive_stamped and all("/drive" in n for n in notes)


@pytest.mark.parametrize("topic", ["/drive", "/odom"])
def test_a_topic_of_another_type_is_a_one_line_error_naming_it(tmp_path: Path,
                                                               topic: str) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    from sbamp_twin.errors import UserInputError
    from sbamp_twin.ros.convert import ros2_typestore
    from sbamp_twin.sim.calibrate import read_drive_log

    ts = ros2_typestore()
    other = tmp_path / "rosbag2_wrong"
    note = ts.types["std_msgs/msg/String"](data="x")
    with Writer(other, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection(topic, "std_msgs/msg/String", typestore=ts)
        w.write(c, 1, ts.serialize_cdr(note, note.__msgtype__))
        for name in {"/drive", "/odom"} - {topic}:
            w.add_connection(name, {"/drive": "ackermann_msgs/msg/AckermannDriveStamped",
                                    "/odom": "nav_msgs/msg/Odometry"}[name], typestore=ts)
    expected = {"/drive": "ackermann_msgs/msg/AckermannDriveStamped",
                "/odom": "nav_msgs/msg/Odometry"}[topic]
    with pytest.raises(UserInputError, match=f"topic {topic} carries std_msgs/msg/String, "
                                             f"not {expected}$"):
        read_drive_log(other)


def test_a_joystick_drive_on_f1tenth_system_reads_ackermann_muxs_output(tmp_path: Path) -> None:
    """Driven with the joystick, an f1tenth_system log has /teleop and the mux's output
    /ackermann_cmd, no /drive (calibrate used to refuse it, with no way to name a topic)."""
    from sbamp_twin.errors import UserInputError
    from sbamp_twin.sim.calibrate import read_drive_log

    bag = tmp_path / "rosbag2_joystick"
    _, drive_t = _write_car_bag(bag, drive_stamped=True,
                                drive_topics=("/teleop", "/ackermann_cmd"))
    notes: list[str] = []
    log = read_drive_log(bag, notes=notes)
    np.testing.assert_allclose(log.cmd_t, drive_t, atol=1e-6)
    assert notes == ["drive commands from /ackermann_cmd; the log also has /teleop "
                     "(choose with --drive-topic)"]
    assert len(read_drive_log(bag, drive_topic="/teleop").cmd_t) == len(drive_t)
    with pytest.raises(UserInputError, match=r"calibration needs drive commands \(/drive\) "):
        read_drive_log(bag, drive_topic="/drive")
