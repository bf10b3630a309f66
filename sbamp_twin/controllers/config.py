"""Typed configs of the controllers: Ackermann mapping, SEDS demos, SBAMP, pure pursuit, safety.

Apart from the controllers (which compile numba kernels) so a scenario validates without
them. Values several modules share are stated once in a scenario and derived here:
``nominal_speed`` (SBAMP, its demos, the Ackermann limiter, pure pursuit) and the control
rate (``rates.control_hz``); see ``runtime.config.SHARED``.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, model_validator

from sbamp_twin.config_model import ConfigModel, FloatTuple

Stability = Literal["per_component", "shared_lyapunov"]
GmmBackend = Literal["em", "sklearn"]
FootprintMode = Literal["outline", "circles"]


class AckermannConfig(ConfigModel):
    """Gains, speed shaping and reverse logic of the mapping to a ``DriveCommand``."""

    nominal_speed: float = Field(1.0, gt=0.0, le=20.0)
    """m/s, cap on |speed| (the scenario's nominal speed)."""
    heading_gain: float = Field(2.5, gt=0.0, le=100.0)
    """1/s, yaw rate commanded per rad of heading error."""
    min_steer_speed: float = Field(0.3, gt=0.0, le=20.0)
    """m/s, floor of v in atan(L omega / v): no blow-up at rest."""
    min_heading_factor: float = Field(0.25, ge=0.0, le=1.0)
    """Speed factor at |e| >= 90 deg: keep creeping round."""
    slow_clearance_m: float = Field(0.25, ge=0.0, le=10.0)
    """m of footprint clearance below which speed is reduced. 0.25 m: passing an object on
    a planned path keeps its pace."""
    stop_clearance_m: float = Field(0.08, ge=0.0, le=10.0)
    """m of footprint clearance counted as a collision. 0.08 m: beyond the distance at
    which emergency braking (iTTC 0.4 s) fires at creeping speed, so a multi-point turn in
    a 2 m corridor is the controller's own work, not a series of AEB stops."""
    reverse_heading_rad: float = Field(1.0, gt=0.0, le=math.pi)
    """rad, |e| above which reversing is considered (~57 deg)."""
    forward_heading_rad: float = Field(0.35, ge=0.0, le=math.pi)
    """rad, |e| below which a reverse manoeuvre ends (~20 deg)."""
    check_distance_m: float = Field(0.8, gt=0.0, le=20.0)
    """m of arc length of the "can I turn forward" check."""
    immediate_distance_m: float = Field(0.12, ge=0.0, le=20.0)
    """m of arc length that must be free to move at all."""
    check_step_m: float = Field(0.06, gt=0.0, le=5.0)
    """m, spacing of the poses checked along an arc."""
    slow_horizon_s: float = Field(0.5, ge=0.0, le=60.0)
    """s; clearance is checked this far ahead at the current speed."""
    reverse_speed: float = Field(0.5, gt=0.0, le=20.0)
    """m/s, |speed| while reversing."""
    min_mode_time_s: float = Field(0.4, ge=0.0, le=60.0)
    """s of hysteresis between forward and reverse (of motion)."""
    steer_settle_s: float = Field(0.3, ge=0.0, le=5.0)
    """s the car waits at a forward/reverse switch, on top of the steering's swing at
    max_steer_rate, so it moves only once the (lagging) servo has the new angle: a
    multi-point turn driven while the wheels still swing turns the car the wrong way
    first and barely at all (NUC2 servo: time constant 0.158 s; 0.3 s ~ 2 of them)."""
    escape_distance_m: float = Field(0.3, gt=0.0, le=20.0)
    """m of arc an escape manoeuvre drives (and checks) out of a deadlock: about a
    footprint's half length, enough to swing the tail or nose clear of what blocked it."""
    escape_slack_m: float = Field(0.005, ge=0.0, le=1.0)
    """m an escape arc may dip below the clearance it starts from (distances to grid cell
    centres wobble by a few mm as the fine outline slides along a row of cells)."""
    escape_check_step_m: float = Field(0.01, gt=0.0, le=1.0)
    """m, spacing of the outline points and of the poses of an escape check: a cell that
    the footprint would slide over comes within ~7 mm of a sample."""
    footprint_circles: int = Field(4, ge=1, le=100)
    """Circles covering the footprint (footprint_mode "circles")."""
    footprint_mode: FootprintMode = "outline"
    """"outline": points on the footprint's perimeter; "circles": covering circles."""
    outline_spacing_m: float = Field(0.1, gt=0.0, le=5.0)
    """m, spacing of the outline points."""

    @model_validator(mode="after")
    def _hysteresis(self) -> AckermannConfig:
        if self.forward_heading_rad >= self.reverse_heading_rad:
            raise ValueError("ackermann: forward_heading_rad must be < reverse_heading_rad "
                             "(it is the hysteresis band of the reverse logic)")
        return self


class DemoConfig(ConfigModel):
    """How the pseudo-demonstrations of a segment are generated."""

    nominal_speed: float = Field(1.0, gt=0.0, le=20.0)
    """m/s, cruise speed of the demonstrations (the scenario's nominal speed)."""
    gain: float = Field(2.0, gt=0.0, le=100.0)
    """1/s, linear convergence rate near the attractor."""
    lateral_offsets_m: FloatTuple = (-0.6, -0.3, 0.0, 0.3, 0.6)
    """m, start offsets across the segment."""
    longitudinal_offsets: FloatTuple = (-0.3, 0.0, 0.4)
    """Start offsets along the segment, as fractions of its length."""
    lateral_convergence: float = Field(2.0, gt=0.0, le=100.0)
    """Lateral error ~ (distance to go)^this: > 1 bends onto the line."""
    points_per_demo: int = Field(12, ge=2, le=10_000)


class SbampConfig(ConfigModel):
    """Parameters of the SBAMP controller."""

    n_components: int = Field(2, ge=1, le=64)
    """K, Gaussian components per segment."""
    eps: float = Field(0.2, gt=0.0, le=100.0)
    """1/s; lambda_max(A_k + A_k^T) <= -eps, so V decays at >= eps V."""
    stability: Stability = "per_component"
    """"per_component" (closed form) or "shared_lyapunov" (cvxpy, slower fits)."""
    gmm: GmmBackend = "em"
    """"em" (built-in, < 1 ms) or "sklearn"."""
    control_rate_hz: float = Field(60.0, ge=10.0, le=1000.0)
    """Hz, dt_C = 1 / rate (the scenario's ``rates.control_hz``)."""
    dwell_time_s: float = Field(0.15, gt=0.0, le=60.0)
    """s, tau_D = 0.15: 9 control steps at 60 Hz (>> dt_C, so a handoff is spread over many
    commands) and below the shortest planner period dt_G ~ 0.2 s (so a switch has settled
    before the next plan can arrive)."""
    nominal_speed: float = Field(1.0, gt=0.0, le=20.0)
    """m/s, the scenario's cruise speed."""
    demo_gain: float = Field(2.0, gt=0.0, le=100.0)
    """1/s, convergence rate of the pseudo-demos near the attractor."""
    waypoint_reached_m: float = Field(0.35, gt=0.0, le=100.0)
    """m at which the attractor counts as reached."""
    waypoint_passed_m: float = Field(1.0, ge=0.0, le=100.0)
    """m; ... or past it along its segment and this close."""
    max_velocity_jump: float = Field(0.1, gt=0.0)
    """m/s, bound on |change of xi'_des| per control step."""
    max_segments: int = Field(10, ge=1, le=10_000)
    """Segments fitted per plan (waypoints further on are dropped)."""
    los_margin_m: float = Field(0.05, ge=0.0, le=10.0)
    """m of clearance beyond the half width a sight line must keep."""
    los_step_m: float = Field(0.05, gt=0.0, le=10.0)
    """m, spacing of the points checked along a sight line."""
    los_slack_m: float = Field(0.03, ge=0.0, le=1.0)
    """m a sight line from a car inside the margin may dip below the best clearance it
    reached so far (about half a 0.05 m cell: distances are to cell centres, so they step
    as the line crosses cells)."""
    field_grid_n: int = Field(7, ge=1, le=1000)
    """The logged field is sampled on an n x n grid around the car."""
    field_half_extent_m: float = Field(1.0, gt=0.0, le=100.0)
    """m, half width of that grid."""
    field_every_n_steps: int = Field(6, ge=0)
    """Sample the field every N control steps (0: never)."""
    ackermann: AckermannConfig | None = None
    """None: defaults with this nominal_speed (a scenario sets it from ``ackermann:``)."""
    demos: DemoConfig | None = None
    """None: defaults with nominal_speed and demo_gain."""

    @model_validator(mode="after")
    def _dwell_time(self) -> SbampConfig:
        dt_c = 1.0 / self.control_rate_hz
        if self.dwell_time_s < 2.0 * dt_c:
            raise ValueError(
                f"controller.dwell_time_s={self.dwell_time_s} must be >> the control period "
                f"{dt_c:.4f} s (at least 2 steps); the paper requires dt_C << tau_D <= dt_G")
        return self


class PurePursuitConfig(ConfigModel):
    """Parameters of the pure-pursuit baseline."""

    lookahead_m: float = Field(0.8, gt=0.0, le=100.0)
    """m, the authors' lookahead."""
    nominal_speed: float = Field(1.0, gt=0.0, le=20.0)
    """m/s, constant cruise speed (the paper's 1 m/s; the scenario's nominal speed)."""
    goal_reached_m: float = Field(0.2, ge=0.0, le=100.0)
    """m; the path is used up this close to its end."""
    slow_down_gain: float | None = Field(None, gt=0.0, le=100.0)
    """1/s; speed <= gain x distance to the path's end. None: the plan's speed profile
    alone (it brakes to the path's end at the car's braking)."""
    lookahead_time_s: float = Field(0.5, ge=0.0, le=10.0)
    """s; the lookahead is at least this times the speed (stable pure pursuit at speed)."""
    control_rate_hz: float = Field(60.0, ge=10.0, le=1000.0)
    """Hz (the scenario's ``rates.control_hz``)."""


class LidarSpec(ConfigModel):
    """The lidar the car is configured with; scans whose header differs are refused.

    Defaults: the SICK TIM781 of the simulated car (``sensors.config.LidarConfig``).
    """

    num_beams: int = Field(812, ge=1, le=100_000)
    angle_min: float = Field(-0.75 * math.pi, ge=-2.0 * math.pi, le=2.0 * math.pi)
    """rad, angle of the first beam."""
    angle_increment: float = Field(1.5 * math.pi / 811, ge=-2.0 * math.pi, le=2.0 * math.pi)
    """rad between beams (non-zero)."""
    range_min: float = Field(0.05, ge=0.0, le=1000.0)
    """m."""
    range_max: float = Field(25.0, gt=0.0, le=1000.0)
    """m."""

    @model_validator(mode="after")
    def _sane(self) -> LidarSpec:
        if self.angle_increment == 0.0:
            raise ValueError("safety.lidar needs angle_increment != 0")
        if not self.range_min < self.range_max:
            raise ValueError("safety.lidar needs range_min < range_max")
        return self


class SafetyConfig(ConfigModel):
    """Limits of the safety layer. The effective limits are the tighter of these and the
    car's own (``CarParams``, from the car profile), so a config can only make the car more
    cautious; a limit left at None is the car's."""

    max_speed: float = Field(5.0, ge=0.0, le=100.0)
    """m/s. Forward limit; the car could do 20 m/s but indoor testing rarely needs > 5."""
    min_speed: float = Field(-2.0, ge=-100.0, le=0.0)
    """m/s (negative: reverse). Reverse is slow on purpose: the lidar barely sees behind."""
    max_steer: float | None = Field(None, gt=0.0, lt=math.pi / 2)
    """rad, |steering angle|; None: the car's (``CarParams.max_steer``, its profile's)."""
    max_steer_rate: float | None = Field(None, gt=0.0, le=100.0)
    """rad/s, |d steering / dt|; None: the car's (the servo's slew rate, from its profile)."""
    max_accel: float | None = Field(None, gt=0.0, le=100.0)
    """m/s^2, |d speed / dt| of commands; None: the car's (its profile's drive limit);
    emergency stops bypass it."""
    rate_dt_cap_s: float = Field(0.1, gt=0.0, le=10.0)
    """s. Rate limits use at most this much elapsed time, so a stalled control loop cannot
    earn a large jump when it resumes."""
    stale_timeout_s: float = Field(0.1, gt=0.0, le=10.0)
    """s. Watchdog threshold on the age of the latest scan and odometry (message stamps).
    With a 15 Hz lidar (SICK TIM781: 67 ms between scans) this leaves ~33 ms for transport
    and localisation latency; raise it (e.g. 0.15) if the watchdog fires in normal driving."""
    aeb_enabled: bool = True
    """Automatic emergency braking from the scan's instantaneous time-to-collision."""
    aeb_ttc_s: float = Field(0.4, ge=0.0, le=10.0)
    """s. Brake when the smallest iTTC drops below this or below the speed-dependent
    ``SafetyLayer.aeb_threshold`` (whichever is larger; at speed the latter). At 1-3 m/s a
    zero-speed command takes roughly 0.1-0.3 s to stop the car (a_max 9.51 m/s^2 plus the
    VESC's and the control loop's latency of a few tens of ms), so 0.4 s stops it before
    contact without
    firing in normal corridor driving (beams beside the car in a 2 m corridor at 1 m/s
    have iTTC >= 2 s)."""
    aeb_latency_s: float = Field(0.1, ge=0.0, le=10.0)
    """s from an obstacle entering the scan to the brakes acting: up to one lidar period
    (15 Hz: 67 ms) of scan age, a control period (17 ms) and the VESC speed loop (the
    profile's 10 ms time constant). With the car's braking (``CarParams.max_decel``, from
    the car profile) it sets the speed-dependent threshold ``aeb_threshold``."""
    aeb_margin_s: float = Field(0.05, ge=0.0, le=10.0)
    """s added to the stopping time in the speed-dependent threshold."""
    aeb_path_margin_m: float | None = Field(None, ge=0.0, le=10.0)
    """m, or None (the default): every approaching beam counts (plain iTTC). Set, moving
    forward AEB counts only obstacles in the car's swept path: within ``car.half_width``
    + this of the fan of arcs between straight ahead and the commanded, previous and
    measured curvatures, along the measured velocity (sideslip), so a side wall beside a
    fast car is not a wall in front of it. 0.25 m covers the front corners' wider sweep at
    full lock (~0.11 m) plus tracking error; with it, up to 1.25 m/s every point the
    plain iTTC can flag lies in the straight corridor already (1 m/s runs are unchanged).
    Off by default: on the race circuit it lifts SBAMP's 5-6 m/s laps (no AEB episodes
    instead of 2-24 per lap), but at 7 m/s both arms then spin at the hairpin and touch a
    wall, where the plain iTTC's braking on the side walls had kept them slower
    (docs/racing.md)."""
    aeb_min_speed: float = Field(0.1, ge=0.0, le=100.0)
    """m/s. Below this speed (measured and commanded) AEB stays quiet, so the car can stand
    or creep next to a wall; at 0.1 m/s it still brakes within 4 cm of contact."""
    lidar_x: float | None = Field(None, ge=-10.0, le=10.0)
    """m ahead of base_link; None takes ``CarParams.lidar_x``. Ranges are measured from the
    lidar; AEB subtracts the part of each beam inside the car's footprint (the bumper is
    ~0.19 m ahead of the lidar) so the TTC is to contact, not to the sensor."""
    min_valid_beam_fraction: float = Field(0.75, ge=0.0, le=1.0)
    """A scan is usable only if at least this share of its beams, and of the beams within
    ``front_sector_rad`` of straight ahead, hold a reading (not NaN, not a finite value
    outside the range limits). 0.75 refuses a half-blind scan and a blind spot ahead
    (e.g. a 0.3 m obstacle 1 m ahead read as NaN) but keeps a scan with a few dropouts."""
    front_sector_rad: float = Field(0.5, ge=0.0, le=math.pi)
    """rad, half-angle of the sector ahead whose beams must be valid, too."""
    max_future_stamp_s: float = Field(0.05, ge=0.0, le=10.0)
    """s. Scans and odometry stamped further ahead of the control clock are dropped."""
    lidar: LidarSpec | None = None
    """The configured lidar: scans whose header (beam count, angles, range limits) differs
    are refused. None checks only that the header is sane. The simulator sets it from the
    scenario's ``lidar`` section; on the car, set it to the lidar's driver parameters."""
