"""Scenario files: one YAML describes a run, validated on load into one typed tree.

A scenario names the track, the start pose, the arm (``sbamp`` or ``rrt_pure_pursuit``),
the duration and seed, the rates and latency model, the car, every module's config (each
a typed model next to its module: ``planning/config.py``, ``controllers/config.py``,
``sensors/config.py``, ``sim/config.py``, ``hardware/config.py``), timed disturbances, a
random disturbance campaign and what to record. Values several modules read are stated
once (``SCENARIO_SHARED``): the nominal speed may be written at the top or in any module
section, and every module then uses it; two different values are an error naming both.
Relative paths (``track:``, ``centerline:``, ``world.car_xml``) are relative to the file.
Errors name the file and the field and say what is allowed (the CLI prints them on one
line and exits with code 2). ``sbamp-twin schema`` writes the JSON schema of this tree.
"""

from __future__ import annotations

import json
import math
import typing
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    Field,
    Strict,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from sbamp_twin.builtin_scenarios import not_found_hint, resolve_scenario
from sbamp_twin.config_model import (
    ConfigModel,
    FilePath,
    FloatTuple,
    Mirror,
    Shared,
    Vec2,
    derived_paths,
    drop_path,
    unify,
)
from sbamp_twin.controllers.config import (
    AckermannConfig,
    PurePursuitConfig,
    SafetyConfig,
    SbampConfig,
)
from sbamp_twin.errors import ScenarioError, yaml_problem
from sbamp_twin.hardware.config import HardwareConfig
from sbamp_twin.messages import Arm, ObstacleShape
from sbamp_twin.params import CarParams
from sbamp_twin.planning.config import (
    GridConfig,
    RRTStarConfig,
    SpeedProfileConfig,
    WaypointConfig,
)
from sbamp_twin.runtime.config import STACK_MIRRORS, StackConfig, shared_values
from sbamp_twin.runtime.faults import Fault, FaultCampaign  # sensor/actuator faults
from sbamp_twin.sensors.config import LidarConfig, OdometryConfig
from sbamp_twin.sim.car_profile import with_profile_car
from sbamp_twin.sim.config import WorldConfig

ARMS: tuple[str, ...] = typing.get_args(Arm)

_Model = ConfigModel
Trigger = Literal["time", "before_planning_cycle"]
At = Annotated[float, Field(ge=0.0, le=86_400.0)]  # s of sim time
Position = Annotated[float, Field(ge=-10_000.0, le=10_000.0)]  # m, map frame
Heading = Annotated[float, Field(ge=-4.0 * math.pi, le=4.0 * math.pi)]  # rad
Offset = Annotated[float, Field(ge=-100.0, le=100.0)]  # m, a teleport's displacement


class PoseSpec(_Model):
    """A pose in the map frame: m, m, rad (CCW from +x)."""

    x: Position
    y: Position
    theta: Heading = 0.0


class Rates(_Model):
    """Loop rates in sim time. Physics runs at 1 kHz (``physics_dt``)."""

    physics_dt: float = Field(0.001, gt=0, le=0.01)
    """s, one physics step."""
    control_hz: float = Field(60.0, ge=10, le=500)
    """Hz, the control loop (every controller's control rate)."""
    odometry_hz: float = Field(100.0, ge=1, le=1000)
    """Hz, odometry measurements."""
    planner_period_s: float = Field(0.25, gt=0, le=5.0)
    """s between planning cycles (dt_G)."""
    clearance_hz: float = Field(20.0, ge=1, le=1000)
    """Hz at which the true clearance is measured for metrics."""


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
    per_iteration_s: float = Field(2.0e-5, ge=0, le=1.0)
    """s of sim time per RRT* iteration."""
    fixed_s: float = Field(0.005, ge=0, le=10.0)
    """s of sim time per planning cycle on top."""


class Teleport(_Model):
    kind: Literal["teleport"]
    at: At
    trigger: Trigger = "time"
    dx: Offset = 0.0
    dy: Offset = 0.0
    dtheta: Heading = 0.0
    frame: Literal["map", "track"] = "map"  # track: dx along the centerline, dy to its left


class Push(_Model):
    kind: Literal["push"]
    at: At
    trigger: Trigger = "time"
    impulse: Annotated[tuple[Annotated[float, Field(ge=-100.0, le=100.0)],
                             Annotated[float, Field(ge=-100.0, le=100.0)]], Strict(False)]
    """N s in the map frame."""
    angular_impulse: float = Field(0.0, ge=-100.0, le=100.0)
    """N m s about the vertical."""


class SpawnObstacle(_Model):
    kind: Literal["spawn_obstacle"]
    at: At
    trigger: Trigger = "time"
    name: str = Field(min_length=1)
    shape: ObstacleShape = "box"
    pose: PoseSpec
    size: Annotated[tuple[Annotated[float, Field(gt=0.0, le=100.0)],
                          Annotated[float, Field(gt=0.0, le=100.0)]], Strict(False)] = (0.15, 0.15)
    """m, half extents (box) or (radius, _) (cylinder)."""


class MoveObstacle(_Model):
    kind: Literal["move_obstacle"]
    at: At
    trigger: Trigger = "time"
    name: str
    pose: PoseSpec


class RemoveObstacle(_Model):
    kind: Literal["remove_obstacle"]
    at: At
    trigger: Trigger = "time"
    name: str


# Add a new kind here: a model with a ``kind`` Literal, ``at`` and ``trigger``.
Disturbance = Annotated[
    Teleport | Push | SpawnObstacle | MoveObstacle | RemoveObstacle | Fault | FaultCampaign,
    Field(discriminator="kind"),
]


class Campaign(_Model):
    """Random disturbances drawn from the scenario's seed (the paper's third experiment)."""

    count: int = Field(ge=1, le=1000)
    start_s: float = Field(5.0, ge=0, le=86_400.0)
    min_spacing_s: float = Field(6.0, gt=0, le=3600.0)
    max_spacing_s: float = Field(9.0, gt=0, le=3600.0)
    kinds: Annotated[tuple[Literal["translation", "rotation"], ...], Strict(False)] = (
        "translation", "rotation")
    translation_m: Vec2 = (0.3, 0.8)
    """m, [low, high] of the lateral offset's magnitude."""
    rotation_rad: Vec2 = (0.3, 1.2)
    """rad, [low, high] of the heading offset's magnitude."""

    @model_validator(mode="after")
    def _ranges(self) -> Campaign:
        for name in ("translation_m", "rotation_rad"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi <= 100.0:
                raise ValueError(f"{name} must be [low, high] with 0 <= low <= high <= 100")
        if self.max_spacing_s < self.min_spacing_s:
            raise ValueError("max_spacing_s must be >= min_spacing_s")
        return self


class Recovery(_Model):
    """When a disturbance counts as recovered: back within ``distance_m`` of the
    centerline (the line the planner's goals lie on) and ``progress_m`` further along it
    than at the disturbance, within ``timeout_s``, without a collision."""

    distance_m: float = Field(0.5, gt=0, le=100.0)
    progress_m: float = Field(0.5, ge=0, le=1000.0)
    timeout_s: float = Field(20.0, gt=0, le=3600.0)
    window_s: float = Field(3.0, gt=0, le=3600.0)
    """s; rates right after a disturbance are reported over this window (the paper's exp. 1)."""


class Record(_Model):
    rerun: bool = True
    mcap: bool = True
    every_n: int = Field(1, ge=1, le=1_000_000)
    """Record every n-th scan, odometry and control step."""
    full_rate: bool = False
    """Every sample in the files, not the viewer rates (bigger, slower)."""
    writer: Literal["process", "inline"] = "process"
    """Where the files are encoded and written: "process", a writer process beside the
    run (on another core: the run's thread only hands batches over), or "inline", in the
    run's own thread."""


class Sweep(_Model):
    """What ``sbamp-twin sweep`` varies: ``trials`` seeds per condition and arm; each
    condition overrides one value, addressed by a dotted path into this file."""

    trials: int = Field(1, ge=1, le=100_000)
    arms: Annotated[tuple[Arm, ...], Strict(False)] = ("sbamp", "rrt_pure_pursuit")
    parameter: str | None = None
    """A dotted path into this file, e.g. "disturbances.0.dy"."""
    values: FloatTuple = ()
    label: str | None = None
    """Axis label for reports, e.g. "lateral teleport dd (m)"."""


SCENARIO_SHARED: tuple[Shared, ...] = (
    *shared_values("rates.control_hz"),
    Shared("the physics step", (("rates.physics_dt", 1.0), ("world.physics_dt", 1.0))),
    Shared("the odometry rate", (("rates.odometry_hz", 1.0), ("odometry.rate_hz", 1.0))),
)
SCENARIO_MIRRORS: tuple[Mirror, ...] = (*STACK_MIRRORS, Mirror("world.car", "car", CarParams))
_MAP_SUFFIXES = (".yaml", ".yml", ".xml")


class Scenario(_Model):
    """One run: where, which arm, how long, every module's config, what happens, what to
    record. See the module docstring; ``sbamp-twin schema`` lists every field."""

    name: str = Field(min_length=1)
    description: str = ""
    track: str = Field(min_length=1)
    """A built-in track name, a track world .xml or a ROS map_server .yaml (relative to
    this file)."""
    centerline: FilePath | None = None
    """A centerline CSV (x_m, y_m, w_tr_right_m, w_tr_left_m), relative to this file."""
    start: PoseSpec | None = None
    start_s: float | None = Field(None, ge=0, le=100_000.0)
    """m; start at this arc length of the centerline."""
    arm: Arm = "sbamp"
    policy: str | None = None  # arm 'policy': the controller, "module:function" (envs docs)
    backend: Literal["sim", "hardware"] = "sim"
    duration_s: float = Field(gt=0, le=3600)
    """s of sim time."""
    seed: int = Field(0, ge=0, le=2**63 - 1)
    nominal_speed: float = Field(1.0, gt=0, le=20)
    """m/s, cruise speed of every controller (may be stated in one module section instead)."""
    stop_at_end: bool = True
    """End the run when the car reaches the end of an open centerline."""
    rates: Rates = Rates()
    latency: Latency = Latency()
    car: CarParams = CarParams()
    """The car every layer reads, derived from the car profile (``world.profile``); a value
    stated here must equal the profile's (write a profile file to change the car)."""
    grid: GridConfig = GridConfig()
    waypoint: WaypointConfig = WaypointConfig()
    planner: RRTStarConfig = RRTStarConfig()
    controller: SbampConfig = SbampConfig()
    pure_pursuit: PurePursuitConfig = PurePursuitConfig()
    ackermann: AckermannConfig = AckermannConfig()
    safety: SafetyConfig = SafetyConfig()
    speed_profile: SpeedProfileConfig = SpeedProfileConfig()
    lidar: LidarConfig = LidarConfig()
    odometry: OdometryConfig = OdometryConfig()
    world: WorldConfig = WorldConfig()
    hardware: HardwareConfig = HardwareConfig()
    disturbances: Annotated[tuple[Disturbance, ...], Strict(False)] = ()
    campaign: Campaign | None = None
    recovery: Recovery = Recovery()
    record: Record = Record()
    sweep: Sweep = Sweep()
    source: str = ""
    """The file it came from (set by load_scenario)."""

    shared_values = SCENARIO_SHARED
    mirrored_sections = SCENARIO_MIRRORS
    derived_sections = ("car",)  # from world.profile

    @model_validator(mode="before")
    @classmethod
    def _derive_shared(cls, data: Any, info: ValidationInfo) -> Any:
        data = with_profile_car(data, (info.context or {}).get("base_dir"))
        return unify(data, cls.shared_values, cls.mirrored_sections)

    @field_validator("track")
    @classmethod
    def _track_path_relative_to_file(cls, value: str, info: ValidationInfo) -> str:
        base = (info.context or {}).get("base_dir")
        path = Path(value).expanduser()
        if base is None or path.is_absolute() or path.suffix.lower() not in _MAP_SUFFIXES:
            return value
        return str(Path(base) / path)

    @model_validator(mode="after")
    def _obstacle_names_in_order(self) -> Scenario:
        # Disturbances fire in the order of ``at`` (list order among equal times; a
        # deferred one holds back those after it), so the names each one needs are known
        # now, not at the moment the run would stop on them.
        present: set[str] = set()
        order = sorted(range(len(self.disturbances)), key=lambda i: self.disturbances[i].at)
        for i in order:
            d = self.disturbances[i]
            where = f"field 'disturbances.{i}.name': {d.kind} '{getattr(d, 'name', '')}'"
            if isinstance(d, SpawnObstacle):
                if d.name in present:
                    raise ValueError(f"{where} at {d.at:g} s: an obstacle of that name exists "
                                     "already then (remove it first, or use another name)")
                largest = self.world.max_obstacle_half_extent
                if max(d.size[:1] if d.shape == "cylinder" else d.size) > largest:
                    raise ValueError(
                        f"field 'disturbances.{i}.size': {tuple(d.size)} m is larger than "
                        f"world.max_obstacle_half_extent ({largest:g} m; raise it for larger "
                        "obstacles)")
                if len(present) >= self.world.obstacle_slots:
                    raise ValueError(
                        f"{where} at {d.at:g} s: all {self.world.obstacle_slots} obstacle slots "
                        "are in use then (remove one first, or raise world.obstacle_slots)")
                present.add(d.name)
            elif isinstance(d, MoveObstacle | RemoveObstacle):
                if d.name not in present:
                    known = ", ".join(sorted(present)) or "none"
                    raise ValueError(f"{where} at {d.at:g} s: no obstacle of that name exists "
                                     f"then (obstacles then: {known}; spawn_obstacle makes one)")
                if isinstance(d, RemoveObstacle):
                    present.discard(d.name)
        return self

    @model_validator(mode="after")
    def _control_faster_than_planner(self) -> Scenario:
        if 1.0 / self.rates.control_hz >= self.rates.planner_period_s:
            raise ValueError("rates: the control period must be shorter than planner_period_s")
        return self

    def stack_config(self) -> StackConfig:
        """The Stack's config: this scenario's arm, car and module sections. The car
        (geometry, steering and speed limits, g-g limits) is the scenario's car profile's,
        as plain numbers: every layer plans, steers and brakes with it, in sim, replay and
        on the car."""
        return StackConfig(
            arm=self.arm, nominal_speed=self.nominal_speed, control_hz=self.rates.control_hz,
            planner_period_s=self.rates.planner_period_s, car=self.car, grid=self.grid,
            waypoint=self.waypoint, planner=self.planner, controller=self.controller,
            pure_pursuit=self.pure_pursuit, ackermann=self.ackermann, safety=self.safety,
            speed_profile=self.speed_profile)

    def with_overrides(self, **changes: Any) -> Scenario:
        """A validated copy with top-level fields replaced (e.g. arm, seed); errors are
        ``ScenarioError`` naming the field."""
        return _validate(self.replaced_data(**changes), self.source or "<scenario>")

    def with_path_value(self, dotted: str, value: Any) -> Scenario:
        """A validated copy with one nested value replaced, e.g. ``disturbances.0.dy``.

        A shared value (e.g. ``controller.nominal_speed``) changes at all its places."""
        src = self.source or "<scenario>"
        for shared in self.shared_values:
            factors = dict(shared.places)
            if dotted in factors and isinstance(value, int | float):
                dotted, value = shared.canonical, value / factors[dotted]
        data = _thaw(self.model_dump())
        for path in (*derived_paths(self.shared_values, self.mirrored_sections),
                     *self.derived_sections):
            if dotted != path and not dotted.startswith(path + "."):
                drop_path(data, path)
        node: Any = data
        parts = dotted.split(".")
        try:
            for part in parts[:-1]:
                node = node[int(part)] if isinstance(node, list) else node[part]
            last = parts[-1]
            if isinstance(node, list):
                node[int(last)] = value
            elif isinstance(node, dict) and last in node:
                node[last] = value
            else:
                raise KeyError(last)
        except (KeyError, IndexError, ValueError, TypeError):
            raise ScenarioError(f"{src}: sweep.parameter '{dotted}' does not exist") from None
        return _validate(data, src)


def _thaw(node: Any) -> Any:
    """A dump with lists for tuples, so a path can address an item."""
    if isinstance(node, dict):
        return {k: _thaw(v) for k, v in node.items()}
    if isinstance(node, list | tuple):
        return [_thaw(v) for v in node]
    return node


def _disturbance_tags() -> tuple[str, ...]:
    union = typing.get_args(Disturbance)[0]
    return tuple(typing.get_args(m.model_fields["kind"].annotation)[0]
                 for m in typing.get_args(union))


def _allowed_fields(loc: tuple[Any, ...]) -> str:
    """The fields allowed where an unknown one was found (top level or a section)."""
    model: Any = Scenario
    for part in loc[:-1]:
        field = model.model_fields.get(part) if isinstance(part, str) else None
        if field is None:
            return ""
        inner = [a for a in (field.annotation, *typing.get_args(field.annotation))
                 if isinstance(a, type) and issubclass(a, ConfigModel)]
        if not inner:
            return ""
        model = inner[0]
    return f" (allowed: {', '.join(sorted(model.model_fields))})"


def _format_error(source: str, exc: ValidationError) -> str:
    err = exc.errors()[0]
    tags = _disturbance_tags()
    # Discriminated unions put the tag in the location; drop it for readability.
    parts = tuple(p for i, p in enumerate(err["loc"])
                  if not str(p).startswith("function-")
                  and not (p in tags and i > 0 and isinstance(err["loc"][i - 1], int)))
    loc = ".".join(str(p) for p in parts)
    msg = str(err["msg"]).removeprefix("Value error, ")
    if err["type"] == "extra_forbidden":
        msg = "unknown field" + _allowed_fields(parts)
    elif err["type"] == "missing":
        msg = "required field is missing"
    more = f" (and {len(exc.errors()) - 1} more)" if len(exc.errors()) > 1 else ""
    if not loc:  # a check across fields names them itself
        return f"{source}: {msg}{more}"
    return f"{source}: field '{loc}': {msg}{more}"


def _validate(data: Any, source: str, base_dir: Path | None = None) -> Scenario:
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario must be a YAML mapping of fields")
    data = {**data, "source": source}
    context = {"base_dir": base_dir} if base_dir is not None else None
    try:
        return Scenario.model_validate(data, context=context)
    except ValidationError as exc:
        raise ScenarioError(_format_error(source, exc)) from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file, or a built-in scenario by name
    (``builtin_scenarios``); raises ScenarioError with a one-line message.

    Relative paths in the file are resolved against the file's directory."""
    path = resolve_scenario(path)
    if not path.is_file():
        raise ScenarioError(f"scenario file not found: {path}{not_found_hint(path)}")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not UTF-8 text (byte {exc.start}); save the scenario "
                            "as UTF-8") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: not valid YAML: {yaml_problem(exc)}") from None
    return _validate(data, str(path), path.resolve().parent)


def scenario_schema() -> dict[str, Any]:
    """The JSON schema of scenario files (``sbamp-twin schema``), for editors."""
    schema = Scenario.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "sbamp-twin scenario"
    schema.get("properties", {}).pop("source", None)
    return schema


def write_schema(path: Path) -> None:
    path.write_text(json.dumps(scenario_schema(), indent=2) + "\n")
