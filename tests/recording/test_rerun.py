"""recording.rrd: read back with Rerun's own reader (rerun.chunk.RrdReader)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from sbamp_twin.errors import UserInputError
from sbamp_twin.recording.rerun import RerunRecorder
from sbamp_twin.recording.rerun_convert import POSITION_QUANTUM_M
from sbamp_twin.recording.viewer import open_viewer


def _rows(path: Path) -> Counter[str]:
    from rerun.chunk import RrdReader

    rows: Counter[str] = Counter()  # temporal rows only: static styles are not frames
    for chunk in RrdReader(path).stream().to_chunks():
        if not chunk.is_static:
            rows[chunk.entity_path] += chunk.num_rows
    return rows


def _record(tmp_path: Path, frames, scene, steps: int = 100, every_n: int = 1):
    rec = RerunRecorder(tmp_path, every_n=every_n, full_rate=True)
    rec.begin(scene)
    counts = frames(rec, steps, np.random.default_rng(3))
    rec.close()
    return tmp_path / "recording.rrd", counts


def test_rrd_has_the_expected_entities(tmp_path: Path, frames, scene) -> None:
    from rerun.chunk import RrdReader

    path, counts = _record(tmp_path, frames, scene)
    rows = _rows(path)
    static = {c.entity_path for c in RrdReader(path).stream().to_chunks() if c.is_static}
    assert {"/map/walls/boxes", "/map/centerline", "/map/car/footprint"} <= static
    for entity in (
        "/map/car",
        "/map/odom",
        "/map/scan",
        "/map/grid",
        "/map/plan/tree",
        "/map/plan/path",
        "/map/trail/0000",
        "/map/waypoint",
        "/map/ds/segment",
        "/map/ds/attractor",
        "/map/ds/field",
        "/map/obstacles/boxes",
        "/events",
        "/series/speed/cmd",
        "/series/speed/actual",
        "/series/steering/cmd",
        "/series/lyapunov/V",
        "/series/scalars/clearance",
        "/series/planner/latency_ms",
        "/series/planner/tree_size",
        "/map/events/000",
    ):
        assert rows[entity] > 0, entity
    assert rows["/map/car"] == counts["odom"]
    assert rows["/series/speed/cmd"] == counts["drive"]
    assert rows["/map/plan/tree"] == counts["plan"]


def test_rrd_has_one_scan_frame_per_scan(tmp_path: Path, frames, scene) -> None:
    path, counts = _record(tmp_path, frames, scene)
    assert _rows(path)["/map/scan"] == counts["scan"] > 0


def test_every_n_thins_scans_grids_and_fields(tmp_path: Path, frames, scene) -> None:
    path, counts = _record(tmp_path, frames, scene, every_n=4)
    rows = _rows(path)
    assert rows["/map/scan"] == -(-counts["scan"] // 4)
    assert rows["/map/ds/field"] == -(-counts["drive"] // 4)
    assert rows["/map/grid"] <= -(-counts["grid"] // 4)


def test_blueprint_is_stored_in_the_file(tmp_path: Path, frames, scene) -> None:
    from rerun.chunk import RrdReader

    path, _ = _record(tmp_path, frames, scene, steps=5)
    reader = RrdReader(path)
    (recording,) = reader.recordings()
    assert recording.application_id == "sbamp-twin"
    blueprints = reader.blueprints()
    assert blueprints
    entities = {c.entity_path for c in reader.stream(store=blueprints[-1]).to_chunks()}
    assert any(e.startswith("/view/") for e in entities)
    assert "/viewport" in entities


def test_unchanged_grid_is_logged_once(tmp_path: Path, scene) -> None:
    from sbamp_twin.messages import OccupancyGrid, Pose2D

    rec = RerunRecorder(tmp_path)
    rec.begin(scene)
    data = np.zeros((10, 20), dtype=np.int8)
    for k in range(5):
        rec.set_time(0.25 * k, k)
        rec.log_grid(OccupancyGrid(0.25 * k, 0.1, Pose2D(0.0, 0.0, 0.0), data.copy()))
    rec.close()
    assert _rows(tmp_path / "recording.rrd")["/map/grid"] == 1


def test_close_in_keyboard_interrupt_handler_leaves_readable_file(
    tmp_path: Path, frames, scene
) -> None:
    rec = RerunRecorder(tmp_path, full_rate=True)
    rec.begin(scene)
    counts: Counter[str] = Counter()
    with pytest.raises(KeyboardInterrupt):
        try:
            counts = frames(rec, 60, np.random.default_rng(1))
            raise KeyboardInterrupt
        finally:
            rec.close()
    rec.close()  # idempotent
    assert _rows(tmp_path / "recording.rrd")["/map/scan"] == counts["scan"]


def test_open_viewer_without_recording_names_the_missing_file(tmp_path: Path) -> None:
    with pytest.raises(UserInputError, match=r"recording\.rrd"):
        open_viewer(tmp_path)


def test_changing_grids_are_sent_once_per_period_and_the_last_at_close(
    tmp_path: Path, scene
) -> None:
    from rerun.chunk import RrdReader

    from sbamp_twin.messages import OccupancyGrid, Pose2D

    rec = RerunRecorder(tmp_path, grid_period_s=1.0)
    rec.begin(scene)
    for k in range(10):  # 4 Hz for 2.25 s, every grid different
        rec.set_time(0.25 * k, k)
        data = np.full((10, 20), k, dtype=np.int8)
        rec.log_grid(OccupancyGrid(0.25 * k, 0.1, Pose2D(0.0, 0.0, 0.0), data))
    rec.close()
    steps = []
    for chunk in RrdReader(tmp_path / "recording.rrd").stream().to_chunks():
        if chunk.entity_path == "/map/grid" and not chunk.is_static:
            steps += chunk.to_record_batch().column("step").to_pylist()
    assert sorted(steps) == [0, 4, 8, 9]  # t = 0, 1, 2 s and the final grid


def test_scan_hits_are_the_valid_beams_in_the_map_frame(tmp_path: Path, scene) -> None:
    from rerun.chunk import RrdReader

    from sbamp_twin.messages import Pose2D, Scan

    rng = np.random.default_rng(4)
    rec = RerunRecorder(tmp_path, full_rate=True)
    rec.begin(scene)
    want = []
    for k in range(6):
        n = 50 if k < 3 else 70  # two beam counts and two beam layouts in one batch
        ranges = rng.uniform(0.0, 12.0, n).astype(np.float32)
        ranges[::7] = np.inf
        ranges[1::11] = np.nan
        scan = Scan(0.1 * k, -1.0 - 0.1 * (k % 2), 0.03, 0.05, 10.0, ranges)
        pose = Pose2D(*rng.normal(0, 20, 2), rng.uniform(-3.1, 3.1))
        rec.set_time(0.1 * k, k)
        rec.log_scan(scan, pose)
        want.append(pose.transform_points(scan.points()))
    rec.close()
    got = []
    for chunk in RrdReader(tmp_path / "recording.rrd").stream().to_chunks():
        if chunk.entity_path == "/map/scan" and not chunk.is_static:
            batch = chunk.to_record_batch()
            col = next(c for c in batch.column_names if c.endswith("positions"))
            got += [np.array(p).reshape(-1, 3) for p in batch.column(col).to_pylist()]
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g[:, :2], w, atol=0.5 * POSITION_QUANTUM_M + 1e-5)


def test_small_batches_record_the_same_rows_as_one_batch(tmp_path: Path, frames, scene) -> None:
    (tmp_path / "one").mkdir()
    (tmp_path / "many").mkdir()
    one, _ = _record(tmp_path / "one", frames, scene)
    rec = RerunRecorder(tmp_path / "many", full_rate=True)
    rec.FLUSH_ROWS = 40  # many flushes in the middle of the run
    rec.begin(scene)
    frames(rec, 100, np.random.default_rng(3))
    rec.close()
    assert _rows(tmp_path / "many" / "recording.rrd") == _rows(one)


def test_every_event_keeps_its_own_labelled_marker(tmp_path: Path, scene) -> None:
    from sbamp_twin.messages import Pose2D

    rec = RerunRecorder(tmp_path)
    rec.begin(scene)
    rec.set_time(8.0, 8000)
    rec.log_truth(Pose2D(7.0, 0.0, 0.0), 1.0, 0.0)
    rec.log_event("disturbance", "teleport dy=2 (translation 2.000) at t=8.000 s")
    rec.set_time(14.0, 14000)
    rec.log_truth(Pose2D(9.0, 2.0, 0.0), 1.0, 0.0)
    rec.log_event("collision", "collision at t=14.000 s")
    rec.close()
    from rerun.chunk import RrdReader

    labels = {}
    for chunk in RrdReader(tmp_path / "recording.rrd").stream().to_chunks():
        if chunk.entity_path.startswith("/map/events/"):
            batch = chunk.to_record_batch()
            labels[chunk.entity_path] = batch.column("Points3D:labels").to_pylist()[0][0]
    assert labels == {
        "/map/events/000": "teleport (translation 2.000) @ 8.00 s",
        "/map/events/001": "collision @ 14.00 s",
    }


def test_trail_breaks_where_the_car_was_teleported(tmp_path: Path, scene) -> None:
    from rerun.chunk import RrdReader

    from sbamp_twin.messages import PlanResult, Pose2D

    rec = RerunRecorder(tmp_path)
    rec.trail.PIECE = 8  # several full pieces too
    rec.begin(scene)
    for k in range(400):  # 100 Hz truth at 1 m/s, 2 m sideways at t = 2 s
        t = 0.01 * k
        rec.set_time(t, 10 * k)
        rec.log_truth(Pose2D(t, 2.0 if t >= 2.0 else 0.0, 0.0), 1.0, 0.0)
        if k % 25 == 0:
            rec.log_plan(PlanResult(t, "no_path", None, np.zeros(2), 0, 0, 0.0, np.inf))
    rec.close()
    last: dict[str, np.ndarray] = {}
    for chunk in RrdReader(tmp_path / "recording.rrd").stream().to_chunks():
        if chunk.entity_path.startswith("/map/trail/") and not chunk.is_static:
            strips = chunk.to_record_batch().column("LineStrips3D:strips").to_pylist()
            last[chunk.entity_path] = np.asarray(strips[-1][0])
    assert len(last) > 2
    for strip in last.values():
        steps = np.hypot(*np.diff(strip[:, :2], axis=0).T)
        assert steps.max() < 0.5  # no segment across the 2 m jump
    drawn = np.concatenate(list(last.values()))
    assert drawn[:, 0].max() > 3.8 and {0.0, 2.0} == set(np.round(drawn[:, 1], 6))


def test_ds_field_arrows_are_scaled_to_the_car(tmp_path: Path, scene) -> None:
    from rerun.chunk import RrdReader

    from sbamp_twin.messages import ControllerState, DriveCommand

    rec = RerunRecorder(tmp_path)
    rec.begin(scene)
    vectors = np.array([[3.0, 0.0], [0.0, 1.5], [0.3, 0.4]])
    state = ControllerState(0.0, "sbamp", True, field_points=np.zeros((3, 2)),
                            field_vectors=vectors)
    rec.log_command(DriveCommand(0.0, 1.0, 0.0), state)
    rec.close()
    for chunk in RrdReader(tmp_path / "recording.rrd").stream().to_chunks():
        if chunk.entity_path == "/map/ds/field" and not chunk.is_static:
            drawn = np.asarray(chunk.to_record_batch().column("Arrows3D:vectors").to_pylist()[0])
    lengths = np.hypot(drawn[:, 0], drawn[:, 1])
    assert lengths.max() == pytest.approx(0.5 * scene.car.length, rel=1e-5)
    np.testing.assert_allclose(lengths / lengths.max(), [1.0, 0.5, 0.5 / 3], rtol=1e-5)


def test_recording_is_named_after_the_scenario(tmp_path: Path, scene) -> None:
    import dataclasses

    from rerun.chunk import RrdReader

    named = dataclasses.replace(scene, metadata={"scenario": "demo", "arm": "sbamp", "seed": "3"})
    rec = RerunRecorder(tmp_path)
    rec.begin(named)
    rec.close()
    props = [c for c in RrdReader(tmp_path / "recording.rrd").stream().to_chunks()
             if c.entity_path == "/__properties"]
    names = [v for c in props for col in c.to_record_batch().column_names if "name" in col
             for v in c.to_record_batch().column(col).to_pylist()]
    assert ["demo sbamp seed 3"] in names


def test_default_rates_thin_to_the_viewer_rates_and_keep_the_sample_after_an_event(
    tmp_path: Path, scene, scan_factory
) -> None:
    from sbamp_twin.messages import Pose2D

    rng = np.random.default_rng(0)
    rec = RerunRecorder(tmp_path)
    rec.begin(scene)
    for k in range(30):  # 15 Hz scans for 2 s; an event at t = 1.0 s
        t = k / 15
        rec.set_time(t, k)
        if k == 15:
            rec.log_event("disturbance", "push")
        rec.log_scan(scan_factory(t, rng), Pose2D(0.0, 0.0, 0.0))
    rec.close()
    import pyarrow as pa
    from rerun.chunk import RrdReader

    times = []
    for chunk in RrdReader(tmp_path / "recording.rrd").stream().to_chunks():
        if chunk.entity_path == "/map/scan" and not chunk.is_static:
            times += chunk.to_record_batch().column("sim_time").cast(pa.int64()).to_pylist()
    ks = sorted(round(t * 1e-9 * 15) for t in times)
    assert ks == [0, 4, 8, 12, 15, 19, 23, 27]  # every 0.25 s, and the one at the event
    assert 15 in ks


def test_every_trail_piece_is_queued_whole() -> None:
    """Only the newest piece grows, so queueing looks only at it; no piece is left short."""
    from sbamp_twin.recording.rerun_trail import Trail

    trail = Trail()
    trail.PIECE = 5
    rng = np.random.default_rng(3)
    x = y = 0.0
    for k in range(2000):
        x += 0.01
        if rng.random() < 0.004:
            y += 2.0  # a teleport: a new piece
        trail.add(0.01 * k, x, y, 1.0)
        if rng.random() < 0.02:
            trail.queue(0.01 * k, k)
    trail.queue(20.0, 2000)
    assert len(trail.pieces) > 10
    for (s, e), sent in zip(trail.pieces, trail._sent, strict=True):
        assert sent == (e if e - s >= 2 else 0)
