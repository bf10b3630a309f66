"""The sweep report's speed-along-the-lap plot (one line per arm, last completed lap)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from sbamp_twin.report import _arc_lengths, _lap_speed_plots


def _trial(root: Path, arm: str, speed: float) -> dict:
    out = root / arm
    out.mkdir(parents=True)
    a = np.linspace(0, 2 * math.pi, 200, endpoint=False)
    line = np.column_stack((5 * np.cos(a), 5 * np.sin(a)))
    (out / "scene.json").write_text(json.dumps({"walls": [], "centerline": line.tolist()}))
    t = np.linspace(0.0, 20.0, 401)
    ang = speed * t / 5.0
    rows = np.column_stack((t, 5 * np.cos(ang), 5 * np.sin(ang), ang + math.pi / 2,
                            np.full_like(t, speed)))
    np.savetxt(out / "trajectory.csv", rows, delimiter=",", header="t,x,y,theta,speed")
    lap_time = 2 * math.pi * 5 / speed
    laps = [{"start_s": 0.0, "lap_time_s": lap_time}]
    return {"out_dir": str(out), "metrics": {"laps": laps}, "value": speed}


def test_lap_speed_plot_is_written_for_closed_track_trials(tmp_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = {("v=2", "sbamp"): [_trial(tmp_path, "sbamp", 2.0)],
              ("v=2", "rrt_pure_pursuit"): [_trial(tmp_path, "rrt_pure_pursuit", 2.5)]}
    out = _lap_speed_plots(tmp_path, groups, ["v=2"], ["sbamp", "rrt_pure_pursuit"], plt)
    assert out == [tmp_path / "lap_speed.png"] and out[0].stat().st_size > 1000


def test_no_plot_without_laps(tmp_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    trial = _trial(tmp_path, "sbamp", 2.0)
    trial["metrics"] = {}
    assert _lap_speed_plots(tmp_path, {("c", "sbamp"): [trial]}, ["c"], ["sbamp"], plt) == []


def test_arc_lengths_on_a_closed_line() -> None:
    a = np.linspace(0, 2 * math.pi, 400, endpoint=False)
    line = np.column_stack((np.cos(a), np.sin(a)))
    s = _arc_lengths(line, np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]]))
    np.testing.assert_allclose(s, [0.0, math.pi / 2, math.pi], atol=1e-3)
