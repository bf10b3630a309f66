"""No user mistake loses a result (property tests, in process).

Hypothesis breaks scenario files, map yamls and command-line arguments. Every example
must either run or exit 2 with one ``error:`` line, never a traceback; nothing may be
written outside --out; and when it fails, an earlier run in the same --out is left
byte-for-byte as it was.
"""

from __future__ import annotations

import contextlib
import functools
import io
import json
import math
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.cli_run import assert_clean_outcome, run_cli

FAST = settings(max_examples=25, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

PLAUSIBLE = st.sampled_from([0.5, 1, 2.5, 0.001, 0.2, "sbamp", "corridor_5x2", True, False])
GARBAGE = st.sampled_from([
    math.nan, math.inf, -math.inf, -1, 0, -1e9, 1e9, 1e300, -0.5, "", "x" * 300, "text",
    "../../../escape", "/", [], {}, None, True, [1, 2, 3], {"a": 1}, "\u00e9\u00e8",
])

EARLIER = {"metrics.json": b'{"earlier": true}\n', "trajectory.csv": b"t,x,y,theta,speed\n",
           "recording.rrd": b"earlier rrd", "run.mcap": b"earlier mcap"}


@contextlib.contextmanager
def workspace() -> Iterator[Path]:
    """A fresh directory as the working directory, with the map cache inside it."""
    old_cwd, old_cache = os.getcwd(), os.environ.get("SBAMP_TWIN_CACHE")
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        os.environ["SBAMP_TWIN_CACHE"] = str(root / "cache")
        os.chdir(root)
        try:
            yield root
        finally:
            os.chdir(old_cwd)
            if old_cache is None:
                os.environ.pop("SBAMP_TWIN_CACHE", None)
            else:
                os.environ["SBAMP_TWIN_CACHE"] = old_cache


def snapshot(root: Path, skip: tuple[Path, ...]) -> dict[str, bytes]:
    out = {}
    for p in root.rglob("*"):
        if p.is_file() and not any(s == p or s in p.parents for s in skip):
            out[str(p.relative_to(root))] = p.read_bytes()
    return out


def earlier_run(out: Path) -> dict[str, bytes]:
    out.mkdir(parents=True, exist_ok=True)
    for name, data in EARLIER.items():
        (out / name).write_bytes(data)
    return dict(EARLIER)


def files_in(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}


def assert_strict_json(path: Path) -> None:
    def refuse(name: str) -> None:
        raise AssertionError(f"{path}: {name} is not JSON")

    json.loads(path.read_text(), parse_constant=refuse)


# -- scenario files ---------------------------------------------------------------------
BASE = {
    "name": "prop",
    "track": "corridor_5x2",
    "duration_s": 0.25,
    "seed": 0,
    "disturbances": [{"kind": "teleport", "at": 0.1, "dy": 0.05}],
    "record": {"rerun": False, "mcap": False},
}
PATHS = [
    "name", "track", "centerline", "duration_s", "seed", "nominal_speed", "start_s", "start",
    "start.x", "arm", "backend", "stop_at_end", "rates.physics_dt", "rates.control_hz",
    "rates.odometry_hz", "rates.planner_period_s", "rates.clearance_hz", "latency.mode",
    "latency.per_iteration_s", "latency.fixed_s", "disturbances", "disturbances.0",
    "disturbances.0.at", "disturbances.0.dy", "disturbances.0.kind", "disturbances.0.frame",
    "disturbances.0.trigger", "campaign", "recovery.timeout_s", "recovery.distance_m",
    "record.every_n", "record.rerun", "sweep.parameter", "sweep.values", "sweep.trials",
    "grid.resolution", "grid.inflation_radius", "planner.max_iterations", "planner.step_size",
    "controller.nominal_speed", "ackermann.max_steering", "safety.max_speed", "lidar.rate_hz",
    "lidar.num_beams", "lidar.range_max", "lidar.noise_std", "odometry.rate_hz",
    "world.car_xml", "world.physics_dt", "hardware.bogus", "bogus_top_level",
]


def set_path(doc: dict[str, Any], dotted: str, value: Any) -> None:
    node: Any = doc
    parts = dotted.split(".")
    for part in parts[:-1]:
        if isinstance(node, list):
            node = node[int(part)]
        else:
            node = node.setdefault(part, {})
    if isinstance(node, list):
        node[int(parts[-1])] = value
    else:
        node[parts[-1]] = value


def delete_path(doc: dict[str, Any], dotted: str) -> None:
    node: Any = doc
    parts = dotted.split(".")
    for part in parts[:-1]:
        node = node[int(part)] if isinstance(node, list) else node.get(part)
        if not isinstance(node, dict | list):
            return
    if isinstance(node, dict):
        node.pop(parts[-1], None)


scenario_edits = st.lists(
    st.one_of(
        st.tuples(st.just("set"), st.sampled_from(PATHS), st.one_of(GARBAGE, PLAUSIBLE)),
        st.tuples(st.just("del"), st.sampled_from(["name", "track", "duration_s",
                                                   "disturbances.0.at", "disturbances.0.kind"]),
                  st.none()),
    ),
    min_size=1, max_size=2)

whole_file = st.sampled_from([
    b"\xff\xfe\x00n\x00a\x00m\x00e",  # UTF-16, not UTF-8
    b"name: prop\ntrack: corridor_5x2\nduration_s: 0.2\ndescription: caf\xe9\n",  # Latin-1
    b"name: [unclosed\n", b"- a list\n- of things\n", b"just text", b"", b"\x00\x01\x02",
    b"name: prop\ntrack: corridor_5x2\nduration_s: .nan\n",
    b"name: prop\ntrack: corridor_5x2\nduration_s: 0.2\nrates: 5\n",
    b"&a [*a]",  # a recursive alias
])


def _check_run(root: Path, scenario: Path) -> None:
    out = root / "out"
    before = earlier_run(out)
    outside_before = snapshot(root, (out, root / "cache"))
    code, text = run_cli("run", str(scenario), "--out", str(out))
    assert_clean_outcome(code, text)
    assert snapshot(root, (out, root / "cache")) == outside_before, "wrote outside --out"
    if code == 2:
        assert files_in(out) == before, "a failed run changed the earlier run's files"
        assert sorted(p.name for p in out.iterdir()) == sorted(before), "left files behind"
    else:
        assert_strict_json(out / "metrics.json")
        names = {p.name for p in out.iterdir()}
        assert "recording.rrd" not in names and "run.mcap" not in names  # the file said no
        assert not [n for n in names if ".partial" in n]


@pytest.mark.slow
@FAST
@given(edits=scenario_edits)
def test_broken_scenario_files_run_or_exit_2_and_keep_the_earlier_run(edits) -> None:
    doc = json.loads(json.dumps(BASE))
    for op, path, value in edits:
        if op == "set":
            set_path(doc, path, value)
        else:
            delete_path(doc, path)
    with workspace() as root:
        scenario = root / "scenario.yaml"
        scenario.write_text(yaml.safe_dump(doc, allow_unicode=True))
        _check_run(root, scenario)


@FAST
@given(data=whole_file)
def test_unreadable_scenario_files_exit_2_naming_the_file(data: bytes) -> None:
    with workspace() as root:
        scenario = root / "scenario.yaml"
        scenario.write_bytes(data)
        out = root / "out"
        before = earlier_run(out)
        code, text = run_cli("run", str(scenario), "--out", str(out))
        assert_clean_outcome(code, text)
        assert code == 2 and "scenario.yaml" in text, text
        assert files_in(out) == before


# -- map yamls --------------------------------------------------------------------------
def _pgm(width: int = 40, height: int = 30) -> bytes:
    img = np.full((height, width), 254, dtype=np.uint8)
    img[0, :] = img[-1, :] = img[:, 0] = img[:, -1] = 0
    return f"P5\n{width} {height}\n255\n".encode() + img.tobytes()


@functools.cache
def png_bomb() -> bytes:
    """A valid PNG of 6000 x 6000 pixels that compresses to a few kB."""
    from PIL import Image

    buf = io.BytesIO()
    Image.new("1", (6000, 6000)).save(buf, format="PNG")
    return buf.getvalue()


MAP = {"image": "map.pgm", "resolution": 0.05, "origin": [-1.0, -0.5, 0.0], "negate": 0,
       "occupied_thresh": 0.65, "free_thresh": 0.196}
MAP_FIELDS = ["image", "resolution", "origin", "origin.0", "negate", "occupied_thresh",
              "free_thresh", "mode"]
IMAGES = st.sampled_from(["good"] * 12 + ["truncated", "pgm_bomb", "png_bomb", "random",
                                          "empty", "text_header"])
MAP_PLAUSIBLE = st.sampled_from([0.1, 1, 0.5, "scale", "raw", "trinary", [0, 0, 0.5]])


@FAST
@given(edits=st.lists(st.tuples(st.sampled_from(MAP_FIELDS),
                               st.one_of(GARBAGE, MAP_PLAUSIBLE, MAP_PLAUSIBLE)), max_size=1),
       dropped=st.lists(st.sampled_from(MAP_FIELDS[:-1]), max_size=1),
       image=IMAGES,
       wall_height=st.sampled_from(["0.3"] * 12 + ["nan", "inf", "-inf", "0", "-1", "1e9",
                                                   "abc", "1e-9"]),
       min_cells=st.sampled_from(["1"] * 8 + ["3", "0", "-4", "x", "99999999999999999999"]))
def test_broken_maps_import_or_exit_2_and_keep_the_earlier_world(
        edits, dropped, image, wall_height, min_cells) -> None:
    doc = json.loads(json.dumps(MAP))
    for path, value in edits:
        if path == "origin.0" and not isinstance(doc.get("origin"), list):
            continue
        set_path(doc, path, value)
    for path in dropped:
        doc.pop(path, None)
    data = {"good": _pgm(), "truncated": _pgm()[:40], "pgm_bomb": b"P5\n200000 200000\n255\n" +
            b"\x00" * 64, "png_bomb": png_bomb(), "random": bytes(range(256)) * 4, "empty": b"",
            "text_header": b"P5\nwide tall\n255\n"}[image]
    with workspace() as root:
        (root / "map.pgm").write_bytes(data)
        (root / "map.yaml").write_text(yaml.safe_dump(doc, allow_unicode=True))
        world = root / "worlds" / "track.xml"
        world.parent.mkdir()
        world.write_bytes(b"<mujoco/> earlier world")
        outside_before = snapshot(root, (world.parent,))
        code, text = run_cli("import-map", "map.yaml", "--out", str(world),
                             "--wall-height", wall_height, "--min-cells", min_cells)
        assert_clean_outcome(code, text)
        assert snapshot(root, (world.parent,)) == outside_before
        assert [p.name for p in world.parent.iterdir()] == ["track.xml"]
        if code == 2:
            assert world.read_bytes() == b"<mujoco/> earlier world"
        else:
            assert b"<mujoco" in world.read_bytes() and b"earlier" not in world.read_bytes()


# -- command-line arguments -------------------------------------------------------------
SCENARIO = """\
name: tiny
track: corridor_5x2
duration_s: 0.25
disturbances:
  - {kind: teleport, at: 0.1, dtheta: 0.2}
record: {rerun: false, mcap: false}
sweep: {trials: 1, parameter: disturbances.0.dtheta, values: [0.2]}
"""
OUT_CHOICES = ["out", "a_file", "a_file/below", "", "x" * 300, "/dev/null/run", "out/../out2"]


@pytest.mark.slow
@FAST
@given(duration=st.sampled_from(["0.2"] * 5 + ["nan", "inf", "-1", "0", "1e9", "zero"]),
       seed=st.sampled_from(["1"] * 4 + ["-1", str(2**70), "1.5"]),
       arm=st.sampled_from([None, None, "sbamp", "rrt_pure_pursuit", "bogus", ""]),
       out=st.sampled_from(["out"] * 6 + OUT_CHOICES),
       record=st.sampled_from([None, "--record", "--no-record"]))
def test_run_arguments_run_or_exit_2(duration, seed, arm, out, record) -> None:
    with workspace() as root:
        (root / "s.yaml").write_text(SCENARIO)
        (root / "a_file").write_text("not a directory")
        args = ["run", "s.yaml", "--duration", duration, "--seed", seed, "--out", out]
        args += ["--arm", arm] if arm is not None else []
        args += [record] if record else []
        before = snapshot(root, ())
        code, text = run_cli(*args)
        assert_clean_outcome(code, text)
        after = snapshot(root, ())
        new = set(after) - set(before)
        if code == 2:
            assert after == before, new
        else:
            target = Path(os.path.normpath(out))
            assert all(target in Path(n).parents for n in new), new
            assert (root / target / "metrics.json").is_file()
            recorded = {"recording.rrd", "run.mcap"} <= {Path(n).name for n in new}
            assert recorded == (record == "--record")


@pytest.mark.slow
@FAST
@given(trials=st.sampled_from(["1"] * 5 + ["0", "-3", "10000000", "x"]),
       workers=st.sampled_from(["1"] * 5 + ["0", "-1", "100000"]),
       executor=st.sampled_from(["local"] * 4 + ["bogus"]),
       parameter=st.sampled_from(["disturbances.0.dtheta"] * 6 + ["disturbances.7.dtheta",
                                  "disturbances.x.dtheta", "disturbances.0./tmp/evil",
                                  "/abs/path", "rates", "disturbances.0.dtheta.deeper",
                                  "name", ""]),
       values=st.sampled_from(["[0.2]"] * 4 + ["[]", "[.nan]", "[1e9]", "[-1, 0.1]"]),
       out=st.sampled_from(["out"] * 6 + OUT_CHOICES))
def test_sweep_arguments_and_parameters_run_or_exit_2_inside_out(
        trials, workers, executor, parameter, values, out) -> None:
    with workspace() as root:
        text = SCENARIO.replace("parameter: disturbances.0.dtheta", f"parameter: '{parameter}'")
        (root / "s.yaml").write_text(text.replace("values: [0.2]", f"values: {values}"))
        (root / "a_file").write_text("not a directory")
        before = snapshot(root, ())
        code, text = run_cli("sweep", "s.yaml", "--out", out, "--trials", trials,
                             "--workers", workers, "--executor", executor, "--arm", "sbamp")
        assert_clean_outcome(code, text)
        after = snapshot(root, ())
        new = set(after) - set(before)
        if code == 2:
            assert after == before, new
        else:
            target = Path(os.path.normpath(out))
            assert new and all(target in Path(n).parents for n in new), new
            assert_strict_json(root / target / "summary.json")
        assert not (Path("/tmp/evil").exists() or Path("/abs").exists())


# -- report on summaries ----------------------------------------------------------------
json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=False),
              st.text(max_size=5)),
    lambda inner: st.one_of(st.lists(inner, max_size=3),
                            st.dictionaries(st.text(max_size=4), inner, max_size=3)),
    max_leaves=10)
GOOD_SUMMARY = {
    "scenario": "s", "source": "s.yaml", "parameter": "disturbances.0.dy", "label": "dy",
    "planned": 2, "completed": 2, "interrupted": False, "wall_time_s": 1.0,
    "trials": [{"condition": c, "value": v, "arm": "sbamp", "seed": 0, "out_dir": "nowhere",
                "metrics": {"collisions": 0, "progress_m": 1.0, "disturbances": []}}
               for c, v in (("dy=0.1", 0.1), ("dy=0.2", 0.2))],
}
SUMMARY_PATHS = ["scenario", "planned", "completed", "trials", "trials.0", "trials.0.condition",
                 "trials.0.value", "trials.0.arm", "trials.0.out_dir", "trials.0.metrics",
                 "trials.0.metrics.collisions", "trials.0.metrics.disturbances", "parameter",
                 "label"]


@FAST
@given(edits=st.lists(st.tuples(st.sampled_from(SUMMARY_PATHS), json_values), max_size=2),
       raw=st.sampled_from([None, b"{", b"\xff\xfe", b"[]", b"null", b"NaN", b"[" * 5000]))
def test_report_on_a_malformed_summary_reports_or_exits_2(edits, raw) -> None:
    doc = json.loads(json.dumps(GOOD_SUMMARY))
    for path, value in edits:
        set_path(doc, path, value)
    with workspace() as root:
        sweep = root / "sweep"
        sweep.mkdir()
        data = raw if raw is not None else json.dumps(doc).encode()
        (sweep / "summary.json").write_bytes(data)
        code, text = run_cli("report", str(sweep))
        assert_clean_outcome(code, text)
        written = {p.name for p in sweep.iterdir()} - {"summary.json"}
        if code == 2:
            assert not written
        else:
            assert "report.md" in written
            assert all(p.parent == sweep for p in sweep.rglob("*"))
