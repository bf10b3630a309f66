"""Run one scenario in the MuJoCo simulator: world + sensors + Stack + recorders + metrics.

``run_scenario`` loads and checks everything (scenario sections, track, world, stack)
before it opens a file under the output directory, and every output is written under a
temporary name and moved into place, so a failed run leaves an earlier run in the same
directory as it was. Ctrl-C or SIGTERM (with ``sbamp_twin.interrupts``) closes the
recordings and still writes metrics.json (``interrupted: true``), trajectory.csv and
scene.json for the part that ran.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sbamp_twin.controllers.config import LidarSpec
from sbamp_twin.errors import ScenarioError, UserInputError
from sbamp_twin.interrupts import interrupt_deferred, raise_if_terminated
from sbamp_twin.laps import LapMetrics
from sbamp_twin.messages import Pose2D
from sbamp_twin.metrics import RunMetrics, write_metrics
from sbamp_twin.metrics_report import RunMetricsReport
from sbamp_twin.outputs import atomic_path, check_out_dir, make_out_dir, write_json
from sbamp_twin.recording.base import FIELD_PERIOD_S, NullRecorder, Recorder, StaticScene
from sbamp_twin.recording.factory import open_recorders
from sbamp_twin.runtime.config import StackConfig
from sbamp_twin.runtime.disturbances import (
    NO_MOVE,
    CampaignDraw,
    Scheduled,
    magnitude_and_kind,
    resolve_teleport,
    schedule,
)
from sbamp_twin.runtime.driver import StackDriver
from sbamp_twin.runtime.faults import FAULT_TYPES, FaultInjector
from sbamp_twin.runtime.policy_arm import Observation, PolicyStack, make_observation
from sbamp_twin.runtime.scheduler import Periodic
from sbamp_twin.runtime.stack import Stack
from sbamp_twin.runtime.track_checks import (
    check_scenario_on_track,
    crosses_wall,
    landing_problem,
)
from sbamp_twin.scenario import (
    MoveObstacle,
    PoseSpec,
    Push,
    RemoveObstacle,
    Scenario,
    SpawnObstacle,
    Teleport,
)
from sbamp_twin.sensors.config import LidarConfig
from sbamp_twin.sensors.lidar import Lidar
from sbamp_twin.sensors.odometry import OdometrySensor
from sbamp_twin.sim.tracks import distance_to_walls, load_track
from sbamp_twin.sim.world import World

log = logging.getLogger(__name__)
ProgressFn = Callable[[float], None]
StageFn = Callable[[str], None]  # told what the setup is doing ("loading track", ...)

RECORDING_NAMES = ("recording.rrd", "run.mcap")


@dataclass
class RunResult:
    """What ``run_scenario`` returns: the metrics (as written to metrics.json) and where."""

    metrics: dict[str, Any]
    out_dir: Path | None

    @property
    def report(self) -> RunMetricsReport:
        """The metrics as a typed model (``docs/metrics.md``)."""
        return RunMetricsReport.model_validate(self.metrics)


def named_seeds(seed: int) -> dict[str, int]:
    """Independent, named random streams from the scenario seed."""
    names = ("stack", "lidar", "odometry", "campaign", "faults")
    children = np.random.SeedSequence(seed).spawn(len(names))
    return {n: int(c.generate_state(1)[0]) for n, c in zip(names, children, strict=True)}


def lidar_spec(cfg: LidarConfig) -> LidarSpec:
    """What the safety layer expects of the scans of a ``LidarConfig``."""
    return LidarSpec(num_beams=cfg.num_beams, angle_min=cfg.angle_min,
                     angle_increment=cfg.angle_increment, range_min=cfg.range_min,
                     range_max=cfg.range_max)


def _pose(spec: PoseSpec) -> Pose2D:
    return Pose2D(spec.x, spec.y, spec.theta)


def start_pose(scenario: Scenario, track: Any) -> Pose2D:
    if scenario.start is not None:
        return _pose(scenario.start)
    if scenario.start_s is not None:
        cl = track.centerline
        xy = cl.point_at(scenario.start_s)
        _, _, i = cl.project(xy)
        return Pose2D(float(xy[0]), float(xy[1]), float(cl.headings()[i]))
    return track.default_start


def describe_disturbance(spec: Any, name: str, magnitude: float, t: float) -> str:
    """An event label: the scenario's kind and its own parameters (any kind), then the
    size the metrics measured, e.g. ``teleport dy=2 (translation 2.000) at t=8.000 s``."""
    kind = getattr(spec, "kind", name)
    if hasattr(spec, "model_dump"):
        fields = spec.model_dump(exclude={"kind", "at", "trigger"}, exclude_defaults=True)
    else:
        fields = {"sign": getattr(spec, "sign", 1.0)}

    def fmt(v: Any) -> str:
        if isinstance(v, dict):
            v = tuple(v.values())
        if isinstance(v, tuple | list):
            return "(" + ", ".join(fmt(x) for x in v) + ")"
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    text = " ".join([kind, *(f"{k}={fmt(v)}" for k, v in fields.items())])
    if magnitude:
        text += f" ({name} {magnitude:.3f})"
    return f"{text} at t={t:.3f} s"


class SimRun:
    """One run. Build it, then call ``run()``; recorders are closed whatever happens.

    ``record_fields``: sample the DS vector field for the recorders (default: only when
    ``recorder`` is given). ``stage`` is told what the setup is doing (for a status line).
    After an interrupted ``run()``, ``stopped_metrics`` holds the metrics of the part
    that ran (``interrupted: true``).
    """

    def __init__(self, scenario: Scenario, recorder: Recorder | None = None,
                 progress: ProgressFn | None = None, *, record_fields: bool | None = None,
                 stage: StageFn | None = None) -> None:
        say = stage or (lambda _: None)
        self.scenario = scenario
        src = scenario.source or "<scenario>"
        self.config: StackConfig = scenario.stack_config()
        say(f"loading track {scenario.track}")
        self.track = load_track(scenario.track, centerline=scenario.centerline)
        # Start, disturbances and obstacles against the map (before the world is built).
        self.space = check_scenario_on_track(scenario, self.track, self.config)
        seeds = named_seeds(scenario.seed)
        rates = scenario.rates
        # world, lidar and odometry are typed sections; their shared values (physics step,
        # odometry rate, car) were derived from rates and car when the scenario loaded.
        say(f"building the world ({len(self.track.walls):,} wall boxes)")
        self.world = build_world(World, self.track.xml_path, self.config, scenario.world, src)
        self.world.reset(start_pose(scenario, self.track))
        say("building sensors and stack")
        self.lidar = Lidar(self.world, scenario.lidar,
                           rng=np.random.default_rng(seeds["lidar"]))
        self.odometry = OdometrySensor(self.world, scenario.odometry,
                                       rng=np.random.default_rng(seeds["odometry"]))
        stack_cfg = self.config.replace(safety=self.config.safety.replace(
            lidar=lidar_spec(scenario.lidar)))  # the safety layer checks scans
        if record_fields is None:
            record_fields = recorder is not None
        ctl = stack_cfg.controller
        if not record_fields and ctl.field_every_n_steps:
            # The sampled vector field only feeds the recorders; without one, skip sampling.
            stack_cfg = stack_cfg.replace(controller=ctl.replace(field_every_n_steps=0))
        elif ctl.field_every_n_steps and not scenario.record.full_rate:
            # ... and no more often than recording.rrd keeps one (FIELD_PERIOD_S)
            every = math.floor(FIELD_PERIOD_S * ctl.control_rate_hz + 1e-9)
            if every > ctl.field_every_n_steps:
                stack_cfg = stack_cfg.replace(controller=ctl.replace(field_every_n_steps=every))
        self.stack: Stack | PolicyStack
        if scenario.arm == "policy":  # an outside controller in place of the stack
            self.stack = PolicyStack(stack_cfg, scenario.policy, self.observe)
        else:
            self.stack = Stack(stack_cfg, self.track.centerline, bounds=self.track.bounds,
                               seed=seeds["stack"])
        self.schedule: list[Scheduled] = schedule(scenario.disturbances, scenario.campaign,
                                                  np.random.default_rng(seeds["campaign"]))
        self.metrics = RunMetrics(self.track.centerline,
                                  recovery_distance_m=scenario.recovery.distance_m,
                                  recovery_progress_m=scenario.recovery.progress_m,
                                  recovery_timeout_s=scenario.recovery.timeout_s,
                                  window_s=scenario.recovery.window_s)
        # Lap times, speeds, lateral acceleration and AEB per lap on closed tracks.
        self.laps = (LapMetrics(self.track.centerline.length)
                     if self.track.centerline.closed else None)
        self.faults = FaultInjector(np.random.default_rng(seeds["faults"]))
        self.recorder: Recorder = recorder or NullRecorder()
        self.progress = progress
        self.dt = rates.physics_dt
        self._outline = self.config.car.footprint_outline(0.05)
        # (t, x, y, theta, speed) of the true pose at odometry rate, for reports.
        self.trajectory: list[tuple[float, float, float, float, float]] = []
        self.stopped_metrics: dict[str, Any] | None = None
        self.result: dict[str, Any] | None = None  # the metrics, once the run has ended

    # -- the loop -------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        """Run to the end; returns the metrics (also kept as ``self.result``)."""
        if isinstance(self.stack, PolicyStack) and self.stack.policy is None:
            raise ScenarioError(f"{self.scenario.source or '<scenario>'}: field 'policy': "
                                "arm 'policy' needs policy: module:function")
        for _ in self.episode():
            raise RuntimeError("an external-action run must be driven by its environment")
        assert self.result is not None
        return self.result

    def episode(self, external_actions: bool = False) -> Generator[float, bool | None, None]:
        """The run's tick loop as a generator. With ``external_actions`` it pauses (yields
        the sim time) at every control tick, after that tick's sensing and before its
        control step, so an environment can set the policy arm's next action; otherwise
        it never yields. Sending True ends the run at that tick. ``self.result`` holds
        the metrics once it is exhausted."""
        sc, dt = self.scenario, self.dt
        odom_clock = Periodic(1.0 / self.odometry.config.rate_hz, dt)
        scan_clock = Periodic(1.0 / self.lidar.config.rate_hz, dt)
        clearance_clock = Periodic(1.0 / sc.rates.clearance_hz, dt)
        driver = StackDriver(self.stack, sc.rates, sc.latency, self.recorder,
                             on_plan=self.metrics.on_plan)
        driver.extra_latency = self.faults.plan_delay
        end_tick = round(sc.duration_s / dt)
        queue = list(self.schedule)
        collisions_seen = self.world.collision_count
        wall0 = time.perf_counter()
        tick = 0
        stopped = False
        self.recorder.begin(self._scene())
        try:
            while tick < end_tick:
                raise_if_terminated()  # see interrupts.raise_if_terminated
                t = tick * dt
                self.recorder.set_time(t, tick)
                teleported = self._apply_disturbances(queue, t, driver.plan_starts_at(tick))
                if odom_clock.due(tick) or teleported:
                    self._sense_odometry(t)
                    odom_clock.advance(tick)
                if scan_clock.due(tick):
                    scan = self.faults.scan(self.lidar.scan(t), t)
                    if scan is not None:
                        self.stack.on_scan(scan)
                        self.recorder.log_scan(scan, self.world.laser_pose())
                    scan_clock.advance(tick)
                if external_actions and driver.control_clock.due(tick):
                    if (yield t):  # the environment ends the episode here
                        break
                out = driver.tick(tick)
                if out is not None:
                    applied = self.faults.drive(out[0], t, self.config.car.max_accel)
                    if applied is not None:
                        self.world.apply(applied)
                    self.metrics.on_command(self.world.pose(), *out)
                    if self.laps is not None:
                        self.laps.on_aeb_episodes(self.stack.safety.episodes["aeb"])
                if clearance_clock.due(tick):
                    clearance = self.world.clearance()
                    self.metrics.on_clearance(clearance)
                    if self.laps is not None:
                        self.laps.on_clearance(clearance)
                    self.recorder.log_scalars({"clearance_m": clearance})
                    clearance_clock.advance(tick)
                if self._reached_end():
                    break
                # Advance physics to the next event.
                nxt = [odom_clock.next_tick, scan_clock.next_tick, clearance_clock.next_tick,
                       driver.next_tick(), end_tick]
                if queue and round(queue[0].at / dt) > tick:  # else it waits for a plan tick
                    nxt.append(round(queue[0].at / dt))
                n = max(1, min(nxt) - tick)
                self.world.step(n)
                tick += n
                # The world counts debounced contact episodes at every physics step.
                while collisions_seen < self.world.collision_count:
                    collisions_seen += 1
                    self.metrics.on_collision(tick * dt)
                    if self.laps is not None:
                        self.laps.on_collision()
                    self.faults.on_collision(tick * dt)
                    self.recorder.set_time(tick * dt, tick)
                    self.recorder.log_event("collision", f"collision at t={tick * dt:.3f} s")
                if self.progress is not None:
                    self.progress(tick * dt)
        except KeyboardInterrupt:  # Ctrl-C or SIGTERM: keep what ran
            stopped = True
            raise
        except BaseException:
            # A failure: the partial recordings must not replace an earlier run's.
            discard = getattr(self.recorder, "discard", None)
            if discard is not None:
                discard()
            raise
        finally:
            with interrupt_deferred():  # a second signal must not cut the wrap-up short
                self.recorder.close()
                if stopped:
                    self.stopped_metrics = self._summary(
                        tick * dt, time.perf_counter() - wall0, tick, interrupted=True)
        self.result = self._summary(tick * dt, time.perf_counter() - wall0, tick)

    # -- pieces ---------------------------------------------------------------------------
    def _sense_odometry(self, t: float) -> None:
        # The true state is read once per tick: nothing below moves the car.
        world = self.world
        pose, twist = world.pose(), world.twist()
        speed = twist.vx  # = world.speed: the same expression on the same state
        odom = self.faults.odometry(self.odometry.measure(t, pose, twist), t)
        if odom is not None:
            self.stack.on_odometry(odom)
            self.recorder.log_odometry(odom)
        self.metrics.on_pose(t, pose)
        self.faults.observe(t, pose.xy, speed)
        self.trajectory.append((t, pose.x, pose.y, pose.theta, speed))
        if self.laps is not None:
            self.laps.on_sample(t, self.metrics.progress_m, self.metrics.distance_m,
                                speed, twist.omega)
        self.recorder.log_truth(pose, speed, world.steering_angle)

    def _apply_disturbances(self, queue: list[Scheduled], t: float, planning_now: bool) -> bool:
        """Apply what is due; returns True if the car was teleported (odometry must update)."""
        teleported = False
        while queue and queue[0].at <= t + 1e-12:
            item = queue[0]
            if item.trigger == "before_planning_cycle" and not planning_now:
                break  # wait for the tick at which the next planning cycle starts
            queue.pop(0)
            teleported |= self._apply(item, t)
        return teleported

    def _apply(self, item: Scheduled, t: float) -> bool:
        spec = item.spec
        delta = None
        if isinstance(spec, Teleport | CampaignDraw):
            delta = resolve_teleport(spec, self.world.pose(), self.track.centerline,
                                     self.config.car.half_width, clearance=self._clearance_at,
                                     blocked=self._blocked)
            if isinstance(spec, Teleport):
                self._warn_bad_landing(item, delta, t)
            if delta is NO_MOVE:  # a campaign draw with no room anywhere: the car stays
                log.warning("no free place for the %s disturbance at t=%.3f s: the car "
                            "stays where it is", spec.kind, t)
            else:
                self.world.teleport(*delta)
                self.metrics.on_teleported(self.world.pose())
                self.faults.on_teleported(self.world.pose().xy)
        elif isinstance(spec, Push):
            self.world.push(spec.impulse, spec.angular_impulse)
        elif isinstance(spec, SpawnObstacle):
            self.world.spawn_obstacle(spec.name, spec.shape, _pose(spec.pose), spec.size)
        elif isinstance(spec, MoveObstacle):
            self.world.move_obstacle(spec.name, _pose(spec.pose))
        elif isinstance(spec, RemoveObstacle):
            self.world.remove_obstacle(spec.name)
        name, magnitude = magnitude_and_kind(spec, delta)
        self.metrics.on_disturbance(t, name, magnitude)
        if isinstance(spec, FAULT_TYPES):
            self.faults.start(spec, t, self.metrics.disturbances[-1])
        self.recorder.log_event("disturbance", describe_disturbance(spec, name, magnitude, t))
        if isinstance(spec, SpawnObstacle | MoveObstacle | RemoveObstacle):
            self.recorder.log_obstacles(self.world.obstacles())
        return delta is not None

    def _warn_bad_landing(self, item: Scheduled, delta: tuple[float, float, float],
                          t: float) -> None:
        """A scripted teleport is applied as written; if it lands badly from where the car
        is now (the load-time check refuses only one that lands badly from everywhere),
        say so in the log and the recording."""
        p = self.world.pose()
        landing = Pose2D(p.x + delta[0], p.y + delta[1], p.theta + delta[2])
        problem = landing_problem(landing, self.config.car, self.track, self.space,
                                  self.world.obstacles())
        if problem is None:
            return
        index = self.scenario.disturbances.index(item.spec)  # type: ignore[arg-type]
        text = (f"field 'disturbances.{index}': the teleport at t={t:.3f} s puts the car at "
                f"({landing.x:.3f}, {landing.y:.3f}) {problem}")
        log.warning("%s: %s", self.scenario.source or "<scenario>", text)
        self.recorder.log_event("warning", text)

    def _blocked(self, start: Pose2D, end: Pose2D) -> bool:
        return crosses_wall(start, end, [*self.track.walls, *self.world.obstacles()])

    def _clearance_at(self, pose: Pose2D) -> float:
        """Exact planar clearance of the car's footprint at a hypothetical pose."""
        outline = pose.transform_points(self._outline)
        return float(distance_to_walls(outline, [*self.track.walls,
                                                 *self.world.obstacles()]).min())

    def observe(self, t: float) -> Observation:
        """What a policy arm sees at time ``t``: the latest scan and odometry, the collision
        flag and the progress along the centerline."""
        assert isinstance(self.stack, PolicyStack)
        cl, progress = self.track.centerline, self.metrics.progress_m
        laps = math.floor(progress / cl.length) if cl.closed and progress > 0.0 else 0
        return make_observation(self.stack.scan, self.stack.odom, t,
                                num_beams=self.lidar.config.num_beams,
                                range_max=self.lidar.config.range_max,
                                collision=self.world.in_collision(), progress_m=progress,
                                laps=laps)

    def _reached_end(self) -> bool:
        cl = self.track.centerline
        if cl.closed or not self.scenario.stop_at_end:
            return False
        s = self.metrics.arc_length  # updated at odometry rate; projecting again is costly
        return s is not None and s >= cl.length - 0.25

    def _scene(self) -> StaticScene:
        tr = self.track
        return StaticScene(
            track_name=tr.name,
            walls=list(tr.walls),
            centerline=tr.centerline.points,
            centerline_closed=tr.centerline.closed,
            car=self.config.car,
            bounds=tr.bounds,
            metadata={"scenario": self.scenario.name, "arm": self.scenario.arm,
                      "seed": str(self.scenario.seed)},
        )

    def _summary(self, duration: float, wall: float, steps: int,
                 interrupted: bool = False) -> dict[str, Any]:
        out = self.metrics.summary(duration)
        out.update(
            interrupted=interrupted,
            scenario=self.scenario.name,
            track=self.track.name,
            arm=self.scenario.arm,
            seed=self.scenario.seed,
            sim_steps=steps,
            wall_time_s=round(wall, 4),
            real_time_factor=round(duration / wall, 3) if wall > 0 else None,
            safety_interventions=self.stack.safety.report(),
        )
        if self.scenario.policy is not None and self.scenario.arm == "policy":
            out["policy"] = self.scenario.policy
        if self.laps is not None:
            out.update(self.laps.summary())
        return out


def build_world(world_cls: Any, xml_path: Any, config: StackConfig, world_cfg: Any,
                source: str) -> Any:
    """The World, with MuJoCo's refusal of a model file turned into a one-line error that
    names the files involved (the track, and world.car_xml when one is set)."""
    try:
        return world_cls(xml_path, car=config.car, config=world_cfg)
    except UserInputError:
        raise
    except (ValueError, OSError) as exc:  # mujoco raises ValueError for a bad XML/MJCF
        # The track's world was parsed by load_track already: a changed car is the suspect.
        car_xml = getattr(world_cfg, "car_xml", None)
        default = getattr(type(world_cfg)(), "car_xml", None)
        what = (f"field 'world.car_xml' ({car_xml})" if car_xml != default
                else f"track world {xml_path}")
        reason = " ".join(str(exc).split())[:300]
        raise UserInputError(f"{source}: {what}: not a MuJoCo model MuJoCo can load "
                             f"({reason})") from None


def recording_choice(scenario: Scenario, record: bool | None) -> tuple[bool, bool]:
    """(rerun, mcap): the file's ``record:`` section, or both on / both off when
    ``record`` says so (the CLI's --record / --no-record)."""
    if record is None:
        return scenario.record.rerun, scenario.record.mcap
    return bool(record), bool(record)


def run_scenario(scenario: Scenario, out_dir: Path | None, *, record: bool | None = None,
                 progress: ProgressFn | None = None,
                 stage: StageFn | None = None) -> RunResult:
    """Run a scenario; with ``out_dir`` write metrics.json, trajectory.csv, scene.json and
    the recordings there.

    ``record``: None records what the scenario's ``record:`` section asks for; True writes
    both recording.rrd and run.mcap whatever it says; False writes neither. Nothing under
    ``out_dir`` is opened until everything has loaded; every file is staged and moved into
    place. On Ctrl-C / SIGTERM the part that ran is written (``interrupted: true``) and the
    KeyboardInterrupt is raised again.
    """
    rerun = mcap = False
    if out_dir is not None:
        out_dir = check_out_dir(out_dir)
        rerun, mcap = recording_choice(scenario, record)
    # only recording.rrd draws the DS field: an MCAP-only run does not sample it
    sim = SimRun(scenario, None, progress, record_fields=rerun, stage=stage)
    if out_dir is not None:
        make_out_dir(out_dir)
        if rerun or mcap:
            sim.recorder = open_recorders(out_dir, rerun=rerun, mcap=mcap,
                                          every_n=scenario.record.every_n,
                                          full_rate=scenario.record.full_rate,
                                          writer=scenario.record.writer)
    if stage is not None:
        stage("running")
    try:
        metrics = sim.run()
    except KeyboardInterrupt:
        if out_dir is not None and sim.stopped_metrics is not None:
            with interrupt_deferred():
                write_outputs(sim, out_dir, sim.stopped_metrics, recorded=(rerun, mcap))
        raise
    if out_dir is not None:
        with interrupt_deferred():  # all of a run's files, or none of them
            write_outputs(sim, out_dir, metrics, recorded=(rerun, mcap))
    return RunResult(metrics, out_dir)


def write_outputs(sim: SimRun, out_dir: Path, metrics: dict[str, Any],
                  recorded: tuple[bool, bool] = (True, True)) -> None:
    """metrics.json, trajectory.csv (true pose, thinned to 20 Hz) and scene.json (walls,
    obstacles and centerline as outlines, for plots that need no MuJoCo), each staged and
    moved into place. A recording this run did not write is removed if an earlier run left
    one there: the directory then describes one run."""
    traj = np.asarray(sim.trajectory).reshape(-1, 5)
    if len(traj):
        keep = np.concatenate(([True], np.diff(np.floor(traj[:, 0] * 20.0)) > 0))
        traj = traj[keep]
    with atomic_path(out_dir / "trajectory.csv") as tmp:
        np.savetxt(tmp, traj, delimiter=",", fmt="%.4f", header="t,x,y,theta,speed",
                   comments="")
    scene = {
        "track": sim.track.name,
        "walls": [w.outline().round(4).tolist() for w in sim.track.walls],
        "obstacles": [o.outline().round(4).tolist() for o in sim.world.obstacles()],
        "centerline": sim.track.centerline.points.round(4).tolist(),
    }
    write_json(out_dir / "scene.json", scene, indent=None)
    write_metrics(out_dir / "metrics.json", metrics)
    for name, wrote in zip(RECORDING_NAMES, recorded, strict=True):
        if not wrote:
            (out_dir / name).unlink(missing_ok=True)
