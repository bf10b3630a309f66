"""Run one scenario in the MuJoCo simulator: world + sensors + Stack + recorders + metrics."""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sbamp_twin.controllers.scan_check import LidarSpec
from sbamp_twin.messages import Pose2D
from sbamp_twin.metrics import RunMetrics, write_metrics
from sbamp_twin.recording.base import NullRecorder, Recorder, StaticScene
from sbamp_twin.runtime.config import StackConfig, stack_config_from_scenario
from sbamp_twin.runtime.disturbances import (
    CampaignDraw,
    Scheduled,
    magnitude_and_kind,
    resolve_teleport,
    schedule,
)
from sbamp_twin.runtime.driver import StackDriver
from sbamp_twin.runtime.scheduler import Periodic
from sbamp_twin.runtime.stack import Stack
from sbamp_twin.scenario import (
    MoveObstacle,
    PoseSpec,
    Push,
    RemoveObstacle,
    Scenario,
    SpawnObstacle,
    Teleport,
    apply_overrides,
)

ProgressFn = Callable[[float], None]


@dataclass
class RunResult:
    metrics: dict[str, Any]
    out_dir: Path | None


def named_seeds(seed: int) -> dict[str, int]:
    """Independent, named random streams from the scenario seed."""
    names = ("stack", "lidar", "odometry", "campaign")
    children = np.random.SeedSequence(seed).spawn(len(names))
    return {n: int(c.generate_state(1)[0]) for n, c in zip(names, children, strict=True)}


def lidar_spec(cfg: Any) -> LidarSpec:
    """What the safety layer expects of the scans of a ``LidarConfig``."""
    return LidarSpec(cfg.num_beams, cfg.angle_min, cfg.angle_increment, cfg.range_min,
                     cfg.range_max)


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


class SimRun:
    """One run. Build it, then call ``run()``; recorders are closed whatever happens."""

    def __init__(self, scenario: Scenario, recorder: Recorder | None = None,
                 progress: ProgressFn | None = None) -> None:
        from sbamp_twin.sensors.lidar import Lidar, LidarConfig
        from sbamp_twin.sensors.odometry import OdometryConfig, OdometrySensor
        from sbamp_twin.sim.tracks import load_track
        from sbamp_twin.sim.world import World, WorldConfig

        self.scenario = scenario
        src = scenario.source or "<scenario>"
        self.config: StackConfig = stack_config_from_scenario(scenario)
        self.track = load_track(scenario.track, centerline=scenario.centerline)
        seeds = named_seeds(scenario.seed)
        rates = scenario.rates
        world_cfg = apply_overrides(WorldConfig(physics_dt=rates.physics_dt), scenario.world,
                                    "world", src)
        lidar_cfg = apply_overrides(LidarConfig(), scenario.lidar, "lidar", src)
        odom_cfg = apply_overrides(OdometryConfig(rate_hz=rates.odometry_hz), scenario.odometry,
                                   "odometry", src)
        self.world = World(self.track.xml_path, car=self.config.car, config=world_cfg)
        self.world.reset(start_pose(scenario, self.track))
        self.lidar = Lidar(self.world, lidar_cfg, rng=np.random.default_rng(seeds["lidar"]))
        self.odometry = OdometrySensor(self.world, odom_cfg,
                                       rng=np.random.default_rng(seeds["odometry"]))
        stack_cfg = dataclasses.replace(self.config, safety=dataclasses.replace(
            self.config.safety, lidar=lidar_spec(lidar_cfg)))  # the safety layer checks scans
        if recorder is None and stack_cfg.controller.field_every_n_steps:
            # The sampled vector field only feeds the recorders; without one, skip sampling.
            stack_cfg = dataclasses.replace(stack_cfg, controller=dataclasses.replace(
                stack_cfg.controller, field_every_n_steps=0))
        self.stack = Stack(stack_cfg, self.track.centerline, bounds=self.track.bounds,
                           seed=seeds["stack"])
        self.schedule: list[Scheduled] = schedule(scenario.disturbances, scenario.campaign,
                                                  np.random.default_rng(seeds["campaign"]))
        self.metrics = RunMetrics(self.track.centerline,
                                  recovery_distance_m=scenario.recovery.distance_m,
                                  recovery_progress_m=scenario.recovery.progress_m,
                                  recovery_timeout_s=scenario.recovery.timeout_s,
                                  window_s=scenario.recovery.window_s)
        self.recorder: Recorder = recorder or NullRecorder()
        self.progress = progress
        self.dt = rates.physics_dt
        self._outline = self.config.car.footprint_outline(0.05)
        # (t, x, y, theta, speed) of the true pose at odometry rate, for reports.
        self.trajectory: list[tuple[float, float, float, float, float]] = []

    # -- the loop -------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        sc, dt = self.scenario, self.dt
        odom_clock = Periodic(1.0 / self.odometry.config.rate_hz, dt)
        scan_clock = Periodic(1.0 / self.lidar.config.rate_hz, dt)
        clearance_clock = Periodic(1.0 / sc.rates.clearance_hz, dt)
        driver = StackDriver(self.stack, sc.rates, sc.latency, self.recorder,
                             on_plan=self.metrics.on_plan)
        end_tick = round(sc.duration_s / dt)
        queue = list(self.schedule)
        collisions_seen = self.world.collision_count
        wall0 = time.perf_counter()
        tick = 0
        self.recorder.begin(self._scene())
        try:
            while tick < end_tick:
                t = tick * dt
                self.recorder.set_time(t, tick)
                teleported = self._apply_disturbances(queue, t, driver.plan_starts_at(tick))
                if odom_clock.due(tick) or teleported:
                    self._sense_odometry(t)
                    odom_clock.advance(tick)
                if scan_clock.due(tick):
                    scan = self.lidar.scan(t)
                    self.stack.on_scan(scan)
                    self.recorder.log_scan(scan, self.world.laser_pose())
                    scan_clock.advance(tick)
                out = driver.tick(tick)
                if out is not None:
                    self.world.apply(out[0])
                    self.metrics.on_command(self.world.pose(), *out)
                if clearance_clock.due(tick):
                    clearance = self.world.clearance()
                    self.metrics.on_clearance(clearance)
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
                    self.recorder.set_time(tick * dt, tick)
                    self.recorder.log_event("collision", f"collision at t={tick * dt:.3f} s")
                if self.progress is not None:
                    self.progress(tick * dt)
        finally:
            self.recorder.close()
        return self._summary(tick * dt, time.perf_counter() - wall0, tick)

    # -- pieces ---------------------------------------------------------------------------
    def _sense_odometry(self, t: float) -> None:
        odom = self.odometry.measure(t)
        self.stack.on_odometry(odom)
        pose = self.world.pose()
        self.metrics.on_pose(t, pose)
        self.trajectory.append((t, pose.x, pose.y, pose.theta, self.world.speed))
        self.recorder.log_odometry(odom)
        self.recorder.log_truth(pose, self.world.speed, self.world.steering_angle)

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
                                     self.config.car.half_width, clearance=self._clearance_at)
            self.world.teleport(*delta)
            self.metrics.on_teleported(self.world.pose())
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
        self.recorder.log_event("disturbance", f"{name} {magnitude:.3f} at t={t:.3f} s")
        if isinstance(spec, SpawnObstacle | MoveObstacle | RemoveObstacle):
            self.recorder.log_obstacles(self.world.obstacles())
        return delta is not None

    def _clearance_at(self, pose: Pose2D) -> float:
        """Exact planar clearance of the car's footprint at a hypothetical pose."""
        from sbamp_twin.sim.tracks import distance_to_walls

        outline = pose.transform_points(self._outline)
        return float(distance_to_walls(outline, [*self.track.walls,
                                                 *self.world.obstacles()]).min())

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

    def _summary(self, duration: float, wall: float, steps: int) -> dict[str, Any]:
        out = self.metrics.summary(duration)
        out.update(
            scenario=self.scenario.name,
            track=self.track.name,
            arm=self.scenario.arm,
            seed=self.scenario.seed,
            sim_steps=steps,
            wall_time_s=round(wall, 4),
            real_time_factor=round(duration / wall, 3) if wall > 0 else None,
            safety_interventions=self.stack.safety.report(),
        )
        return out


def run_scenario(scenario: Scenario, out_dir: Path | None, *, record: bool | None = None,
                 progress: ProgressFn | None = None) -> RunResult:
    """Run a scenario; with ``out_dir`` write metrics.json and the recordings there."""
    recorder: Recorder | None = None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        rec = scenario.record
        if record is None or record:
            from sbamp_twin.recording.factory import open_recorders

            recorder = open_recorders(out_dir, rerun=rec.rerun, mcap=rec.mcap,
                                      every_n=rec.every_n)
    sim = SimRun(scenario, recorder, progress)
    metrics = sim.run()
    if out_dir is not None:
        write_outputs(sim, out_dir, metrics)
    return RunResult(metrics, out_dir)


def write_outputs(sim: SimRun, out_dir: Path, metrics: dict[str, Any]) -> None:
    """metrics.json, trajectory.csv (true pose, thinned to 20 Hz) and scene.json (walls,
    obstacles and centerline as outlines, for plots that need no MuJoCo)."""
    traj = np.asarray(sim.trajectory).reshape(-1, 5)
    if len(traj):
        keep = np.concatenate(([True], np.diff(np.floor(traj[:, 0] * 20.0)) > 0))
        traj = traj[keep]
    np.savetxt(out_dir / "trajectory.csv", traj, delimiter=",", fmt="%.4f",
               header="t,x,y,theta,speed", comments="")
    scene = {
        "track": sim.track.name,
        "walls": [w.outline().round(4).tolist() for w in sim.track.walls],
        "obstacles": [o.outline().round(4).tolist() for o in sim.world.obstacles()],
        "centerline": sim.track.centerline.points.round(4).tolist(),
    }
    (out_dir / "scene.json").write_text(json.dumps(scene) + "\n")
    write_metrics(out_dir / "metrics.json", metrics)

