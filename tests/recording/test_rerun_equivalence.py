"""recording.rrd sent the cheap way stores what the plain way would: read back per entity and
component (rows by sim time, their values, the timelines they carry, the Arrow types)."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from sbamp_twin.messages import Pose2D
from sbamp_twin.recording.rerun import RerunRecorder, _short_label
from sbamp_twin.recording.rerun_style import COLOR, RADIUS, Z_MARKER

# (entity, component, static) -> [(sim_time ns, step, Arrow type, value), ...]
Content = dict[tuple[str, str, bool], list[tuple[Any, ...]]]


def rrd_content(path: Path, prefixes: tuple[str, ...] = ("/",)
                ) -> tuple[Content, dict[str, set[tuple[str, ...]]]]:
    """{(entity, component, static): [(sim_time ns, step, Arrow type, value), ...] in time
    order} and {entity: {timeline names of each chunk}} of the recording (not the
    blueprint) for the entities under ``prefixes``."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    content: defaultdict[tuple[str, str, bool], list[tuple[Any, ...]]] = defaultdict(list)
    timelines: dict[str, set[tuple[str, ...]]] = defaultdict(set)
    for chunk in reader.stream(store=reader.recordings()[0]).to_chunks():
        entity = chunk.entity_path
        if not entity.startswith(prefixes) or entity == "/__properties":
            continue
        batch = chunk.to_record_batch()
        kinds = {f.name: (f.metadata or {}).get(b"rerun:kind") for f in batch.schema}
        index = tuple(sorted(n for n, k in kinds.items() if k == b"index"))
        timelines[entity].add(index)
        n = batch.num_rows
        t = (batch.column("sim_time").cast(pa.int64()).to_pylist() if "sim_time" in index
             else [None] * n)
        step = batch.column("step").to_pylist() if "step" in index else [None] * n
        row_id = batch.column(0).to_pylist()
        for name, kind in kinds.items():
            if kind != b"data":
                continue
            typ = str(batch.schema.field(name).type)
            for i, v in enumerate(batch.column(name).to_pylist()):
                if v is not None:
                    content[entity, name, chunk.is_static].append(
                        (t[i], step[i], row_id[i], typ, v))
    ordered: Content = {}
    for key, rows in content.items():
        rows.sort(key=lambda r: (r[0] is None, r[0] or 0, r[1] or 0, r[2]))
        if key[2]:  # static: the last one logged is what the viewer shows
            rows = rows[-1:]
        ordered[key] = [(a, b, typ, v) for a, b, _, typ, v in rows]
    return ordered, dict(timelines)


def test_events_sent_as_columns_store_what_logging_each_one_stored(tmp_path: Path,
                                                                      scene) -> None:
    """Events are buffered and sent at flush; the file holds what ``rec.log`` of a TextLog
    and a Points3D at each event stored (the code this replaced): the same rows, values,
    sim times (rounded to ns as ``set_time`` rounds) and the ``log_time`` timeline."""
    import rerun as rr

    t0 = 1025 * 0.001  # 1e9 * t0 is 1024999999.9999999: set_time rounds it up
    events = [(t0, 1025, "disturbance", "teleport dy=2 (translation 2.000) at t=1.025 s"),
              (t0, 1025, "collision", "collision at t=1.025 s"),  # the same instant
              (14.123, 14123, "disturbance", "spawn_obstacle box (0.3 m) at t=14.123 s")]
    (tmp_path / "new").mkdir()
    rec = RerunRecorder(tmp_path / "new")
    rec.begin(scene)
    for t, step, kind, text in events:
        rec.set_time(t, step)
        rec.log_truth(Pose2D(t, 0.5 * t, 0.0), 1.0, 0.0)
        rec.log_event(kind, text)
    rec.close()

    ref = rr.RecordingStream("sbamp-twin")
    ref.save(tmp_path / "ref.rrd")
    for n, (t, step, kind, text) in enumerate(events):
        color = COLOR["collision"] if kind == "collision" else COLOR["disturbance"]
        ref.set_time("sim_time", duration=t)
        ref.set_time("step", sequence=step)
        ref.log("events", rr.TextLog(f"[{kind}] {text}", level="WARN", color=color))
        ref.log(f"map/events/{n:03d}", rr.Points3D(
            [[t, 0.5 * t, Z_MARKER]], radii=RADIUS["marker"], colors=color,
            labels=_short_label(kind, text, t), show_labels=True))
    ref.flush()
    ref.disconnect()

    prefixes = ("/events", "/map/events/")
    got, got_timelines = rrd_content(tmp_path / "new" / "recording.rrd", prefixes)
    want, want_timelines = rrd_content(tmp_path / "ref.rrd", prefixes)
    assert len(want) == 3 + 3 * 5  # text, level, colour; 5 components per marker
    assert got == want
    assert got_timelines == want_timelines == {
        e: {("log_time", "sim_time", "step")} for e in
        ("/events", "/map/events/000", "/map/events/001", "/map/events/002")}
    # sim_time as set_time rounds it, not truncated
    assert [r[0] for r in got["/events", "TextLog:text", False]] == [
        1025000000, 1025000000, 14123000000]


def test_commands_keep_their_own_ds_reference_rows(tmp_path: Path, scene) -> None:
    """Commands are buffered as typed rows: a command without a DS segment or attractor
    (or without V) has no row there, the others keep their values (float32 inputs too)."""
    from sbamp_twin.messages import ControllerState, DriveCommand

    rec = RerunRecorder(tmp_path, full_rate=True)
    rec.begin(scene)
    refs: list[tuple[float, Any, Any]] = []
    for k in range(6):
        t = 0.1 * k
        seg = None if k == 1 else np.array([[k, 0.5], [k + 2.0, -0.5]],
                                            dtype=np.float32 if k == 4 else np.float64)
        att = None if k in (1, 3) else np.array([k + 1.0, 0.25])
        refs.append((t, seg, att))
        rec.set_time(t, k)
        rec.log_command(DriveCommand(t, 0.5 + k, -0.1 * k), ControllerState(
            t, "sbamp", True, segment=seg, attractor=att,
            lyapunov=float("nan") if k == 2 else 1.0 / (1.0 + k)))
    rec.close()
    got, _ = rrd_content(tmp_path / "recording.rrd", ("/map/ds/", "/series/"))

    seg_rows = got["/map/ds/segment", "LineStrips3D:strips", False]
    assert [r[1] for r in seg_rows] == [0, 2, 3, 4, 5]
    for row, (_, seg, _) in zip(seg_rows, [r for r in refs if r[1] is not None], strict=True):
        np.testing.assert_array_equal(np.array(row[3][0])[:, :2], np.asarray(seg, np.float32))
    att_rows = got["/map/ds/attractor", "Points3D:positions", False]
    assert [r[1] for r in att_rows] == [0, 2, 4, 5]
    for row, (_, _, att) in zip(att_rows, [r for r in refs if r[2] is not None], strict=True):
        np.testing.assert_array_equal(np.array(row[3][0])[:2], np.asarray(att, np.float32))
    v_rows = got["/series/lyapunov/V", "Scalars:scalars", False]
    assert [(r[1], r[3]) for r in v_rows] == [(k, [1.0 / (1.0 + k)]) for k in (0, 1, 3, 4, 5)]
    speed = got["/series/speed/cmd", "Scalars:scalars", False]
    assert [(r[1], r[3]) for r in speed] == [(k, [0.5 + k]) for k in range(6)]


def test_tree_edges_are_drawn_rounded_at_the_tree_height(tmp_path: Path, scene) -> None:
    """Each tree row holds one strip per edge: its two ends rounded to the position quantum
    (float32, as drawn) at ``Z_TREE``; the planner's own array is left as it was."""
    from sbamp_twin.messages import PlanResult
    from sbamp_twin.recording.rerun_convert import POSITION_QUANTUM_M
    from sbamp_twin.recording.rerun_style import Z_TREE

    edges = np.random.default_rng(5).uniform(-3.0, 3.0, (40, 2, 2))
    before = edges.copy()
    rec = RerunRecorder(tmp_path)
    rec.begin(scene)
    rec.set_time(1.0, 1000)
    rec.log_plan(PlanResult(1.0, "no_path", None, np.zeros(2), 10, 41, 0.001, np.inf, edges))
    rec.close()
    np.testing.assert_array_equal(edges, before)
    got, _ = rrd_content(tmp_path / "recording.rrd", ("/map/plan/tree",))
    ((t, step, _, strips),) = got["/map/plan/tree", "LineStrips3D:strips", False]
    drawn = np.array(strips, dtype=np.float64)
    assert (t, step) == (1_000_000_000, 1000) and drawn.shape == (40, 2, 3)
    q = np.float32(POSITION_QUANTUM_M)
    want = np.rint(edges.astype(np.float32) * np.float32(1 / q)) * q
    np.testing.assert_array_equal(drawn[..., :2], want)
    np.testing.assert_array_equal(drawn[..., 2], np.float32(Z_TREE))
