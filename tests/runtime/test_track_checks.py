"""A scenario checked against its loaded track (runtime/track_checks.py), through the CLI
as a user runs it: start poses, start_s, teleports, localisation jumps and obstacles that
do not fit the map exit 2 with one line naming the field, before anything under --out is
written; on an open and a closed centerline and on a map imported with import-map."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sbamp_twin.errors import ScenarioError
from sbamp_twin.messages import Pose2D
from sbamp_twin.params import CarParams
from sbamp_twin.runtime.track_checks import TrackSpace, check_scenario_on_track, crosses_wall
from sbamp_twin.scenario import _validate
from sbamp_twin.sim.tracks import load_track
from tests.cli_run import assert_clean_outcome, run_cli
from tests.sensors.ring_map import HALF_WIDTH, R_MID, ring_map

EARLIER = {"metrics.json": b'{"earlier": true}\n', "trajectory.csv": b"t,x,y,theta,speed\n"}


def scenario_file(directory: Path, track: str, **fields: object) -> Path:
    doc = {"name": "fit", "track": track, "duration_s": 0.2,
           "record": {"rerun": False, "mcap": False}, **fields}
    path = directory / "fit.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def refused(directory: Path, track: str, field: str, *needles: str, **fields: object) -> str:
    """Run the scenario into a directory holding an earlier run: exit 2, one line naming
    ``field``, the earlier run byte-for-byte as it was, nothing else written."""
    out = directory / "out"
    out.mkdir(exist_ok=True)
    for name, data in EARLIER.items():
        (out / name).write_bytes(data)
    code, text = run_cli("run", str(scenario_file(directory, track, **fields)), "--out", str(out))
    assert_clean_outcome(code, text)
    assert code == 2, text
    line = next(line for line in text.splitlines() if line.startswith("error:"))
    assert f"field '{field}'" in line, line
    for needle in needles:
        assert needle in line, line
    assert {p.name: p.read_bytes() for p in out.iterdir()} == EARLIER
    return line


def runs(directory: Path, track: str, **fields: object) -> None:
    out = directory / "ok"
    code, text = run_cli("run", str(scenario_file(directory, track, **fields)), "--out", str(out))
    assert code == 0, text
    assert (out / "metrics.json").is_file()


# -- the open straightaway (0..40 m) and the closed indoor loop ---------------------------
@pytest.mark.parametrize("start_s", [40.0, 39.9, 1e4])
def test_start_s_past_the_end_of_an_open_centerline(tmp_path, start_s):
    refused(tmp_path, "straightaway", "start_s", "past the end", "39.75", start_s=start_s)


def test_start_s_wraps_on_a_closed_centerline(tmp_path):
    runs(tmp_path, "indoor_loop", start_s=62.08 * 3 + 5.0)


@pytest.mark.parametrize("start, needle", [
    ({"x": 100.0, "y": 0.0}, "outside the map"),
    ({"x": 10.0, "y": 3.6}, "in a wall"),                   # the reference point in a wall
    ({"x": 10.0, "y": 3.4, "theta": 0.0}, "overlaps a wall"),  # half the car in the wall
    ({"x": -2.0, "y": 0.0, "theta": 0.0}, "wall"),  # the rear overhang in the west wall
])
def test_a_start_pose_outside_the_map_or_in_a_wall(tmp_path, start, needle):
    refused(tmp_path, "straightaway", "start", needle, start=start)


@pytest.mark.parametrize("disturbance, field, needle", [
    ({"kind": "teleport", "at": 0.1, "dy": 20.0}, "disturbances.0.dy", "outside the map"),
    ({"kind": "teleport", "at": 0.1, "dx": -90.0}, "disturbances.0.dx", "outside the map"),
    ({"kind": "teleport", "at": 0.1, "dx": 60.0, "frame": "track"}, "disturbances.0.dx",
     "track frame"),
    ({"kind": "pose_jump", "at": 0.1, "duration_s": 1.0, "dy": 5.0}, "disturbances.0.dy",
     "outside the map"),
    ({"kind": "spawn_obstacle", "at": 0.1, "name": "box", "pose": {"x": 100.0, "y": 0.0}},
     "disturbances.0.pose", "outside the map"),
    ({"kind": "spawn_obstacle", "at": 0.1, "name": "box", "pose": {"x": 2.5, "y": 1.05}},
     "disturbances.0.pose", "in a wall"),
])
def test_disturbances_that_land_off_the_map_from_anywhere(tmp_path, disturbance, field, needle):
    earlier = {"kind": "teleport", "at": 0.05, "dy": 0.1}
    line = refused(tmp_path, "corridor_5x2", field.replace(".0.", ".1."), needle,
                   disturbances=[earlier, disturbance])
    assert "corridor_5x2" in line


def test_a_teleport_that_fits_somewhere_runs_and_warns_where_it_does_not(tmp_path):
    # From the centerline (y = 0) dy = 0.9 puts half the car in the north wall, but from
    # the south half of the corridor it fits: the load check lets it through, the run
    # applies it as written and says where it landed.
    out = tmp_path / "ok"
    path = scenario_file(tmp_path, "corridor_5x2",
                         disturbances=[{"kind": "teleport", "at": 0.1, "dy": 0.9}])
    code, text = run_cli("run", str(path), "--out", str(out))
    assert code == 0, text
    assert "disturbances.0" in text and "in a wall" in text, text


def test_a_sweep_value_that_leaves_the_map_is_refused_before_anything_is_written(tmp_path):
    path = scenario_file(tmp_path, "straightaway", start_s=1.0,
                         sweep={"trials": 1, "parameter": "start_s", "values": [1.0, 45.0]})
    code, text = run_cli("sweep", str(path), "--out", str(tmp_path / "sweep"), "--workers", "1")
    assert_clean_outcome(code, text)
    assert code == 2 and "sweep value 45" in text and "field 'start_s'" in text, text
    assert not (tmp_path / "sweep").exists()


# -- a map imported with import-map ---------------------------------------------------------
@pytest.fixture(scope="module")
def ring_track(tmp_path_factory) -> Path:
    """A ring hallway (curved walls) imported as a user would, with a closed centerline."""
    d = tmp_path_factory.mktemp("ring")
    xml = d / "tracks" / "ring.xml"
    code, text = run_cli("import-map", str(ring_map(d)), "--out", str(xml))
    assert code == 0, text
    a = np.linspace(0.0, 2.0 * np.pi, 200, endpoint=False)
    rows = np.column_stack((R_MID * np.cos(a), R_MID * np.sin(a),
                            np.full(200, HALF_WIDTH), np.full(200, HALF_WIDTH)))
    np.savetxt(xml.with_suffix(".csv"), rows, delimiter=",", fmt="%.4f",
               header="x_m, y_m, w_tr_right_m, w_tr_left_m")
    return xml


def test_on_an_imported_map_the_start_must_be_in_the_hallway(tmp_path, ring_track):
    # The disc inside the ring is free and within the map, but the car cannot get there.
    refused(tmp_path, str(ring_track), "start", "outside the free space",
            start={"x": 0.0, "y": 0.0})
    refused(tmp_path, str(ring_track), "start", "in a wall",
            start={"x": R_MID + HALF_WIDTH + 0.07, "y": 0.0})
    refused(tmp_path, str(ring_track), "disturbances.0.pose", "outside the map",
            disturbances=[{"kind": "spawn_obstacle", "at": 0.1, "name": "b",
                           "pose": {"x": 30.0, "y": 0.0}}])
    runs(tmp_path, str(ring_track), start_s=100.0)  # a closed line: wraps


def test_a_centerline_in_another_frame_than_the_map(tmp_path, ring_track):
    shifted = tmp_path / "shifted.csv"
    rows = np.loadtxt(ring_track.with_suffix(".csv"), delimiter=",")
    rows[:, 0] += 50.0  # e.g. the map's origin forgotten
    np.savetxt(shifted, rows, delimiter=",")
    refused(tmp_path, str(ring_track), "centerline", "0% of the centerline",
            centerline=str(shifted))


def _warnings(caplog, scenario_path: Path) -> list[str]:
    from sbamp_twin.scenario import load_scenario

    sc = load_scenario(scenario_path)
    caplog.clear()
    with caplog.at_level("WARNING", logger="sbamp_twin.runtime.track_checks"):
        check_scenario_on_track(sc, load_track(sc.track, centerline=sc.centerline),
                                sc.stack_config())
    return [r.getMessage() for r in caplog.records]


def test_a_line_hugging_a_wall_and_a_start_beside_one_are_warned_about(tmp_path, ring_track,
                                                                      caplog):
    """A race line given as the centerline (no widths: measured from the walls) runs
    0.21 m from the outer wall all the way round: the car (0.155 m half width) cannot
    follow it without braking, and starts 0.06 m from the wall. The hallway's own
    centerline warns of nothing."""
    a = np.linspace(0.0, 2.0 * np.pi, 200, endpoint=False)
    r = R_MID + HALF_WIDTH - 0.21
    line = tmp_path / "race_line.csv"
    np.savetxt(line, np.column_stack((r * np.cos(a), r * np.sin(a))), delimiter=",",
               fmt="%.4f", header="x_m, y_m")
    got = _warnings(caplog, scenario_file(tmp_path, str(ring_track), centerline=str(line)))
    assert len(got) == 2, got
    start, tight = sorted(got, key=lambda m: "along" in m)
    assert "field 'centerline'" in start and "from a wall" in start and "brake" in start
    assert "along 100% of its length" in tight and "race line" in tight
    assert _warnings(caplog, scenario_file(tmp_path, str(ring_track))) == []
    assert _warnings(caplog, scenario_file(tmp_path, "straightaway")) == []


# -- properties -----------------------------------------------------------------------------
CAR = CarParams()
CORRIDOR = (0.0, 5.0, -1.0, 1.0)  # corridor_5x2's free interior: x, y limits inside the walls


def _corners(x: float, y: float, theta: float) -> np.ndarray:
    x0, x1 = -CAR.rear_overhang, CAR.length - CAR.rear_overhang
    local = np.array([[x0, -CAR.half_width], [x1, -CAR.half_width],
                      [x1, CAR.half_width], [x0, CAR.half_width]])
    return Pose2D(x, y, theta).transform_points(local)


def _inside_by(points: np.ndarray, margin: float) -> bool:
    xmin, xmax, ymin, ymax = CORRIDOR
    return bool(np.all((points[:, 0] > xmin + margin) & (points[:, 0] < xmax - margin)
                       & (points[:, 1] > ymin + margin) & (points[:, 1] < ymax - margin)))


@pytest.fixture(scope="module")
def corridor():
    track = load_track("corridor_5x2")
    return track, TrackSpace.of(track)


def _check(track, space, **fields) -> str | None:
    sc = _validate({"name": "p", "track": "corridor_5x2", "duration_s": 1.0, **fields}, "p.yaml")
    try:
        check_scenario_on_track(sc, track, sc.stack_config(), space)
    except ScenarioError as exc:
        return str(exc)
    return None


@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(x=st.floats(-3.0, 8.0), y=st.floats(-3.0, 3.0), theta=st.floats(-math.pi, math.pi))
def test_a_start_pose_is_accepted_exactly_when_the_car_fits_in_the_corridor(
        corridor, x, y, theta):
    """Oracle: the corridor is the rectangle inside its four walls, so a start pose is
    right when all four corners of the footprint lie inside it (checked independently of
    the raster and the wall distances the module uses)."""
    track, space = corridor
    corners = _corners(x, y, theta)
    error = _check(track, space, start={"x": x, "y": y, "theta": theta})
    if _inside_by(corners, 1e-3):
        assert error is None, error
    elif not _inside_by(corners, -1e-3):  # clearly touching or outside the walls
        assert error is not None and "field 'start'" in error


@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(dx=st.floats(-12.0, 12.0), dy=st.floats(-5.0, 5.0))
def test_a_teleport_is_refused_exactly_when_it_fits_from_nowhere(corridor, dx, dy):
    """Oracle: the car drives the centerline x in [0.5, 4.5] anywhere across the 2 m
    corridor, so a map-frame teleport can land well iff that band, shifted by (dx, dy),
    meets the corridor's interior (away from the edges by a cell or two either way)."""
    track, space = corridor
    error = _check(track, space, disturbances=[{"kind": "teleport", "at": 1.0, "dx": dx,
                                                "dy": dy}])
    xmin, xmax, ymin, ymax = CORRIDOR
    gap_x = max(xmin - (4.5 + dx), (0.5 + dx) - xmax)  # > 0: the shifted band misses
    gap_y = max(ymin - (1.0 + dy), (-1.0 + dy) - ymax)
    if max(gap_x, gap_y) < -0.2:
        assert error is None, error
    elif max(gap_x, gap_y) > 0.2:
        assert error is not None and "field 'disturbances.0.d" in error, (dx, dy)


def test_a_campaign_shift_never_goes_through_a_wall(corridor):
    track, _ = corridor
    assert crosses_wall(Pose2D(2.0, 0.8, 0.0), Pose2D(2.0, 1.3, 0.0), track.walls)
    assert not crosses_wall(Pose2D(2.0, -0.5, 0.0), Pose2D(2.0, 0.5, 0.0), track.walls)


placements = st.one_of(
    st.fixed_dictionaries({"start": st.fixed_dictionaries(
        {"x": st.floats(-3.0, 8.0), "y": st.floats(-2.0, 2.0),
         "theta": st.floats(-math.pi, math.pi)})}),
    st.fixed_dictionaries({"start_s": st.floats(0.0, 10.0)}),
    st.fixed_dictionaries({"disturbances": st.tuples(st.fixed_dictionaries(
        {"kind": st.just("teleport"), "at": st.just(0.05), "dx": st.floats(-9.0, 9.0),
         "dy": st.floats(-4.0, 4.0), "frame": st.sampled_from(["map", "track"])}))}),
    st.fixed_dictionaries({"disturbances": st.tuples(st.fixed_dictionaries(
        {"kind": st.just("spawn_obstacle"), "at": st.just(0.05), "name": st.just("b"),
         "pose": st.fixed_dictionaries({"x": st.floats(-3.0, 8.0),
                                        "y": st.floats(-2.0, 2.0)})}))}),
)


@pytest.mark.slow
@settings(max_examples=15, deadline=None, derandomize=True)
@given(fields=placements)
def test_any_placement_on_the_corridor_runs_or_exits_2_naming_its_field(fields):
    """Through the CLI: a start, start_s, teleport or obstacle anywhere around the
    corridor either runs or exits 2 with one line naming the field it put off the map,
    and the earlier run in --out is untouched either way it fails."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        directory = Path(d)
        out = directory / "out"
        out.mkdir()
        for name, data in EARLIER.items():
            (out / name).write_bytes(data)
        path = scenario_file(directory, "corridor_5x2", duration_s=0.1,
                             **{k: list(v) if isinstance(v, tuple) else v
                                for k, v in fields.items()})
        code, text = run_cli("run", str(path), "--out", str(out))
        assert_clean_outcome(code, text)
        if code == 2:
            line = next(line for line in text.splitlines() if line.startswith("error:"))
            assert f"field '{next(iter(fields))}" in line, line
            assert {p.name: p.read_bytes() for p in out.iterdir()} == EARLIER
        else:
            assert (out / "metrics.json").read_bytes() != EARLIER["metrics.json"]


def test_the_free_space_of_a_map_is_rasterised_once_for_trial_after_trial():
    # Each trial of a sweep loads its own Track; the free space (seconds on a big map)
    # comes from the last one when walls, centerline and bounds are the same bit for bit.
    first = TrackSpace.of(load_track("corridor_5x2"))
    assert TrackSpace.of(load_track("corridor_5x2")) is first
    loop = TrackSpace.of(load_track("indoor_loop"))
    assert loop is not first and loop.free.shape != first.free.shape
    assert TrackSpace.of(load_track("corridor_5x2")) is not loop  # rebuilt, equal to the first
    assert np.array_equal(TrackSpace.of(load_track("corridor_5x2")).free, first.free)
