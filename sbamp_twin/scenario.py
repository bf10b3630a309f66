"""Scenario files: one YAML describes a run, validated on load.

A scenario names the track, the start pose, the arm (``sbamp`` or ``rrt_pure_pursuit``),
the duration and seed, the rates and latency model, parameter overrides for each module
of the stack, timed disturbances, a random disturbance campaign and what to record.
Errors name the file and the field and say what is allowed (the CLI prints them on one
line and exits with code 2).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from sbamp_twin.errors import ScenarioError, UserInputError

Arm = Literal["sbamp", "rrt_pure_pursuit", "policy"]
ARMS: tuple[str, ...] = typing.get_args(Arm)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PoseSpec(_Model):
    x: float
    y: float
    theta: float = 0.0


class Rates(_Model):
    """Loop rates in sim time. Physics runs at 1 kHz (``physics_dt``)."""

    physics_dt: float = Field(0.001, gt=0, le=0.01)
    control_hz: float = Field(60.0, ge=10, le=500)
    odometry_hz: float = Field(100.0, gt=0, le=1000)
    planner_period_s: float = Field(0.25, gt=0, le=5.0)
    clearance_hz: float = Field(20.0, gt=0, le=1000)


class Latency(_Model):
    """How long a planning cycle takes in sim time.

    ``model``: deterministic, latency = fixed_s + iterations x per_iteration_s, so a seed
    always gives the same run. Calibrated in the closed loop on a 2-core machine
    (exp3, 300 iterations per cycle with tree reuse): compute p50 3.5 ms, p95 5.6 ms,
    i.e. 12-19 us per iteration; 20 us covers the p95, and ``fixed_s`` stands for taking
    the snapshot and handing the plan over. ``wall``: the measured compute time (not
    reproducible; for studies of the machine itself).
    """

    mode: Literal["model", "wall"] = "model"
    per_iteration_s: float = Field(2.0e-5, ge=0)
    fixed_s: float = Field(0.005, ge=0)


class Teleport(_Model):
    kind: Literal["teleport"]
    at: float = Field(ge=0)
    trigger: Literal["time", "before_planning_cycle"] = "time"
    dx: float = 0.0
    dy: float = 0.0
    dtheta: float = 0.0
    frame: Literal["map", "track"] = "map"  # track: dx along the centerline, dy to its left


class Push(_Model):
    kind: Literal["push"]
    at: float = Field(ge=0)
    trigger: Literal["time", "before_planning_cycle"] = "time"
    impulse: tuple[float, float]  # N s in the map frame
    angular_impulse: float = 0.0


class SpawnObstacle(_Model):
    kind: Literal["spawn_obstacle"]
    at: float = Field(ge=0)
    trigger: Literal["time", "before_planning_cycle"] = "time"
    name: str
    shape: Literal["box", "cylinder"] = "box"
    pose: PoseSpec
    size: tuple[float, float] = (0.15, 0.15)  # half extents (box) or (radius, _) (cylinder)


class MoveObstacle(_Model):
    kind: Literal["move_obstacle"]
    at: float = Field(ge=0)
    trigger: Literal["time", "before_planning_cycle"] = "time"
    name: str
    pose: PoseSpec


class RemoveObstacle(_Model):
    kind: Literal["remove_obstacle"]
    at: float = Field(ge=0)
    trigger: Literal["time", "before_planning_cycle"] = "time"
    name: str


Disturbance = Annotated[
    Teleport | Push | SpawnObstacle | MoveObstacle | RemoveObstacle, Field(discriminator="kind")
]


class Campaign(_Model):
    """Random disturbances drawn from the scenario's seed (the paper's third experiment)."""

    count: int = Field(ge=1, le=1000)
    start_s: float = Field(5.0, ge=0)
    min_spacing_s: float = Field(6.0, gt=0)
    max_spacing_s: float = Field(9.0, gt=0)
    kinds: tuple[Literal["translation", "rotation"], ...] = ("translation", "rotation")
    translation_m: tuple[float, float] = (0.3, 0.8)  # lateral offset magnitude range
    rotation_rad: tuple[float, float] = (0.3, 1.2)  # heading offset magnitude range

    @model_validator(mode="after")
    def _ranges(self) -> Campaign:
        for name in ("translation_m", "rotation_rad"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ValueError(f"{name} must be [low, high] with 0 <= low <= high")
        if self.max_spacing_s < self.min_spacing_s:
            raise ValueError("max_spacing_s must be >= min_spacing_s")
        return self


class Recovery(_Model):
    """When a disturbance counts as recovered: back within ``distance_m`` of the
    centerline (the line the planner's goals lie on) and ``progress_m`` further along it
    than at the disturbance, within ``timeout_s``, without a collision."""

    distance_m: float = Field(0.5, gt=0)
    progress_m: float = Field(0.5, ge=0)
    timeout_s: float = Field(20.0, gt=0)
    # Rates right after a disturbance are reported over this window (the paper's exp. 1).
    window_s: float = Field(3.0, gt=0)


class Record(_Model):
    rerun: bool = True
    mcap: bool = True
    every_n: int = Field(1, ge=1)
    full_rate: bool = False  # every sample in the files, not the viewer rates (bigger, slower)


class Sweep(_Model):
    """What ``sbamp-twin sweep`` varies: ``trials`` seeds per condition and arm; each
    condition overrides one value, addressed by a dotted path into this file."""

    trials: int = Field(1, ge=1)
    arms: tuple[Arm, ...] = ("sbamp", "rrt_pure_pursuit")
    parameter: str | None = None  # e.g. "disturbances.0.dy"
    values: tuple[float, ...] = ()
    label: str | None = None  # axis label for reports, e.g. "lateral teleport dd (m)"


class Scenario(_Model):
    name: str
    description: str = ""
    track: str
    centerline: str | None = None
    start: PoseSpec | None = None
    start_s: float | None = Field(None, ge=0)  # start at this arc length of the centerline
    arm: Arm = "sbamp"
    policy: str | None = None  # arm 'policy': the controller, "module:function" (envs docs)
    backend: Literal["sim", "hardware"] = "sim"
    duration_s: float = Field(gt=0, le=3600)
    seed: int = Field(0, ge=0)
    nominal_speed: float = Field(1.0, gt=0, le=10)
    stop_at_end: bool = True  # end the run when the car reaches the end of an open centerline
    rates: Rates = Rates()
    latency: Latency = Latency()
    grid: dict[str, Any] = {}
    waypoint: dict[str, Any] = {}
    planner: dict[str, Any] = {}
    controller: dict[str, Any] = {}
    pure_pursuit: dict[str, Any] = {}
    ackermann: dict[str, Any] = {}
    safety: dict[str, Any] = {}
    lidar: dict[str, Any] = {}
    odometry: dict[str, Any] = {}
    world: dict[str, Any] = {}
    hardware: dict[str, Any] = {}
    disturbances: tuple[Disturbance, ...] = ()
    campaign: Campaign | None = None
    recovery: Recovery = Recovery()
    record: Record = Record()
    sweep: Sweep = Sweep()
    source: str = ""  # the file it came from (set by load_scenario)

    @model_validator(mode="after")
    def _control_faster_than_planner(self) -> Scenario:
        if 1.0 / self.rates.control_hz >= self.rates.planner_period_s:
            raise ValueError("rates: the control period must be shorter than planner_period_s")
        return self

    def with_overrides(self, **changes: Any) -> Scenario:
        """A validated copy with top-level fields replaced (e.g. arm, seed)."""
        data = self.model_dump()
        data.update(changes)
        return _validate(data, self.source or "<scenario>")

    def with_path_value(self, dotted: str, value: Any) -> Scenario:
        """A validated copy with one nested value replaced, e.g. ``disturbances.0.dy``."""
        data = self.model_dump()
        node: Any = data
        parts = dotted.split(".")
        for part in parts[:-1]:
            node = node[int(part)] if isinstance(node, list | tuple) else node.get(part)
            if node is None:
                raise ScenarioError(f"{self.source}: sweep.parameter '{dotted}' does not exist")
        last = parts[-1]
        if isinstance(node, list):
            node[int(last)] = value
        elif isinstance(node, dict):
            if last not in node:
                raise ScenarioError(f"{self.source}: sweep.parameter '{dotted}' does not exist")
            node[last] = value
        else:
            raise ScenarioError(f"{self.source}: sweep.parameter '{dotted}' is not a value")
        return _validate(data, self.source or "<scenario>")


def _format_error(source: str, exc: ValidationError) -> str:
    err = exc.errors()[0]
    loc = ".".join(str(p) for p in err["loc"] if not str(p).startswith("function-"))
    # Discriminated unions put the tag in the location; drop it for readability.
    for tag in ("teleport", "push", "spawn_obstacle", "move_obstacle", "remove_obstacle"):
        loc = loc.replace(f".{tag}.", ".").removesuffix(f".{tag}")
    msg = err["msg"]
    if err["type"] == "extra_forbidden":
        msg = "unknown field"
    elif err["type"] == "missing":
        msg = "required field is missing"
    more = f" (and {len(exc.errors()) - 1} more)" if len(exc.errors()) > 1 else ""
    return f"{source}: field '{loc or '<root>'}': {msg}{more}"


def _validate(data: Any, source: str) -> Scenario:
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario must be a YAML mapping of fields")
    data = {**data, "source": source}
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(_format_error(source, exc)) from None
    check_overrides(scenario)
    return scenario


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; raises ScenarioError with a one-line message."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"scenario file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not UTF-8 text (byte {exc.start}); save the scenario "
                            "as UTF-8") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ScenarioError(f"{path}: not valid YAML{where}") from None
    return _validate(data, str(path))


# -- module parameter sections -------------------------------------------------------------
def _coerce(value: Any, annotation: Any) -> Any:
    """Coerce a YAML value to a dataclass field's annotated type; ValueError says why not."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        reasons = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg)
            except ValueError as exc:
                reasons.append(str(exc))
        raise ValueError(reasons[0] if reasons else f"invalid value {value!r}")
    if origin is Literal:
        if value not in args:
            allowed = ", ".join(repr(a) for a in args)
            raise ValueError(f"{value!r} is not allowed (allowed: {allowed})")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ValueError(f"expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0]) for v in value)
        if len(value) != len(args):
            raise ValueError(f"expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(v, a) for v, a in zip(value, args, strict=True))
    if annotation is bool:
        if not isinstance(value, bool):
            raise ValueError(f"expected true or false, got {value!r}")
        return value
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"expected an integer, got {value!r}")
        return value
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"expected a number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ValueError(f"expected a finite number, got {value!r}")
        return float(value)
    if annotation is str and not isinstance(value, str):
        raise ValueError(f"expected text, got {value!r}")
    return value


def apply_overrides(base: Any, overrides: dict[str, Any], path: str, source: str = "") -> Any:
    """``dataclasses.replace`` with checked names and types; nested dataclasses merge.

    Errors read ``SOURCE: field 'PATH.KEY': reason``.
    """
    if not overrides:
        return base
    fields = {f.name for f in dataclasses.fields(base)}
    hints = typing.get_type_hints(type(base))
    changes: dict[str, Any] = {}
    for key, value in overrides.items():
        where = f"{source}: field '{path}.{key}'"
        if key not in fields:
            raise ScenarioError(f"{where}: unknown field (allowed: {', '.join(sorted(fields))})")
        current = getattr(base, key)
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            changes[key] = apply_overrides(current, value, f"{path}.{key}", source)
            continue
        try:
            changes[key] = _coerce(value, hints[key])
        except ValueError as exc:
            raise ScenarioError(f"{where}: {exc}") from None
    try:
        return dataclasses.replace(base, **changes)
    except ScenarioError:
        raise
    except (ValueError, TypeError, UserInputError) as exc:  # __post_init__ refused a value
        raise ScenarioError(f"{source}: field '{path}': {exc}") from None


def check_overrides(scenario: Scenario) -> None:
    """Validate every module section against its config dataclass (at load time)."""
    from sbamp_twin.runtime.config import stack_config_from_scenario

    stack_config_from_scenario(scenario)
