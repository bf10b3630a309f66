"""run.mcap: read back with two independent readers (rosbags AnyReader, mcap_ros2)."""

from __future__ import annotations

from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pytest
import yaml

from sbamp_twin.hardware.convert import ros2_typestore, scan_from_ros, stamp_to_time
from sbamp_twin.messages import Pose2D
from sbamp_twin.recording.mcap import TOPICS, McapRecorder

EXPECTED_TYPES = {
    "/scan": "sensor_msgs/msg/LaserScan",
    "/odom": "nav_msgs/msg/Odometry",
    "/drive": "ackermann_msgs/msg/AckermannDriveStamped",
    "/rrt_path": "nav_msgs/msg/Path",
    "/occupancy_grid": "nav_msgs/msg/OccupancyGrid",
    "/next_waypoint": "geometry_msgs/msg/PointStamped",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
}


def _record(
    tmp_path: Path, frames, scene, steps: int = 120, every_n: int = 1
) -> tuple[Path, Counter[str]]:
    rec = McapRecorder(tmp_path, every_n=every_n)
    rec.begin(scene)
    counts = frames(rec, steps, np.random.default_rng(3))
    rec.close()
    return tmp_path / "run.mcap", counts


def _read_anyreader(path: Path) -> dict[str, list]:
    from rosbags.highlevel import AnyReader

    out: dict[str, list] = defaultdict(list)
    with AnyReader([path], default_typestore=ros2_typestore()) as reader:
        for conn in reader.connections:
            assert conn.msgtype == EXPECTED_TYPES.get(conn.topic, conn.msgtype)
        for conn, log_ns, raw in reader.messages():
            out[conn.topic].append((log_ns, reader.deserialize(raw, conn.msgtype)))
    return out


def test_every_topic_deserializes_with_rosbags_in_expected_counts(
    tmp_path: Path, frames, scene
) -> None:
    path, counts = _record(tmp_path, frames, scene)
    msgs = _read_anyreader(path)
    assert len(msgs["/odom"]) == counts["odom"]
    assert len(msgs["/tf"]) == counts["odom"]
    assert len(msgs["/tf_static"]) == 1
    assert len(msgs["/scan"]) == counts["scan"]
    assert len(msgs["/drive"]) == counts["drive"]
    assert len(msgs["/occupancy_grid"]) == counts["grid"]
    assert len(msgs["/rrt_path"]) == counts["plan"]
    assert len(msgs["/next_waypoint"]) == counts["plan"]
    assert len(msgs["/events"]) == counts["event"]


def test_header_stamps_and_log_times_are_monotonic_per_topic(tmp_path: Path, frames, scene) -> None:
    path, _ = _record(tmp_path, frames, scene)
    for topic, items in _read_anyreader(path).items():
        log_times = [t for t, _ in items]
        assert log_times == sorted(log_times), topic
        if topic in ("/tf", "/tf_static"):
            stamps = [m.transforms[0].header.stamp for _, m in items]
        elif topic == "/events":
            continue
        else:
            stamps = [m.header.stamp for _, m in items]
        secs = [stamp_to_time(s.sec, s.nanosec) for s in stamps]
        assert secs == sorted(secs), topic


def test_frames_are_map_base_link_laser(tmp_path: Path, frames, scene) -> None:
    path, _ = _record(tmp_path, frames, scene, steps=30)
    msgs = _read_anyreader(path)
    odom = msgs["/odom"][0][1]
    assert (odom.header.frame_id, odom.child_frame_id) == ("map", "base_link")
    tf = msgs["/tf"][0][1].transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ("map", "base_link")
    static = msgs["/tf_static"][0][1].transforms[0]
    assert (static.header.frame_id, static.child_frame_id) == ("base_link", "laser")
    assert static.transform.translation.x == pytest.approx(scene.car.lidar_x)
    assert msgs["/scan"][0][1].header.frame_id == "laser"
    assert msgs["/occupancy_grid"][0][1].header.frame_id == "map"


def test_scan_ranges_round_trip_including_inf(tmp_path: Path, scene, scan_factory) -> None:
    rec = McapRecorder(tmp_path / "run.mcap")
    rec.begin(scene)
    scan = scan_factory(0.5, np.random.default_rng(11))
    rec.set_time(0.5, 500)
    rec.log_scan(scan, Pose2D(1.0, 2.0, 0.3))
    rec.close()
    ((_, msg),) = _read_anyreader(tmp_path / "run.mcap")["/scan"]
    back = scan_from_ros(msg)
    assert np.isinf(back.ranges).sum() == np.isinf(scan.ranges).sum() > 0
    np.testing.assert_array_equal(back.ranges, scan.ranges)
    assert back.stamp == pytest.approx(0.5)


def test_mcap_ros2_reader_decodes_every_message(tmp_path: Path, frames, scene) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path, counts = _record(tmp_path, frames, scene, steps=60)
    seen: Counter[str] = Counter()
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, _, msg in reader.iter_decoded_messages():
            seen[channel.topic] += 1
            assert schema is not None
            assert schema.name == EXPECTED_TYPES.get(channel.topic, schema.name)
            if channel.topic == "/scan":
                assert len(msg.ranges) == 812
            if channel.topic == "/drive":
                assert msg.drive.speed == pytest.approx(0.5)
    assert seen["/odom"] == counts["odom"]
    assert seen["/drive"] == counts["drive"]
    assert set(seen) <= set(TOPICS)


def test_every_n_thins_scans_and_grids_but_not_odometry(tmp_path: Path, frames, scene) -> None:
    path, counts = _record(tmp_path, frames, scene, steps=120, every_n=3)
    msgs = _read_anyreader(path)
    assert len(msgs["/scan"]) == -(-counts["scan"] // 3)
    assert len(msgs["/occupancy_grid"]) == -(-counts["grid"] // 3)
    assert len(msgs["/odom"]) == counts["odom"]


def test_tf_static_channel_offers_transient_local_qos(tmp_path: Path, frames, scene) -> None:
    from mcap.reader import make_reader

    path, _ = _record(tmp_path, frames, scene, steps=5)
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    qos = {
        ch.topic: yaml.safe_load(ch.metadata["offered_qos_profiles"])[0]
        for ch in summary.channels.values()
    }
    assert qos["/tf_static"]["durability"] == 1  # transient local
    assert qos["/scan"]["durability"] == 2  # volatile


def test_close_twice_is_harmless_and_late_logs_are_ignored(tmp_path: Path, frames, scene) -> None:
    path, counts = _record(tmp_path, frames, scene, steps=10)
    rec = McapRecorder(tmp_path / "second.mcap")
    rec.close()
    rec.close()
    rec.log_event("late", "ignored")
    assert _read_anyreader(tmp_path / "second.mcap") == {}
    assert len(_read_anyreader(path)["/odom"]) == counts["odom"]


def test_close_in_keyboard_interrupt_handler_leaves_readable_file(
    tmp_path: Path, frames, scene
) -> None:
    rec = McapRecorder(tmp_path)
    rec.begin(scene)
    counts: Counter[str] = Counter()
    with pytest.raises(KeyboardInterrupt):
        try:
            counts = frames(rec, 80, np.random.default_rng(5))
            raise KeyboardInterrupt
        finally:
            rec.close()
    msgs = _read_anyreader(tmp_path / "run.mcap")
    assert len(msgs["/odom"]) == counts["odom"] == 80


@pytest.mark.parametrize("seed", [0, 1])
def test_batched_odometry_tf_and_drive_bytes_equal_rosbags_serializer(seed: int) -> None:
    from sbamp_twin.hardware import convert as cv
    from sbamp_twin.messages import DriveCommand, Odometry, Twist2D
    from sbamp_twin.recording import mcap as m

    rng = np.random.default_rng(seed)
    types = cv.RosbagsTypes()
    store = types.typestore
    odoms = [
        Odometry(
            float(t),
            Pose2D(*rng.normal(0, 50, 2), rng.uniform(-3.14, 3.14)),
            Twist2D(*rng.normal(0, 3, 3)),
        )
        for t in rng.uniform(0, 1e4, 20)
    ]
    cmds = [
        DriveCommand(float(t), *rng.normal(0, 2, 2), *rng.normal(0, 1, 2))
        for t in rng.uniform(0, 1e4, 20)
    ]
    proto = cv.odometry_to_ros(types, odoms[0])
    enc = m._FixedLayoutCdr(store, cv.ODOMETRY, proto, m._ODOM_FIELDS)
    got = enc.encode(np.array([m.odometry_row(o) for o in odoms], dtype=np.float64))
    want = [bytes(store.serialize_cdr(cv.odometry_to_ros(types, o), cv.ODOMETRY)) for o in odoms]
    assert got == want
    tf_proto = cv.tf_message_to_ros(
        types, [cv.FrameTransform(0, "map", "base_link", odoms[0].pose)]
    )
    enc = m._FixedLayoutCdr(store, cv.TF_MESSAGE, tf_proto, m._TF_FIELDS)
    got = enc.encode(np.array([m.odometry_row(o)[:6] for o in odoms], dtype=np.float64))
    want = [
        bytes(
            store.serialize_cdr(
                cv.tf_message_to_ros(
                    types, [cv.FrameTransform(o.stamp, "map", "base_link", o.pose)]
                ),
                cv.TF_MESSAGE,
            )
        )
        for o in odoms
    ]
    assert got == want
    proto = cv.drive_to_ros(types, cmds[0])
    enc = m._FixedLayoutCdr(store, cv.ACKERMANN_DRIVE_STAMPED, proto, m._DRIVE_FIELDS)
    got = enc.encode(np.array([m.drive_row(c) for c in cmds], dtype=np.float64))
    want = [
        bytes(store.serialize_cdr(cv.drive_to_ros(types, c), cv.ACKERMANN_DRIVE_STAMPED))
        for c in cmds
    ]
    assert got == want
