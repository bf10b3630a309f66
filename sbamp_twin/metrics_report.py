"""The typed model of ``metrics.json``: what one run reports (docs/metrics.md).

``RunMetricsReport.model_validate(json.loads(path.read_text()))`` reads a run's file;
``RunResult.report`` gives the same for a run in Python. Rates are per second of sim
time, times in seconds, lengths in metres; ``None`` (JSON null) means "not measured"
(e.g. no planning cycle, no disturbance). Keys added later by newer versions are kept
(``extra="allow"``), so an old script can read a new file.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from sbamp_twin.messages import Arm

DisturbanceFailure = Literal["collision", "timeout", "run_ended"]


class _Report(BaseModel):
    model_config = ConfigDict(extra="allow", frozen=True, use_attribute_docstrings=True)


class DisturbanceOutcome(_Report):
    kind: str
    """translation, rotation, push, spawn_obstacle, ... (the disturbance's kind)."""
    magnitude: float
    """m for translations, rad for rotations, N s for pushes, 0 for obstacle events."""
    t: float
    """s, when it happened."""
    recovered: bool
    """Back near the centerline and making progress within the timeout, no collision."""
    time_to_recover_s: float | None
    failure: DisturbanceFailure | None
    """Why it did not recover (None if it did)."""


class CommandJump(_Report):
    speed: float
    """m/s, the largest change of commanded speed between two control steps."""
    steering: float
    """rad, the same for the steering angle."""


class SafetyReport(_Report):
    steps: dict[str, int]
    """Control steps on which each intervention kind changed the command."""
    episodes: dict[str, int]
    """Onsets of each kind ("AEB fired twice")."""
    stops: dict[str, int] = Field(default_factory=dict)
    """Stop episodes by named reason (scan_timeout, aeb, ...)."""
    rejected: dict[str, int] = Field(default_factory=dict)
    """Refused scans and odometry by reason."""


class RunMetricsReport(_Report):
    """One run's ``metrics.json``."""

    scenario: str
    track: str
    arm: Arm
    seed: int
    interrupted: bool = False
    """True if the run was stopped (Ctrl-C, SIGTERM) before its end."""
    duration_s: float
    """s of sim time that ran."""
    sim_steps: int
    distance_m: float
    """m driven (true pose)."""
    progress_m: float
    """m of progress along the centerline."""
    collisions: int
    """Collision episodes of the chassis with anything but the floor."""
    min_clearance_m: float | None
    """m, the smallest true clearance of the footprint to walls and obstacles."""
    disturbances: list[DisturbanceOutcome]
    disturbances_recovered: int
    recovery_rate: float | None
    """Share of the disturbances recovered (None without disturbances)."""
    planner_cycles: int
    planner_solved: int
    planner_solution_rate_hz: float
    valid_command_rate_hz: float
    """Commands per second that tracked a valid reference (the paper's rate)."""
    command_rate_hz: float
    planner_latency_p50_s: float | None
    """s of sim time from a planning cycle's start to its plan's delivery (median)."""
    planner_latency_p95_s: float | None
    planner_compute_p50_s: float | None
    """s of wall-clock compute per cycle (median; not reproducible)."""
    planner_compute_p95_s: float | None
    tracking_error_rms_m: float | None
    """m, RMS distance of the car from its reference path."""
    post_disturbance_planner_solution_rate_hz: float | None = None
    post_disturbance_valid_command_rate_hz: float | None = None
    post_disturbance_window_s: float | None = None
    max_command_jump: CommandJump
    wall_time_s: float
    """s of wall clock (not reproducible)."""
    real_time_factor: float | None
    safety_interventions: SafetyReport
    policy: str | None = None
    """The outside controller of arm 'policy' ("module:function")."""


def metrics_schema() -> dict[str, object]:
    """The JSON schema of metrics.json (docs/metrics.md is generated from it)."""
    schema = RunMetricsReport.model_json_schema()
    schema["title"] = "sbamp-twin metrics.json"
    return schema
