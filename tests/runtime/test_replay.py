"""Replaying an MCAP that the simulator recorded reproduces that run's commands."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sbamp_twin.errors import UserInputError
from sbamp_twin.runtime.replay import replay_log
from sbamp_twin.runtime.sim_runner import run_scenario
from sbamp_twin.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]


def recorded_drive(mcap: Path) -> np.ndarray:
    from rosbags.highlevel import AnyReader

    from sbamp_twin.ros.convert import ros2_typestore

    rows = []
    with AnyReader([mcap], default_typestore=ros2_typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == "/drive"]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            st = msg.header.stamp
            rows.append((st.sec + st.nanosec * 1e-9, msg.drive.speed, msg.drive.steering_angle))
    return np.asarray(rows)


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["sbamp", "rrt_pure_pursuit"])
def test_replay_of_a_sim_mcap_reproduces_its_commands(tmp_path: Path, arm: str) -> None:
    sc = load_scenario(ROOT / "scenarios" / "exp2_large_rotation.yaml").with_overrides(
        arm=arm, duration_s=4.0, record={"rerun": False, "mcap": True, "every_n": 1})
    run_scenario(sc, tmp_path / "run")
    mcap = tmp_path / "run" / "run.mcap"
    out = replay_log(mcap, sc, tmp_path / "replay")
    replayed = np.loadtxt(tmp_path / "replay" / "commands.csv", delimiter=",", skiprows=1,
                          ndmin=2)
    recorded = recorded_drive(mcap)
    assert out["commands"] == len(recorded) > 100
    np.testing.assert_allclose(replayed[:, 0], recorded[:, 0], atol=1e-6)
    # /drive carries float32 (ackermann_msgs): compare at float32 precision.
    np.testing.assert_allclose(replayed[:, 1], recorded[:, 1], atol=1e-5)
    np.testing.assert_allclose(replayed[:, 2], recorded[:, 2], atol=1e-5)
    assert np.abs(recorded[:, 1]).max() > 0.1  # the car really drove


def test_replay_rejects_missing_and_non_mcap_files(tmp_path: Path) -> None:
    sc = load_scenario(ROOT / "scenarios" / "exp2_large_rotation.yaml")
    with pytest.raises(UserInputError, match="not found"):
        replay_log(tmp_path / "none.mcap", sc, tmp_path / "o")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap")
    with pytest.raises(UserInputError, match="cannot read"):
        replay_log(junk, sc, tmp_path / "o")


def test_replay_cli_missing_log_is_one_line_exit_2(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "sbamp_twin.cli", "replay", str(tmp_path / "none.mcap"),
         "--scenario", str(ROOT / "scenarios" / "exp2_large_rotation.yaml"),
         "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1


def _as_car_bag(mcap: Path, bag: Path, *, scan_stamped: bool) -> None:
    """Rewrite a run's MCAP as a car's `ros2 bag record` directory: other frame ids, QoS
    metadata, an unrelated topic, everything received on the wall clock (scans 30 ms after
    their stamps, odometry 2 ms: the log's order differs from the stamps' order), and, if
    not ``scan_stamped``, a lidar driver that leaves the header stamp unset."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.metadata import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    from sbamp_twin.ros.convert import ros2_typestore

    ts = ros2_typestore()
    Time = ts.types["builtin_interfaces/msg/Time"]
    never = QosTime(2147483647, 4294967295)
    sensor_qos = [Qos(QosHistory.KEEP_LAST, 5, QosReliability.BEST_EFFORT,
                      QosDurability.VOLATILE, never, never, QosLiveliness.AUTOMATIC, never,
                      False)]
    wall = 1_700_000_000 * 10**9 - 946_684_800 * 10**9
    with AnyReader([mcap], default_typestore=ts) as reader, \
            Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        out = {c.topic: w.add_connection(c.topic, c.msgtype, typestore=ts,
                                         offered_qos_profiles=sensor_qos)
               for c in reader.connections if c.topic in ("/scan", "/odom", "/drive")}
        rosout = w.add_connection("/diagnostics_agg", "std_msgs/msg/String", typestore=ts)
        conns = [c for c in reader.connections if c.topic in out]
        for conn, t_ns, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            late = {"/scan": 30_000_000, "/odom": 2_000_000}.get(conn.topic, 1_000_000)
            if conn.topic == "/scan":
                msg.header.frame_id = "laser_frame"
                if not scan_stamped:
                    msg.header.stamp = Time(sec=0, nanosec=0)
                    late = 2_000_000  # received as promptly as odometry
            elif conn.topic == "/odom":
                msg.header.frame_id, msg.child_frame_id = "map", "base_footprint"
            w.write(out[conn.topic], t_ns + wall + late, ts.serialize_cdr(msg, conn.msgtype))
            if conn.topic == "/odom":
                note = ts.types["std_msgs/msg/String"](data="ok")
                w.write(rosout, t_ns + wall, ts.serialize_cdr(note, note.__msgtype__))


@pytest.mark.slow
def test_replay_of_a_car_bag_directory_gives_the_runs_commands(tmp_path: Path) -> None:
    sc = load_scenario(ROOT / "scenarios" / "exp2_large_rotation.yaml").with_overrides(
        duration_s=3.0, record={"rerun": False, "mcap": True, "every_n": 1})
    run_scenario(sc, tmp_path / "run")
    own = replay_log(tmp_path / "run", sc, tmp_path / "own")  # a run directory works too
    expected = np.loadtxt(tmp_path / "own" / "commands.csv", delimiter=",", skiprows=1)
    for stamped in (True, False):
        bag = tmp_path / f"rosbag2_{stamped}"
        _as_car_bag(tmp_path / "run" / "run.mcap", bag, scan_stamped=stamped)
        notes: list[str] = []
        res = replay_log(bag, sc, tmp_path / f"replay_{stamped}", notes=notes)
        got = np.loadtxt(tmp_path / f"replay_{stamped}" / "commands.csv", delimiter=",",
                         skiprows=1)
        assert res["commands"] == own["commands"] > 100
        np.testing.assert_allclose(got[:, 1:], expected[:, 1:], atol=1e-6)
        assert bool(notes) != stamped and all(n.startswith("/scan:") for n in notes)


def _write_two_odometry_bag(bag: Path, reading: float = np.inf) -> None:
    """A car bag as `ros2 bag record /scan /odom /pf/pose/odom` writes it: wheel odometry
    in `odom` (far from the map origin) beside the particle filter's pose in `map`."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from sbamp_twin.messages import Odometry, Pose2D, Scan, Twist2D
    from sbamp_twin.ros.convert import RosbagsTypes, odometry_to_ros, scan_to_ros

    types = RosbagsTypes()
    ts = types.typestore
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {topic: w.add_connection(topic, msgtype, typestore=ts) for topic, msgtype in (
            ("/scan", "sensor_msgs/msg/LaserScan"), ("/odom", "nav_msgs/msg/Odometry"),
            ("/pf/pose/odom", "nav_msgs/msg/Odometry"))}
        for k in range(60):
            t = 1.7e9 + k * 0.02
            for topic, x0, frame in (("/odom", 50.0, "odom"), ("/pf/pose/odom", 0.0, "map")):
                odom = Odometry(t, Pose2D(x0 + 0.02 * k, 0.0, 0.0), Twist2D(1.0), frame)
                w.write(conns[topic], int(t * 1e9) + 10**6,
                        ts.serialize_cdr(odometry_to_ros(types, odom), "nav_msgs/msg/Odometry"))
            if k % 4 == 0:
                scan = Scan(t, -0.75 * np.pi, 1.5 * np.pi / 811, 0.05, 25.0,
                            np.full(812, reading, dtype=np.float32))
                w.write(conns["/scan"], int(t * 1e9) + 10**6,
                        ts.serialize_cdr(scan_to_ros(types, scan), "sensor_msgs/msg/LaserScan"))


def test_replay_reads_the_odometry_the_scenario_drove_on_and_says_which(
        tmp_path: Path) -> None:
    from sbamp_twin.runtime.replay import read_sensor_log

    bag = tmp_path / "rosbag2_car"
    _write_two_odometry_bag(bag)
    for odom_topics, x0 in ((("/pf/pose/odom", "/odom"), 0.0), (("/odom", "/pf/pose/odom"), 50.0)):
        notes: list[str] = []
        events = read_sensor_log(bag, odom_topics=odom_topics, notes=notes)
        first = next(msg for _, order, msg in events if order == 0)
        assert first.pose.x == x0
        other = "/odom" if x0 == 0.0 else "/pf/pose/odom"
        assert notes == [f"odometry from {odom_topics[0]}; the log also has {other} (choose "
                         "with --odom-topic or the scenario's hardware.odom_topic)"]
    car = load_scenario(ROOT / "scenarios" / "straightaway.yaml").with_overrides(
        hardware={"odom_topic": "/pf/pose/odom"})
    notes = []
    replay_log(bag, car, tmp_path / "replay", notes=notes)
    assert notes[0].startswith("odometry from /pf/pose/odom;")


def test_a_replay_whose_scans_the_safety_layer_refuses_says_so(tmp_path: Path) -> None:
    """A log of a blind lidar (or another lidar than the scenario's safety.lidar): every
    command is zero, and the replay said only how many it wrote."""
    bag = tmp_path / "rosbag2_blind"
    _write_two_odometry_bag(bag, reading=np.nan)
    notes: list[str] = []
    replay_log(bag, load_scenario(ROOT / "scenarios" / "straightaway.yaml"),
               tmp_path / "replay", notes=notes)
    assert notes[-1] == ("the safety layer refused 15 of 15 scan messages (too few valid "
                         "beams 15): the car is held at zero speed without them")
    commands = np.loadtxt(tmp_path / "replay" / "commands.csv", delimiter=",", skiprows=1)
    assert np.all(commands[:, 1] == 0.0)
