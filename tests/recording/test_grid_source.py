"""Grids offered lazily (``log_grid_from``): built only when a recorder keeps one, once for
both recorders, the final map at close; big maps at a lower rate; a recorded run gives the
unrecorded run's metrics and the same recording on every run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sbamp_twin.messages import OccupancyGrid, Pose2D
from sbamp_twin.recording.base import GRID_CELLS_PER_S, MultiRecorder, grid_period
from sbamp_twin.recording.mcap import McapRecorder
from sbamp_twin.recording.rerun import RerunRecorder

ROOT = Path(__file__).resolve().parents[2]


class Source:
    """A mapper stand-in: each build is a new grid whose cells hold the build count."""

    def __init__(self, shape: tuple[int, int] = (10, 20)) -> None:
        self.shape = shape
        self.stamps: list[float] = []

    def __call__(self, stamp: float) -> OccupancyGrid:
        self.stamps.append(stamp)
        data = np.full(self.shape, len(self.stamps), dtype=np.int8)
        return OccupancyGrid(stamp, 0.1, Pose2D(0.0, 0.0, 0.0), data)


def _offer(rec, source: Source, n: int, dt: float = 0.25) -> None:
    for k in range(n):  # planning cycles at 4 Hz
        rec.set_time(dt * k, k)
        rec.log_grid_from(source)
    rec.set_time(dt * n, n)  # the run ends a tick later


def _rrd_grid_steps(path: Path) -> list[int]:
    from rerun.chunk import RrdReader

    steps: list[int] = []
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path == "/map/grid" and not chunk.is_static:
            steps += chunk.to_record_batch().column("step").to_pylist()
    return sorted(steps)


def _mcap_grids(path: Path) -> list:
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == "/occupancy_grid"]
        return [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]


def test_rerun_builds_only_the_grids_it_keeps_and_the_final_map_at_close(
    tmp_path: Path, scene
) -> None:
    source = Source()
    rec = RerunRecorder(tmp_path)
    rec.begin(scene)
    _offer(rec, source, 10)  # 2.25 s of cycles: kept at t = 0, 1, 2 s
    assert source.stamps == [0.0, 1.0, 2.0]
    rec.close()
    assert source.stamps == [0.0, 1.0, 2.0, 2.5]  # the map as it is at the end
    assert _rrd_grid_steps(tmp_path / "recording.rrd") == [0, 4, 8, 10]


def test_mcap_builds_only_the_grids_it_keeps_and_the_final_map_at_close(tmp_path: Path) -> None:
    source = Source((4, 6))
    rec = McapRecorder(tmp_path)
    _offer(rec, source, 10)
    rec.close()
    assert source.stamps == [0.0, 1.0, 2.0, 2.5]
    grids = _mcap_grids(tmp_path / "run.mcap")
    assert [int(g.data[0]) for g in grids] == [1, 2, 3, 4]
    assert grids[-1].header.stamp.nanosec == 500_000_000  # stamped at the end, 2.5 s


def test_full_rate_mcap_keeps_every_grid(tmp_path: Path) -> None:
    source = Source((4, 6))
    rec = McapRecorder(tmp_path, full_rate=True)
    _offer(rec, source, 6)
    rec.close()
    assert len(source.stamps) == 6
    assert len(_mcap_grids(tmp_path / "run.mcap")) == 6


def test_both_recorders_share_one_build_per_instant(tmp_path: Path, scene) -> None:
    source = Source()
    rec = MultiRecorder([RerunRecorder(tmp_path), McapRecorder(tmp_path)])
    rec.begin(scene)
    _offer(rec, source, 10)
    rec.close()
    assert source.stamps == [0.0, 1.0, 2.0, 2.5]
    assert _rrd_grid_steps(tmp_path / "recording.rrd") == [0, 4, 8, 10]
    assert len(_mcap_grids(tmp_path / "run.mcap")) == 4


def test_big_maps_are_recorded_less_often_but_the_last_one_at_close(
    tmp_path: Path, scene
) -> None:
    side = 420  # 176,400 cells: one grid per 2.9 s
    period = grid_period(1.0, side * side)
    assert period == pytest.approx(side * side / GRID_CELLS_PER_S)
    assert 2.0 < grid_period(1.0, 400 * 400) < 3.0  # a 20 m rolling window: every 2-3 s
    assert grid_period(1.0, 200 * 200) == 1.0  # a small map at 1 Hz
    source = Source((side, side))
    rec = MultiRecorder([RerunRecorder(tmp_path), McapRecorder(tmp_path)])
    rec.begin(scene)
    _offer(rec, source, 24)  # 6 s of cycles
    rec.close()
    kept = [0.0, 3.0]  # the first cycle at least ``period`` after the last kept
    assert source.stamps == [*kept, 6.0]
    assert _rrd_grid_steps(tmp_path / "recording.rrd") == [0, 12, 24]
    assert len(_mcap_grids(tmp_path / "run.mcap")) == 3


def test_the_first_grid_after_an_event_is_recorded_at_once_by_both(tmp_path: Path, scene) -> None:
    source = Source((420, 420))  # one grid per 2.9 s
    rec = MultiRecorder([RerunRecorder(tmp_path), McapRecorder(tmp_path)])
    rec.begin(scene)
    for k in range(8):  # planning cycles at 4 Hz; a disturbance at 1.25 s
        rec.set_time(0.25 * k, k)
        if k == 5:
            rec.log_event("disturbance", "push")
        rec.log_grid_from(source)
    rec.set_time(2.0, 8)
    rec.close()
    assert source.stamps == [0.0, 1.25, 2.0]  # one build per stamp for both; the end
    assert _rrd_grid_steps(tmp_path / "recording.rrd") == [0, 5, 8]
    assert len(_mcap_grids(tmp_path / "run.mcap")) == 3


def _recorded_run(out: Path | None, duration: float = 3.0) -> dict:
    from sbamp_twin.metrics import without_wall_clock
    from sbamp_twin.runtime.sim_runner import run_scenario
    from sbamp_twin.scenario import load_scenario

    sc = load_scenario(ROOT / "scenarios" / "straightaway.yaml").with_overrides(
        duration_s=duration, stop_at_end=False)
    res = run_scenario(sc, out, record=out is not None)
    return without_wall_clock(res.metrics)


def _rrd_content(path: Path) -> list[str]:
    """Every row of every chunk as text: entity, times, components (row ids, chunk ids and
    how the SDK's batcher cut rows into chunks differ from run to run), but the planner's
    measured latency."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    rows = []
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path == "/series/planner/latency_ms":
            continue  # the planner's wall-clock compute time, as in metrics' WALL_CLOCK_KEYS
        batch = chunk.to_record_batch()
        cols = []
        for name in batch.schema.names:
            if "RowId" in name or "row_id" in name or name == "RecordingInfo:start_time":
                continue  # identities and the wall-clock time the file was made
            col = batch.column(name)
            if pa.types.is_duration(col.type):
                col = col.cast(pa.int64())
            cols.append((name, col.to_pylist()))
        for i in range(batch.num_rows):
            rows.append(repr((chunk.entity_path, [(n, v[i]) for n, v in cols])))
    return sorted(rows)


def _mcap_content(path: Path) -> list[tuple[int, int, bytes]]:
    from mcap.reader import make_reader

    with path.open("rb") as f:
        return [(c.id, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages()]


@pytest.mark.slow
def test_a_recorded_run_has_the_unrecorded_metrics_and_the_same_recording_every_time(
    tmp_path: Path,
) -> None:
    plain = _recorded_run(None)
    first = _recorded_run(tmp_path / "a")
    second = _recorded_run(tmp_path / "b")
    assert first == plain and second == plain
    assert _mcap_content(tmp_path / "a" / "run.mcap") == _mcap_content(tmp_path / "b" / "run.mcap")
    assert _rrd_content(tmp_path / "a" / "recording.rrd") == _rrd_content(
        tmp_path / "b" / "recording.rrd")


@pytest.mark.parametrize("full_rate, every", [(False, 12), (True, 6)])
def test_the_ds_field_is_sampled_no_more_often_than_the_recording_keeps_it(
    full_rate: bool, every: int
) -> None:
    from sbamp_twin.recording.base import FIELD_PERIOD_S
    from sbamp_twin.runtime.sim_runner import SimRun
    from sbamp_twin.scenario import load_scenario

    sc = load_scenario(ROOT / "scenarios" / "straightaway.yaml")
    sc = sc.with_overrides(record={**sc.record.model_dump(), "full_rate": full_rate})
    assert sc.stack_config().controller.field_every_n_steps == 6  # the controller's 10 Hz
    sim = SimRun(sc, None, record_fields=True)
    assert sim.stack.config.controller.field_every_n_steps == every
    assert every / sc.rates.control_hz >= (0.1 if full_rate else FIELD_PERIOD_S) - 1e-9
    assert SimRun(sc, None, record_fields=False).stack.config.controller.field_every_n_steps == 0
