"""Which scenario an environment runs: a YAML path, a ``Scenario``, or the default."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sbamp_twin.scenario import Scenario, _validate, load_scenario

DEFAULT: dict[str, Any] = {
    "name": "indoor_loop_env",
    "description": "The indoor loop for 60 s, no disturbances: the environments' default.",
    "track": "indoor_loop",
    "duration_s": 60.0,
    "seed": 0,
    "record": {"rerun": False, "mcap": False},
}
"""The default scenario of ``SbampTwin-v0`` and ``make_dm_env()``."""


def default_scenario() -> Scenario:
    return _validate(dict(DEFAULT), "<default environment scenario>")


def resolve_scenario(scenario: str | Path | Scenario | None,
                     overrides: dict[str, Any] | None = None) -> Scenario:
    """The scenario to run, with top-level ``overrides`` applied (validated)."""
    if scenario is None:
        sc = default_scenario()
    elif isinstance(scenario, Scenario):
        sc = scenario
    else:
        sc = load_scenario(scenario)
    return sc.with_overrides(**overrides) if overrides else sc
