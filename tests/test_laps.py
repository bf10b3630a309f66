from __future__ import annotations

import math

import pytest

from sbamp_twin.laps import LapMetrics


def test_laps_close_at_each_multiple_of_the_track_length():
    laps = LapMetrics(track_length_m=10.0)
    v, w = 2.0, 0.5  # m/s, rad/s: lateral acceleration 1 m/s^2
    aeb = 0
    for i in range(131):  # 13 s at 10 Hz: 26 m, two laps and a bit
        t = 0.1 * i
        laps.on_sample(t, progress_m=v * t, distance_m=v * t, speed=v, yaw_rate=w)
        if i == 70:
            aeb += 1  # one AEB episode in the second lap
        laps.on_aeb_episodes(aeb)
        laps.on_clearance(1.0 - 0.001 * i)
    out = laps.summary()
    assert out["laps_completed"] == 2
    first, second = out["laps"]
    assert first["lap_time_s"] == pytest.approx(5.0) and second["lap_time_s"] == pytest.approx(5.0)
    assert second["start_s"] == pytest.approx(5.0)
    assert first["mean_speed"] == pytest.approx(2.0) and second["max_speed"] == pytest.approx(2.0)
    assert first["max_lateral_accel"] == pytest.approx(1.0)
    assert (first["aeb_episodes"], second["aeb_episodes"]) == (0, 1)
    assert second["min_clearance_m"] == pytest.approx(0.901)  # last sample before t = 10 s
    assert out["best_lap_time_s"] == pytest.approx(5.0)
    assert out["max_aeb_episodes_per_lap"] == 1


def test_no_lap_before_the_car_has_gone_round():
    laps = LapMetrics(track_length_m=100.0)
    laps.on_sample(0.0, 0.0, 0.0, 1.0, 0.0)
    laps.on_sample(1.0, 1.0, 1.0, 1.0, 0.0)
    out = laps.summary()
    assert out["laps_completed"] == 0 and out["best_lap_time_s"] is None
    assert not math.isnan(out["flying_lap_mean_speed"] or 0.0)
