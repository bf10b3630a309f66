"""Each user mistake the issue lists exits 2 with one line that names what is wrong, and
leaves no file behind (in process, through the real CLI)."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from tests.cli_run import assert_clean_outcome, run_cli

ROOT = Path(__file__).resolve().parents[1]
TINY = """\
name: tiny
track: corridor_5x2
duration_s: 0.25
disturbances:
  - {kind: teleport, at: 0.1, dtheta: 0.2}
record: {rerun: false, mcap: false}
sweep: {trials: 1, parameter: disturbances.0.dtheta, values: [0.2]}
"""


def fails_with(args: list[str], *needles: str) -> str:
    code, text = run_cli(*args)
    assert_clean_outcome(code, text)
    assert code == 2, text
    line = next(line for line in text.splitlines() if line.startswith("error:"))
    for needle in needles:
        assert needle in line, line
    return line


def scenario(tmp_path: Path, text: str = TINY, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("parameter, needle", [
    ("disturbances.3.dtheta", "indices 0..0"),
    ("disturbances.x.dtheta", "'x'"),
    ("disturbances.0.nope", "'nope'"),
    ("disturbances.0.dtheta.deeper", "goes below"),
    ("rates", "not a number"),
    ("disturbances.0./etc/evil", "does not exist"),
])
def test_a_sweep_parameter_path_that_does_not_name_a_number(tmp_path, parameter, needle):
    path = scenario(tmp_path, TINY.replace("disturbances.0.dtheta", f"'{parameter}'"))
    fails_with(["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "1"],
               "sweep.parameter", needle)
    assert not (tmp_path / "out").exists()
    assert not Path("/etc/evil=0.2").exists()


def test_a_sweep_value_the_scenario_refuses_is_named_before_anything_runs(tmp_path):
    path = scenario(tmp_path, TINY.replace("values: [0.2]", "values: [0.2, -5]").replace(
        "disturbances.0.dtheta", "duration_s"))
    fails_with(["sweep", str(path), "--out", str(tmp_path / "out")], "sweep value -5",
               "duration_s")
    assert not (tmp_path / "out").exists()


def test_condition_names_are_sanitised_and_stay_inside_out(tmp_path):
    from sbamp_twin.scenario import load_scenario
    from sbamp_twin.sweep import condition_name, plan_trials

    assert condition_name("a./etc/x", 0.5) == "_etc_x=0.5"
    assert condition_name("a.b", None) == "default"
    assert condition_name("..", 1.0) == "=1"
    out = tmp_path / "out"
    for tr in plan_trials(load_scenario(scenario(tmp_path)), out):
        assert out.resolve() in Path(tr.out_dir).resolve().parents


def test_a_scenario_that_is_not_utf8(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_bytes(TINY.replace("tiny", "caf\xe9").encode("latin-1"))
    fails_with(["run", str(path), "--out", str(tmp_path / "out")], "s.yaml", "UTF-8")


@pytest.mark.parametrize("out", ["a_file", "a_file/run", "/dev/null/run", "x" * 300])
def test_out_naming_a_file_or_an_impossible_directory(tmp_path, out):
    (tmp_path / "a_file").write_text("precious")
    target = out if out.startswith("/") else str(tmp_path / out)
    fails_with(["run", str(scenario(tmp_path)), "--out", target], "--out")
    assert (tmp_path / "a_file").read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "s.yaml"]


def test_a_grid_too_large_to_allocate_is_refused_before_allocating(tmp_path):
    text = TINY + "grid: {resolution: 0.0001}\n"
    fails_with(["run", str(scenario(tmp_path, text)), "--out", str(tmp_path / "out")],
               "grid.resolution")
    assert not (tmp_path / "out").exists()


def test_a_map_whose_resolution_makes_it_kilometres_wide(tmp_path):
    pgm = b"P5\n300 200\n255\n" + bytes([254]) * 60000
    (tmp_path / "m.pgm").write_bytes(pgm)
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 1000000\norigin: [0, 0, 0]\n"
                                     "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    fails_with(["import-map", str(tmp_path / "m.yaml"), "--out", str(tmp_path / "w.xml")],
               "'resolution'")
    assert not (tmp_path / "w.xml").exists()


@pytest.mark.parametrize("content", [b"<foo/>", b"not xml at all \xff", b""])
def test_world_car_xml_pointing_at_a_non_mjcf_file(tmp_path, content):
    (tmp_path / "car.xml").write_bytes(content)
    text = TINY + f"world: {{car_xml: {tmp_path / 'car.xml'}}}\n"
    fails_with(["run", str(scenario(tmp_path, text)), "--out", str(tmp_path / "out")],
               "world.car_xml")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("summary, needle", [
    (b"{not json", "not valid JSON"),
    (b"[]", "'<root>'"),
    (json.dumps({"scenario": "s", "planned": 1, "completed": 1,
                 "trials": [{"condition": "c", "arm": "sbamp", "out_dir": "d",
                             "metrics": "oops"}]}).encode(), "trials.0.metrics"),
    (json.dumps({"scenario": "s", "planned": "many", "completed": 1, "trials": []}).encode(),
     "'planned'"),
])
def test_report_on_a_malformed_summary(tmp_path, summary, needle):
    (tmp_path / "summary.json").write_bytes(summary)
    fails_with(["report", str(tmp_path)], needle)
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def _png_bomb() -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.new("1", (20000, 20000)).save(buf, format="PNG")  # 400 Mpx in ~50 kB
    return buf.getvalue()


def test_a_decompression_bomb_map_image(tmp_path):
    (tmp_path / "m.png").write_bytes(_png_bomb())
    (tmp_path / "m.yaml").write_text("image: m.png\nresolution: 0.05\norigin: [0, 0, 0]\n"
                                     "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    fails_with(["import-map", str(tmp_path / "m.yaml"), "--out", str(tmp_path / "w.xml")],
               "m.png", "pixels")
    (tmp_path / "b.pgm").write_bytes(b"P5\n100000 100000\n255\n" + b"\0" * 100)
    (tmp_path / "b.yaml").write_text((tmp_path / "m.yaml").read_text().replace("m.png",
                                                                                "b.pgm"))
    fails_with(["import-map", str(tmp_path / "b.yaml"), "--out", str(tmp_path / "w.xml")],
               "b.pgm", "pixels")


@pytest.mark.parametrize("value", ["nan", "inf", "-1", "0"])
def test_import_map_refuses_a_wall_height_that_is_not_a_height(tmp_path, value):
    fails_with(["import-map", "any.yaml", "--out", str(tmp_path / "w.xml"),
                "--wall-height", value], "--wall-height")


def test_import_of_a_map_with_many_boxes_warns_about_the_cost(tmp_path, monkeypatch):
    from sbamp_twin.sim import map_import

    monkeypatch.setattr(map_import, "SLOW_SETUP_S", 0.0)
    img = np.full((60, 60), 254, dtype=np.uint8)
    img[::4, ::4] = 0  # 225 isolated occupied cells: 225 boxes
    (tmp_path / "m.pgm").write_bytes(b"P5\n60 60\n255\n" + img.tobytes())
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n"
                                     "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    code, text = run_cli("import-map", str(tmp_path / "m.yaml"), "--out",
                         str(tmp_path / "w.xml"))
    assert code == 0, text
    assert "warning:" in text and "225 wall boxes over 3 m x 3 m" in text, text
    assert "to set up" in text and "--min-cells" in text


def test_a_usage_error_is_one_line_too(tmp_path):
    fails_with(["run", str(scenario(tmp_path)), "--seed", "many"], "--seed",
               "--help")


@pytest.mark.slow
def test_replay_checks_that_the_topics_it_is_told_to_use_exist(tmp_path):
    from sbamp_twin.runtime.sim_runner import run_scenario
    from sbamp_twin.scenario import load_scenario

    path = scenario(tmp_path)
    run_scenario(load_scenario(path).with_overrides(
        record={"rerun": False, "mcap": True, "every_n": 1}), tmp_path / "run")
    log = str(tmp_path / "run" / "run.mcap")
    out = str(tmp_path / "replay")
    fails_with(["replay", log, "--scenario", str(path), "--out", out, "--odom-topic",
                "/nope"], "--odom-topic /nope", "/odom", "/scan")
    fails_with(["replay", log, "--scenario", str(path), "--out", out, "--scan-topic",
                "/lidar"], "--scan-topic /lidar")
    fails_with(["replay", log, "--scenario", str(path), "--out", out, "--odom-topic",
                "/drive"], "/drive carries")
    assert not Path(out).exists()
    code, text = run_cli("replay", log, "--scenario", str(path), "--out", out)
    assert code == 0, text
    assert (Path(out) / "commands.csv").is_file()
