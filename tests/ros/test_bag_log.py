"""Other people's logs: bag directories, and header stamps that are unset or on another clock."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sbamp_twin.errors import UserInputError
from sbamp_twin.ros.bag_log import log_source, message_times


def test_steady_offsets_keep_the_header_stamps() -> None:
    # a car log: scans received 20-30 ms after their stamps, odometry 5 ms
    t = np.arange(0.0, 10.0, 0.01) + 1.7e9
    scan = t[::7]
    times, changes = message_times({
        "/scan": (scan, scan + 0.02 + 0.01 * np.sin(scan)),
        "/odom": (t, t + 0.005)})
    assert changes == []
    np.testing.assert_array_equal(times["/scan"], scan)
    np.testing.assert_array_equal(times["/odom"], t)


def test_a_sim_time_bag_recorded_on_the_wall_clock_keeps_its_stamps() -> None:
    t = np.arange(0.0, 5.0, 0.01)  # use_sim_time: stamps from 0, received at wall time
    times, changes = message_times({"/scan": (t[::5], t[::5] + 1.7e9),
                                    "/odom": (t, t + 1.7e9 + 0.001)})
    assert changes == []
    np.testing.assert_array_equal(times["/odom"], t)


def test_unset_stamps_are_timed_by_receipt_on_the_reference_clock() -> None:
    t = np.arange(0.0, 8.0, 0.01)
    odom_rx = t + 1.7e9 + 0.004  # odometry on sim time, received on the wall clock
    drive_rx = np.arange(0.5, 7.5, 0.05) + 1.7e9 + 0.004
    times, changes = message_times({"/odom": (t, odom_rx),
                                    "/drive": (np.zeros(len(drive_rx)), drive_rx)})
    np.testing.assert_allclose(times["/drive"], drive_rx - 1.7e9 - 0.004, atol=1e-6)
    np.testing.assert_array_equal(times["/odom"], t)
    assert [(c.topic, c.whole_topic, c.messages) for c in changes] == [
        ("/drive", True, len(drive_rx))]
    assert "/drive" in changes[0].describe() and "\n" not in changes[0].describe()


def test_a_log_where_nothing_is_stamped_is_timed_by_receipt() -> None:
    """Drivers that never stamp: every stamp 0. The median offset of such a topic is a
    receive time, and taking it as the reference clock left the messages received
    within a second of the log's middle at t = 0 (100 of 500 odometry messages here)."""
    odom_rx = 1.7e9 + np.arange(0.0, 10.0, 0.02)
    scan_rx = 1.7e9 + np.arange(0.0, 10.0, 1 / 15)
    times, changes = message_times({"/odom": (np.zeros(len(odom_rx)), odom_rx),
                                    "/scan": (np.zeros(len(scan_rx)), scan_rx)})
    np.testing.assert_array_equal(times["/odom"], odom_rx)
    np.testing.assert_array_equal(times["/scan"], scan_rx)
    assert [(c.topic, c.whole_topic) for c in changes] == [("/odom", True), ("/scan", True)]


def test_a_few_stray_stamps_are_retimed_and_the_rest_kept() -> None:
    t = np.arange(0.0, 6.0, 1 / 15) + 1.7e9
    stamps = t.copy()
    stamps[[0, 40]] = [0.0, t[40] + 30.0]  # unset, then a clock jump
    times, changes = message_times({"/scan": (stamps, t + 0.03),
                                    "/odom": (t[::2], t[::2] + 0.01)})
    expected = t.copy()
    expected[[0, 40]] = t[[0, 40]] + 0.03 - 0.01  # receipt on odometry's clock
    np.testing.assert_allclose(times["/scan"], expected, atol=1e-6)
    assert [(c.topic, c.whole_topic, c.messages) for c in changes] == [("/scan", False, 2)]


def test_log_source_takes_files_bag_directories_and_run_directories(tmp_path: Path) -> None:
    with pytest.raises(UserInputError, match="log not found"):
        log_source(tmp_path / "none.mcap")
    with pytest.raises(UserInputError, match=r"not a ROS 2 bag .*no \.mcap files"):
        log_source(tmp_path)
    bag = tmp_path / "rosbag2_2026_12_15"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (bag / "rosbag2_2026_12_15_0.mcap").write_bytes(b"")
    assert log_source(bag) == bag
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.mcap").write_bytes(b"")
    assert log_source(run) == run / "run.mcap"
    (run / "other.mcap").write_bytes(b"")
    with pytest.raises(UserInputError, match=r"2 \.mcap files"):
        log_source(run)


def test_a_killed_recording_with_nothing_before_the_cut_says_so(tmp_path: Path) -> None:
    """rosbags writes a small bag as one chunk: cut, nothing in it can be checked, and the
    error says why in one line (tests/recording/test_mcap_recover.py reads longer logs up
    to the cut)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from sbamp_twin.ros.convert import ros2_typestore
    from sbamp_twin.runtime.replay import read_sensor_log
    from sbamp_twin.sim.calibrate import read_drive_log

    ts = ros2_typestore()
    with Writer(tmp_path / "bag", version=8, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        for k in range(200):
            msg = ts.types["std_msgs/msg/String"](data=f"message {k}")
            w.write(conn, k * 10**7, ts.serialize_cdr(msg, msg.__msgtype__))
    whole = (tmp_path / "bag" / "bag.mcap").read_bytes()
    cut = tmp_path / "killed.mcap"
    cut.write_bytes(whole[: len(whole) * 2 // 3])  # no footer, as after a SIGKILL
    for read in (read_sensor_log, read_drive_log):
        with pytest.raises(UserInputError) as err:
            read(cut)
        message = str(err.value)
        assert "killed.mcap" in message and "no complete message before the cut" in message
        assert "\n" not in message


def test_an_mcap_with_json_channels_beside_the_ros_ones_says_how_to_keep_the_ros_ones(
        tmp_path: Path) -> None:
    """Foxglove's tools write JSON channels into MCAP files; rosbags refuses the whole file
    over their schema encoding (it said only "cannot read as a ROS 2 log ('jsonschema')")."""
    import json

    from mcap.writer import Writer

    from sbamp_twin.messages import Odometry, Pose2D, Twist2D
    from sbamp_twin.ros.convert import RosbagsTypes, odometry_to_ros
    from sbamp_twin.runtime.replay import read_sensor_log
    from sbamp_twin.sim.calibrate import read_drive_log

    types = RosbagsTypes()
    path = tmp_path / "foxglove.mcap"
    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        text, _ = types.typestore.generate_msgdef("nav_msgs/msg/Odometry", ros_version=2)
        odom = w.register_channel("/odom", "cdr", w.register_schema(
            "nav_msgs/msg/Odometry", "ros2msg", text.encode()))
        log = w.register_channel("/log", "json", w.register_schema(
            "foxglove.Log", "jsonschema", json.dumps({"type": "object"}).encode()))
        for k in range(10):
            ns = 1_700_000_000 * 10**9 + k * 20_000_000
            msg = odometry_to_ros(types, Odometry(ns * 1e-9, Pose2D(0.0, 0.0, 0.0), Twist2D()))
            w.add_message(odom, log_time=ns, publish_time=ns,
                          data=types.typestore.serialize_cdr(msg, "nav_msgs/msg/Odometry"))
            w.add_message(log, log_time=ns, publish_time=ns, data=b'{"message": "hi"}')
        w.finish()
    for read in (read_sensor_log, read_drive_log):
        with pytest.raises(UserInputError) as err:
            read(path)
        text = str(err.value)
        assert text.startswith(f"{path}: has channels of jsonschema messages beside the ROS 2")
        assert "mcap filter foxglove.mcap -o ros2_only.mcap -y" in text and "\n" not in text
