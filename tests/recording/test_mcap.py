"""run.mcap: read back with two independent readers (rosbags AnyReader, mcap_ros2)."""

from __future__ import annotations

from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pytest
import yaml

from sbamp_twin.messages import Pose2D
from sbamp_twin.recording.mcap import SIM_EPOCH_S, TOPICS, McapRecorder
from sbamp_twin.ros.convert import ros2_typestore, scan_from_ros, stamp_to_time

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
    rec = McapRecorder(tmp_path, every_n=every_n, full_rate=True)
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
    assert back.stamp == pytest.approx(SIM_EPOCH_S + 0.5)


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


class _Reference:
    """Serializes what the recorder is given with convert + rosbags, message by message."""

    def __init__(self) -> None:
        from sbamp_twin.ros import convert as cv

        self.cv = cv
        self.types = cv.RosbagsTypes()
        self.out: dict[str, list[bytes]] = defaultdict(list)

    def put(self, topic: str, msg) -> None:
        data = self.types.typestore.serialize_cdr(msg, EXPECTED_TYPES[topic])
        self.out[topic].append(bytes(data))


@pytest.mark.parametrize("seed", [0, 1])
def test_every_recorded_message_has_the_bytes_of_rosbags_serializer(
    tmp_path: Path, scene, seed: int
) -> None:
    from mcap.reader import make_reader

    from sbamp_twin.messages import (
        ControllerState,
        DriveCommand,
        OccupancyGrid,
        Odometry,
        PlanResult,
        Scan,
        Twist2D,
        Waypoint,
    )
    from sbamp_twin.messages import Path as PlanPath

    rng = np.random.default_rng(seed)
    ref = _Reference()
    cv, types = ref.cv, ref.types
    # convert's messages carry raw sim time; every grid, as the reference has them all
    rec = McapRecorder(tmp_path, epoch_s=0, full_rate=True)
    rec.FLUSH_MESSAGES = 37  # several batches and several chunks
    rec.begin(scene)
    t = 0.0
    for k in range(300):
        t += float(rng.uniform(0.001, 40.0))  # large stamps: sec and nanosec both vary
        rec.set_time(t, k)
        pose = Pose2D(*rng.normal(0, 50, 2), rng.uniform(-3.14, 3.14))
        odom = Odometry(t, pose, Twist2D(*rng.normal(0, 3, 3)))
        rec.log_odometry(odom)
        ref.put("/odom", cv.odometry_to_ros(types, odom))
        tf = cv.FrameTransform(t, "map", "base_link", pose)
        ref.put("/tf", cv.tf_message_to_ros(types, [tf]))
        cmd = DriveCommand(t, *rng.normal(0, 2, 2), *rng.normal(0, 1, 2))
        rec.log_command(cmd, ControllerState(t, "sbamp", True))
        ref.put("/drive", cv.drive_to_ros(types, cmd))
        if k % 3 == 0:
            n = int(rng.choice([5, 812]))
            ranges = rng.uniform(0.1, 20, n).astype(np.float32)
            ranges[rng.random(n) < 0.2] = np.inf
            scan = Scan(t, *rng.normal(0, 1, 2), 0.05, 25.0, ranges, 1e-5, 1 / 15)
            rec.log_scan(scan, pose)
            ref.put("/scan", cv.scan_to_ros(types, scan))
        if k % 7 == 0:
            w, h = (int(v) for v in rng.integers(1, 40, 2))
            data = rng.integers(-1, 101, (h, w)).astype(np.int8)
            grid = OccupancyGrid(t, float(rng.uniform(0.01, 1)), Pose2D(*rng.normal(0, 9, 3)), data)
            rec.log_grid(grid)
            ref.put("/occupancy_grid", cv.grid_to_ros(types, grid))
            wp = Waypoint(t, *rng.normal(0, 20, 2), k)
            rec.log_waypoint(wp)
            ref.put("/next_waypoint", cv.waypoint_to_ros(types, wp))
            path = PlanPath(t, rng.normal(0, 10, (int(rng.integers(1, 30)), 2)))
            rec.log_plan(PlanResult(t, "solved", path, path.points[-1], 1, 1, 0.0, 1.0))
            ref.put("/rrt_path", cv.path_to_ros(types, path))
    rec.close()
    got: dict[str, list[bytes]] = defaultdict(list)
    with (tmp_path / "run.mcap").open("rb") as f:
        for _, channel, message in make_reader(f, validate_crcs=True).iter_messages():
            got[channel.topic].append(bytes(message.data))
    for topic, want in ref.out.items():
        assert got[topic] == want, topic


def test_summary_indexes_every_chunk_and_counts_every_message(tmp_path: Path, frames, scene):
    from mcap.reader import NonSeekingReader, make_reader

    rec = McapRecorder(tmp_path, chunk_size=20_000)  # many chunks
    rec.FLUSH_MESSAGES = 50
    rec.begin(scene)
    counts = frames(rec, 200, np.random.default_rng(1))
    rec.close()
    with (tmp_path / "run.mcap").open("rb") as f:
        summary = make_reader(f, validate_crcs=True).get_summary()
    assert summary is not None and summary.statistics is not None
    stats = summary.statistics
    assert len(summary.chunk_indexes) == stats.chunk_count > 3
    topics = {c.id: c.topic for c in summary.channels.values()}
    per_topic = {topics[c]: n for c, n in stats.channel_message_counts.items()}
    assert per_topic["/odom"] == per_topic["/tf"] == counts["odom"]
    assert per_topic["/scan"] == counts["scan"]
    assert stats.message_count == sum(stats.channel_message_counts.values())
    starts = [c.message_start_time for c in summary.chunk_indexes]
    assert starts == sorted(starts)
    with (tmp_path / "run.mcap").open("rb") as f:  # streaming: checks the data-section CRC
        streamed = list(NonSeekingReader(f, validate_crcs=True).iter_messages())
    assert len(streamed) == stats.message_count


def test_stamps_start_at_the_stated_epoch(tmp_path: Path, frames, scene) -> None:
    from mcap.reader import make_reader

    path, _ = _record(tmp_path, frames, scene, steps=20)
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert meta["sbamp_twin.time"]["epoch_unix_s"] == str(SIM_EPOCH_S)
    assert meta["sbamp_twin.time"]["epoch_utc"] == "2000-01-01T00:00:00Z"
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_start_time == SIM_EPOCH_S * 1_000_000_000
    assert all(c.compression == "zstd" for c in summary.chunk_indexes)
    odom = _read_anyreader(path)["/odom"]
    log_ns, first = odom[1]
    assert first.header.stamp.sec == SIM_EPOCH_S  # t = 0.01 s
    assert log_ns == SIM_EPOCH_S * 1_000_000_000 + 10_000_000


def test_grids_wait_a_period_and_the_last_one_is_written_at_close(tmp_path: Path) -> None:
    from sbamp_twin.messages import OccupancyGrid

    rec = McapRecorder(tmp_path, grid_period_s=1.0)
    for k in range(10):  # 4 Hz for 2.25 s, every grid different
        rec.set_time(0.25 * k, k)
        data = np.full((4, 6), k, dtype=np.int8)
        rec.log_grid(OccupancyGrid(0.25 * k, 0.1, Pose2D(0.0, 0.0, 0.0), data))
    rec.close()
    grids = [m for _, m in _read_anyreader(tmp_path / "run.mcap")["/occupancy_grid"]]
    assert [int(m.data[0]) for m in grids] == [0, 4, 8, 9]  # t = 0, 1, 2 s and the last


def test_one_big_batch_is_cut_into_chunks_of_chunk_size(tmp_path: Path, frames, scene) -> None:
    """However the batches fall, chunks end with the record that fills them, and the file
    holds the messages that small batches write, in log-time order."""
    from mcap.reader import NonSeekingReader, make_reader

    def record(directory: Path, batch: int) -> tuple[list, list]:
        directory.mkdir()
        rec = McapRecorder(directory, chunk_size=20_000, full_rate=True)
        rec.FLUSH_MESSAGES = batch
        rec.FLUSH_BYTES = 1 << 40
        rec.begin(scene)
        frames(rec, 200, np.random.default_rng(1))
        rec.close()
        with (directory / "run.mcap").open("rb") as f:
            summary = make_reader(f, validate_crcs=True).get_summary()
        with (directory / "run.mcap").open("rb") as f:  # in file order, CRCs checked
            messages = [(m.log_time, c.topic, m.sequence, bytes(m.data))
                        for _, c, m in NonSeekingReader(f, validate_crcs=True).iter_messages()]
        assert summary is not None
        return messages, summary.chunk_indexes

    small, _ = record(tmp_path / "small", 50)
    big, chunks = record(tmp_path / "big", 1 << 30)
    assert sorted(big) == sorted(small)
    assert [m[0] for m in big] == sorted(m[0] for m in big)
    assert len(chunks) > 3
    largest = max(len(m[3]) for m in big) + 31  # a record: header + payload
    assert all(c.uncompressed_size < 20_000 + largest for c in chunks)
    assert all(c.uncompressed_size >= 20_000 for c in chunks[:-1])
