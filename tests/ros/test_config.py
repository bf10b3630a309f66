"""The hardware: section, the topic table and the message-package builder's checks."""

from __future__ import annotations

import pytest

from sbamp_twin.errors import HardwareUnavailableError, ScenarioError
from sbamp_twin.ros import build_msgs
from sbamp_twin.ros.config import HardwareConfig, hardware_config
from sbamp_twin.ros.topics import TOPICS, topic


def test_defaults_are_f1tenth_systems_names_and_every_row_resolves() -> None:
    hw = HardwareConfig()
    names = {spec.field: spec.name(hw) for spec in TOPICS}
    assert names["scan_topic"] == "/scan" and names["drive_topic"] == "/drive"
    assert names["pf_odom_topic"] == "/pf/pose/odom"
    for spec in TOPICS:
        if spec.f1tenth_system != "-":
            assert spec.name(hw) == spec.f1tenth_system, spec
    # mirror images: the stack publishes only /drive, the car everything else
    assert [s.field for s in TOPICS if s.publisher == "stack"] == ["drive_topic"]
    assert topic("map_topic").qos == topic("tf_static_topic").qos == "latched"


def test_bad_hardware_fields_name_the_field() -> None:
    with pytest.raises(ScenarioError, match=r"car.yaml: hardware.scan_topic: .*topic name"):
        hardware_config({"scan_topic": ""}, "car.yaml")
    with pytest.raises(ScenarioError, match=r"hardware.bridge.drive_timeout_s"):
        hardware_config({"bridge": {"drive_timeout_s": 0}}, "car.yaml")
    with pytest.raises(ScenarioError, match=r"hardware.bogus: Extra inputs"):
        hardware_config({"bogus": 1}, "car.yaml")
    # strict and finite, as every other section of a scenario
    with pytest.raises(ScenarioError, match=r"hardware.bridge.drive_timeout_s: .*finite"):
        hardware_config({"bridge": {"drive_timeout_s": float("inf")}}, "car.yaml")
    with pytest.raises(ScenarioError, match=r"hardware.qos_depth: .*integer"):
        hardware_config({"qos_depth": "10"}, "car.yaml")
    assert hardware_config({"odom_topic": "/pf/pose/odom"}, "x").odom_topic == "/pf/pose/odom"
    # a bare YAML on/off is a boolean
    assert hardware_config({"use_sim_time": False}, "x").use_sim_time == "off"
    assert hardware_config({"use_sim_time": True}, "x").use_sim_time == "on"


def test_missing_build_tools_are_one_line_errors(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(HardwareUnavailableError, match=r"cmake not found \(install it"):
        build_msgs.check_build_tools()


def test_the_cache_key_follows_the_message_definitions(monkeypatch: pytest.MonkeyPatch) -> None:
    key = build_msgs._cache_key()
    monkeypatch.setattr(build_msgs, "BUILD_RECIPE_VERSION", "changed")
    assert build_msgs._cache_key() != key
