"""The SBAMP decision logic: RRT* waypoints become Lyapunov-stable attractors.

- ``on_plan`` is the only place that fits: a solved plan gets one ``SegmentDS`` per segment
  (up to ``max_segments``); an unsolved plan changes nothing, so the car keeps converging
  on the last valid waypoint and ``valid_reference`` stays True.
- The active attractor is the next waypoint of the latest path that is reachable: not
  yet reached and in line of sight (``FreeSpace.segment_free`` on the inflated grid).
- When the car reaches its attractor it moves on to the following waypoint only if that
  one is reachable too; otherwise it holds the attractor until a newer plan confirms the
  way on ("withhold progress"). The last waypoint of a path is always held.
- Attractor switches are spaced by at least the dwell time tau_D (the average dwell-time
  condition dt_C << tau_D <= dt_G), and over tau_D the commanded velocity is blended from
  the old field to the new one with a smoothstep; on top, the desired velocity may change
  by at most ``max_velocity_jump`` per control step, so handoffs are continuous.
- Speed: the field's direction is followed at the plan's speed profile
  (``planning/speed_profile.py``: the car's g-g limits over the path's curvature, braking
  to the path's end), the same profile pure pursuit follows. The command is
  sigma(x) f(x) with a scalar sigma > 0, so dV/dt = sigma (x - x*)^T (A + A^T) (x - x*)
  < 0 still holds for every projected component: scaling a field by a positive factor
  changes how fast the car moves along it, never where it converges. Within the reach
  radius of an attractor sigma stops growing, so the command fades with the field, and at
  a held attractor sigma <= 1 (the field's own convergence, capped by the profile).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from sbamp_twin.controllers.ackermann import AckermannMapper, nan_min
from sbamp_twin.controllers.config import AckermannConfig, DemoConfig, SbampConfig
from sbamp_twin.controllers.path_kernels import interp_one
from sbamp_twin.controllers.seds import SegmentDS, fit
from sbamp_twin.messages import (
    Arm,
    ControllerState,
    DriveCommand,
    FloatArray,
    FreeSpace,
    Odometry,
    PlanResult,
)
from sbamp_twin.params import F1TENTH, CarParams
from sbamp_twin.planning.config import SpeedProfileConfig
from sbamp_twin.planning.speed_profile import PathSpeedProfile, plan_limits

# m/s: below this field speed (at the very attractor, or with a zero reach radius) the profile
# factor stops growing, so the command fades with the field instead of jumping.
_MIN_FIELD_SPEED = 0.1
_NO_POINTS = np.zeros((0, 2))  # no field sampled on this step (read-only, shared)
_NO_POINTS.setflags(write=False)


def _smoothstep(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


@dataclass
class _ActivePlan:
    points: FloatArray  # (N, 2)
    models: list[SegmentDS]  # models[j - 1] converges on points[j]
    stamp: float
    speeds: PathSpeedProfile | None = None
    index: int = 1  # index of the attractor in points
    held: bool = False


@dataclass(frozen=True)
class _PreparedPlan:
    plan: _ActivePlan | None  # None: the planner failed
    fit_time_s: float


@dataclass
class SbampStats:
    """Counters the runtime may put into metrics."""

    fits: int = 0
    fit_time_s: float = 0.0
    plans_received: int = 0
    plans_failed: int = 0
    switches: int = 0
    holds: int = 0
    extra: dict[str, float] = field(default_factory=dict)


class SbampController:
    """SBAMP: a blended, Lyapunov-stable field towards the reachable RRT* waypoint."""

    arm: Arm = "sbamp"

    def __init__(
        self, config: SbampConfig = SbampConfig(), car: CarParams = F1TENTH, *, seed: int = 0,
        speed_profile: SpeedProfileConfig | None = None,
    ) -> None:
        self.config = config
        self.car = car
        self.seed = seed
        self.speed_profile = speed_profile or SpeedProfileConfig()
        v_cap = min(config.nominal_speed, car.max_speed)
        self._limits = plan_limits(self.speed_profile, car, v_cap)
        ack = config.ackermann or AckermannConfig(nominal_speed=config.nominal_speed)
        self.mapper = AckermannMapper(ack, car, lateral_accel=self._limits.lateral)
        self._demos = config.demos or DemoConfig(
            nominal_speed=config.nominal_speed, gain=config.demo_gain
        )
        self.reset()

    def reset(self) -> None:
        self.mapper.reset()
        self.stats = SbampStats()
        self._plan: _ActivePlan | None = None
        self._pending: _ActivePlan | None = None
        self._ds: SegmentDS | None = None
        self._old_ds: SegmentDS | None = None
        self._switch_t = -math.inf
        self._last_v = (0.0, 0.0)  # the last desired velocity (x, y)
        self._last_t: float | None = None
        self._step = 0
        self._logged_for: SegmentDS | None = None
        self._logged_arrays: tuple[FloatArray, FloatArray] = (_NO_POINTS, _NO_POINTS)
        self._field_offsets: FloatArray | None = None  # the field-logging grid around the car

    # -- planning side ---------------------------------------------------------------
    def prepare_plan(self, result: PlanResult) -> _PreparedPlan:
        """Fit the new path's segments (the expensive part; no state of ``compute``)."""
        path = result.path
        if path is None or len(path) < 2:
            return _PreparedPlan(None, 0.0)
        full = np.asarray(path.points, dtype=np.float64)
        pts = full[: self.config.max_segments + 1]
        speeds = PathSpeedProfile(full, self._limits, self.speed_profile.spacing_m)
        t0 = time.perf_counter()
        models = [
            fit(
                pts[j - 1],
                pts[j],
                n_components=self.config.n_components,
                seed=self.seed,
                stability=self.config.stability,
                eps=self.config.eps,
                demos=self._demos,
                gmm=self.config.gmm,
            )
            for j in range(1, len(pts))
        ]
        plan = _ActivePlan(points=pts, models=models, stamp=result.stamp, speeds=speeds)
        return _PreparedPlan(plan, time.perf_counter() - t0)

    def adopt_plan(self, prepared: _PreparedPlan, free: FreeSpace | None) -> None:
        """A solved plan becomes pending (taken up at the next switch); an unsolved plan
        changes nothing."""
        self.stats.plans_received += 1
        if prepared.plan is None:
            self.stats.plans_failed += 1
            return
        self.stats.fit_time_s += prepared.fit_time_s
        self.stats.fits += len(prepared.plan.models)
        self._pending = prepared.plan

    def on_plan(self, result: PlanResult, free: FreeSpace | None) -> None:
        """Fit the new path's segments; an unsolved plan keeps the current model."""
        self.adopt_plan(self.prepare_plan(result), free)

    # -- attractor logic -------------------------------------------------------------
    def _reachable(self, x: FloatArray, target: FloatArray, free: FreeSpace | None) -> bool:
        """Line of sight for the car's body: every point of the segment keeps
        ``car.half_width + los_margin_m`` from obstacles.

        The planner's inflation is wider (half width + the grid's safety margin) and RRT*
        paths hug its edge, so a sight line tested on the inflated grid from a car that
        sits on that edge fails on every corner and the car creeps from one held waypoint
        to the next. Testing the body's own clearance keeps the paper's rule (commit only
        to what the car can reach) with the slack that the footprint checks of the
        Ackermann mapping guard anyway.

        A car that is already closer than that (pushed beside a wall, or an obstacle
        mapped beside it) can still reach what lies along a line that takes it away: the
        clearance needed at each point is the best one so far along the line, up to the
        margin, less ``los_slack_m`` for the grid's cell steps. Otherwise every waypoint,
        the planner's escape from the inflated zone included, fails at the car's own
        position and the car keeps an attractor it cannot drive to.
        """
        if free is None:
            return True
        d = target - x
        n = float(np.hypot(d[0], d[1]))
        k = max(2, math.ceil(n / self.config.los_step_m) + 1)
        pts = x + np.linspace(0.0, 1.0, k)[:, None] * d
        need = self.car.half_width + self.config.los_margin_m
        clearance_min = getattr(free, "clearance_min", None)
        if clearance_min is not None:  # a CollisionMap: the minima in one compiled call
            first, rest = clearance_min(pts, np.array((1, k)))
            if not first < need:  # all(c >= need) is min(c) >= need (NaN: False)
                return bool(nan_min(first, rest) >= need)
        c = free.clearance(pts)
        if not c[0] < need:  # the usual case (NaN included: not reachable below)
            return bool(np.all(c >= need))
        best = np.minimum(np.maximum.accumulate(c), need)
        return bool(np.all(c >= best - self.config.los_slack_m))

    def _choose_index(self, plan: _ActivePlan, x: FloatArray, free: FreeSpace | None) -> int | None:
        """Index of the next reachable, not yet reached waypoint (None if none is)."""
        P = plan.points
        a, b = P[:-1], P[1:]
        d = b - a
        u = np.clip(np.einsum("ij,ij->i", x - a, d) / np.maximum((d * d).sum(1), 1e-12), 0, 1)
        dist = np.linalg.norm(a + u[:, None] * d - x, axis=1)
        j = int(np.argmin(dist)) + 1  # end point of the nearest segment
        reached = self.config.waypoint_reached_m
        while j < len(P) - 1 and np.linalg.norm(P[j] - x) < reached:
            j += 1
        # Prefer the nearest candidate that is in line of sight, back to the first.
        for k in range(j, 0, -1):
            if self._reachable(x, P[k], free):
                return k
        return None

    def _reached(self, x: FloatArray, plan: _ActivePlan) -> bool:
        """Within ``waypoint_reached_m``, or past the waypoint along its segment and within
        ``waypoint_passed_m``: a car cannot orbit into a point beside it (turning radius)."""
        wp = plan.points[plan.index]
        e = x - wp
        dist = math.sqrt(e.dot(e))  # np.linalg.norm(e), without its checks
        # At speed the car covers more than the radii within a dwell time: they grow with it.
        run = float(np.hypot(*self._last_v)) * self.config.dwell_time_s
        if dist < max(self.config.waypoint_reached_m, run):
            return True
        d = wp - plan.points[plan.index - 1]
        return bool(d @ e > 0.0 and dist < max(self.config.waypoint_passed_m, 2.0 * run))

    def _switch_to(self, ds: SegmentDS, t: float) -> None:
        if self._ds is not None and ds is not self._ds:
            self._old_ds = self._ds
            self._switch_t = t
            self.stats.switches += 1
        self._ds = ds

    def _update_attractor(self, x: FloatArray, free: FreeSpace | None, t: float) -> None:
        dwell_ok = t - self._switch_t >= self.config.dwell_time_s
        if self._pending is not None and (dwell_ok or self._ds is None):
            new = self._pending
            j = self._choose_index(new, x, free)
            if j is not None or self._ds is None:
                new.index = j if j is not None else 1
                self._plan, self._pending = new, None
                self._switch_to(new.models[new.index - 1], t)
                return
            # Nothing of the new plan is in sight: keep the current attractor.
            self._pending = None
        plan = self._plan
        if plan is None or not dwell_ok:
            return
        if not self._reached(x, plan):
            return
        nxt = plan.index + 1
        if nxt < len(plan.points) and self._reachable(x, plan.points[nxt], free):
            plan.index = nxt
            plan.held = False
            self._switch_to(plan.models[nxt - 1], t)
        elif not plan.held:
            plan.held = True  # withhold progress until a newer plan confirms the way on
            self.stats.holds += 1

    def _field(self, xy: FloatArray, t: float) -> tuple[float, float]:
        assert self._ds is not None
        # Each field is scaled to the profile before blending, so the handoff stays a
        # smoothstep between two commands of the profile's speed. Both fields are scaled
        # to the same plan's profile at the same point: its speed is looked up once.
        x, y = float(xy[0]), float(xy[1])
        plan = self._plan
        target = None
        if plan is not None and plan.speeds is not None:  # PathSpeedProfile.speed_at(xy)
            speeds = plan.speeds
            target = interp_one(speeds.arc_length(xy), speeds.s, speeds.v)
        vx, vy = self._profiled(*self._ds.velocity_xy(x, y), target)
        if self._old_ds is not None:
            a = _smoothstep((t - self._switch_t) / self.config.dwell_time_s)
            if a >= 1.0:
                self._old_ds = None
            else:
                ox, oy = self._profiled(*self._old_ds.velocity_xy(x, y), target)
                b = 1.0 - a
                vx, vy = b * ox + a * vx, b * oy + a * vy
        return vx, vy

    def _profiled(self, vx: float, vy: float, target: float | None) -> tuple[float, float]:
        """The field scaled by a positive factor to the plan's profile speed ``target``
        (None: no profile, the field as it is)."""
        if target is None:
            return vx, vy
        n = math.hypot(vx, vy)
        # Within the reach radius the field's own speed (gain x distance) falls below the
        # floor and the command fades with it: the last waypoint is still converged on.
        floor = max(self.config.demo_gain * self.config.waypoint_reached_m, _MIN_FIELD_SPEED)
        sigma = target / max(n, floor)
        if self._plan is not None and self._plan.held:  # withheld progress: no faster
            sigma = min(sigma, 1.0)  # than the field itself
        return vx * sigma, vy * sigma

    # -- control side ----------------------------------------------------------------
    def compute(
        self, odom: Odometry, free: FreeSpace | None, t: float
    ) -> tuple[DriveCommand, ControllerState]:
        cfg = self.config
        dt_c = 1.0 / cfg.control_rate_hz
        dt = dt_c if self._last_t is None else min(max(t - self._last_t, 0.0), 0.1) or dt_c
        self._last_t = t
        self._step += 1
        x = odom.pose.xy
        self._update_attractor(x, free, t)
        if self._ds is None:
            self._last_v = (0.0, 0.0)
            cmd, rev = self.mapper.command(self._last_v, odom, free, t, dt)
            return cmd, ControllerState(stamp=t, arm=self.arm, valid_reference=False)
        # Plain floats from here to the command: a handful of float operations costs less
        # than numpy's calls on 2-vectors (and is the same arithmetic, element by element).
        vx, vy = self._field(x, t)
        lx, ly = self._last_v
        dvx, dvy = vx - lx, vy - ly
        n = math.hypot(dvx, dvy)
        if n > cfg.max_velocity_jump:
            scale = cfg.max_velocity_jump / n
            vx, vy = lx + dvx * scale, ly + dvy * scale
        self._last_v = (vx, vy)
        cmd, rev = self.mapper.command(self._last_v, odom, free, t, dt)
        ds = self._ds
        e = x - ds.attractor
        pts = vecs = _NO_POINTS
        if cfg.field_every_n_steps > 0 and (self._step - 1) % cfg.field_every_n_steps == 0:
            pts, vecs = self.sample_field(x)
        attractor, segment = self._logged(ds)
        state = ControllerState(
            stamp=t,
            arm=self.arm,
            valid_reference=True,
            desired_velocity=np.array((vx, vy)),
            attractor=attractor,
            segment=segment,
            lyapunov=float(e @ e),
            reversing=rev,
            field_points=pts,
            field_vectors=vecs,
        )
        return cmd, state

    def _logged(self, ds: SegmentDS) -> tuple[FloatArray, FloatArray]:
        """The attractor and (start, attractor) of ``ds`` as the states carry them: made
        once per model, read-only, shared by every state of it."""
        if self._logged_for is not ds:
            attractor = ds.attractor.copy()
            segment = np.stack((ds.start, ds.attractor))
            attractor.setflags(write=False)
            segment.setflags(write=False)
            self._logged_for, self._logged_arrays = ds, (attractor, segment)
        return self._logged_arrays

    def sample_field(self, center: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The active field on the logging grid around ``center``: (M, 2), (M, 2)."""
        if self._ds is None:
            return np.zeros((0, 2)), np.zeros((0, 2))
        n, h = self.config.field_grid_n, self.config.field_half_extent_m
        if self._field_offsets is None or len(self._field_offsets) != n * n:
            g = np.linspace(-h, h, n)
            gx, gy = np.meshgrid(g, g)
            self._field_offsets = np.column_stack((gx.ravel(), gy.ravel()))
        pts = self._field_offsets + center
        return pts, self._ds.velocity(pts)

    @property
    def attractor(self) -> FloatArray | None:
        """The active attractor x* (None before the first solved plan)."""
        return None if self._ds is None else self._ds.attractor.copy()

    @property
    def active_model(self) -> SegmentDS | None:
        return self._ds
