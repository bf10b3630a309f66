"""Fit a car profile's tyre, steering and drivetrain parameters to a recorded drive.

Input: a ROS 2 MCAP with /drive (ackermann_msgs/AckermannDriveStamped) and odometry
(/odom, /pf/pose/odom or /ego_racecar/odom; nav_msgs/Odometry; without a twist it is
differentiated from the pose). The fitted model is the single-track model
(``sim/single_track.py``) under the same set-point ramps as the twin; multiple shooting:
each 2 s window starts from the measured velocities, so the fit never depends on a long
open-loop drift. Residuals: body-frame v_x, v_y of base_link and yaw rate at the odometry
samples.

Fitted: front B and D (cornering stiffness and peak), rear B (cornering stiffness; the
rear peak D is kept from the base profile: an understeering car rarely reaches it), the
steering time constant and the acceleration and braking limits. C and E keep the base
profile's shape; the speed loop's time constant is kept too (it trades off against the
acceleration limit in a launch).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numba as nb
import numpy as np
from rosbags.highlevel import AnyReader
from scipy.optimize import least_squares

from sbamp_twin.errors import UserInputError
from sbamp_twin.params import CarParams
from sbamp_twin.ros.bag_log import (
    check_topic_types,
    choose_topic,
    log_source,
    read_log,
    retimed,
)
from sbamp_twin.ros.convert import ACKERMANN_DRIVE_STAMPED, ODOMETRY, ros2_typestore
from sbamp_twin.sim import single_track as st
from sbamp_twin.sim.car_profile import CarProfile

DRIVE_TOPIC = "/drive"
# Where a car log has its drive commands, best first: on f1tenth_system ackermann_mux's
# output (what reached the motor, whoever drove), then its navigation and joystick inputs.
DRIVE_TOPICS = ("/ackermann_cmd", DRIVE_TOPIC, "/teleop")
ODOM_TOPICS = ("/odom", "/pf/pose/odom", "/ego_racecar/odom")
WINDOW_S = 2.0
DT = 0.001
NAMES = ("tyres.front.B", "tyres.front.D", "tyres.rear.B", "steering.time_constant",
         "drivetrain.max_accel", "drivetrain.max_decel")
_INDEX = (st.P_FRONT + 1, st.P_FRONT + 3, st.P_REAR + 1, st.P_TAU_STEER, st.P_A_MAX,
          st.P_A_DEC)


@dataclasses.dataclass(frozen=True)
class DriveLog:
    """Commands and measured body-frame velocities of base_link, in log time (s)."""

    cmd_t: np.ndarray
    cmd_speed: np.ndarray
    cmd_steer: np.ndarray
    t: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    r: np.ndarray


@dataclasses.dataclass(frozen=True)
class Fit:
    profile: CarProfile
    values: dict[str, tuple[float, float]]  # name -> (base, fitted)
    rms: dict[str, float]  # per signal, fitted profile
    rms_base: dict[str, float]  # per signal, base profile
    r2_yaw: float
    samples: int


def read_drive_log(path: Path, odom_topic: str | None = None,
                   notes: list[str] | None = None, drive_topic: str | None = None) -> DriveLog:
    """The drive commands and odometry of a log (an .mcap file or a rosbag2 directory).
    Messages whose header stamps are unset (drive commands often are) or on another clock
    are timed by when the log received them (``bag_log``); what was re-timed is appended
    to ``notes``."""
    path = log_source(path)
    Rows = tuple[str, list[str], str, list[tuple[float, ...]], list[tuple[float, ...]]]

    def read(log: Path) -> Rows:
        """(drive topic, the other drive topics, odometry topic, commands, odometry), each
        row starting with its header stamp and receive time."""
        cmds: list[tuple[float, ...]] = []
        odom: list[tuple[float, ...]] = []
        with AnyReader([log], default_typestore=ros2_typestore()) as reader:
            topics = {c.topic for c in reader.connections}
            otopic, _ = choose_topic(odom_topic, ODOM_TOPICS, topics)
            dtopic, others = choose_topic(drive_topic, DRIVE_TOPICS, topics)
            if dtopic is None or dtopic not in topics or otopic is None or otopic not in topics:
                drives = drive_topic or ", ".join(DRIVE_TOPICS)
                raise UserInputError(
                    f"{path}: calibration needs drive commands ({drives}) and odometry "
                    f"({odom_topic or ', '.join(ODOM_TOPICS)}); it has "
                    f"{', '.join(sorted(topics)) or 'none'} (name them with --drive-topic, "
                    "--odom-topic)")
            check_topic_types(path, reader.connections,
                              {dtopic: ACKERMANN_DRIVE_STAMPED, otopic: ODOMETRY})
            conns = [c for c in reader.connections if c.topic in (dtopic, otopic)]
            for conn, log_ns, raw in reader.messages(connections=conns):
                # A rosbags message class of the connection's type (drive or odometry).
                msg: Any = reader.deserialize(raw, conn.msgtype)
                stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
                if conn.topic == dtopic:
                    cmds.append((stamp, log_ns * 1e-9, float(msg.drive.speed),
                                 float(msg.drive.steering_angle)))
                else:
                    q, tw = msg.pose.pose.orientation, msg.twist.twist
                    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y),
                                     1.0 - 2.0 * (q.y * q.y + q.z * q.z))
                    odom.append((stamp, log_ns * 1e-9, msg.pose.pose.position.x,
                                 msg.pose.pose.position.y, yaw, tw.linear.x, tw.linear.y,
                                 tw.angular.z))
        return dtopic, others, otopic, cmds, odom

    dtopic, others, otopic, stamped_cmds, stamped_odom = read_log(path, read, notes)
    if others and notes is not None:
        notes.append(f"drive commands from {dtopic}; the log also has {', '.join(others)} "
                     "(choose with --drive-topic)")
    timed = retimed({dtopic: stamped_cmds, otopic: stamped_odom}, notes)
    cmds, odom = timed[dtopic], timed[otopic]
    if len(cmds) < 10 or len(odom) < 50:
        raise UserInputError(f"{path}: too short to calibrate ({len(cmds)} drive commands, "
                             f"{len(odom)} odometry messages)")
    c = np.array(sorted(cmds))
    o = np.array(sorted(odom))
    if np.allclose(o[:, 4:], 0.0):  # pose only (particle filter): differentiate it
        o = _twist_from_poses(o)
    return DriveLog(c[:, 0], c[:, 1], c[:, 2], o[:, 0], o[:, 4], o[:, 5], o[:, 6])


def _twist_from_poses(o: np.ndarray) -> np.ndarray:
    t, x, y, yaw = o[:, 0], o[:, 1], o[:, 2], np.unwrap(o[:, 3])
    dx, dy, dyaw = (np.gradient(a, t) for a in (x, y, yaw))
    c, s = np.cos(yaw), np.sin(yaw)
    out = o.copy()
    out[:, 4], out[:, 5], out[:, 6] = c * dx + s * dy, -s * dx + c * dy, dyaw
    return out


@nb.njit(cache=True)
def _setpoints(speed: np.ndarray, steer: np.ndarray, accel: float, decel: float, rate: float,
               dt: float, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The twin's ramps on the held commands (speeding up at ``accel``, slowing down at
    ``decel``), and the steering servo's lagged angle."""
    n = speed.shape[0]
    v_ref, d_ref, lag = np.empty(n), np.empty(n), np.empty(n)
    v, d, g = 0.0, 0.0, 0.0
    blend = 1.0 if tau <= 0.0 else -math.expm1(-dt / tau)
    for k in range(n):
        lim = (decel if (speed[k] - v) * v < 0.0 else accel) * dt
        v += min(max(speed[k] - v, -lim), lim)
        d += min(max(steer[k] - d, -rate * dt), rate * dt)
        g += blend * (d - g)
        v_ref[k], d_ref[k], lag[k] = v, d, g
    return v_ref, d_ref, lag


class _Problem:
    def __init__(self, log: DriveLog, base: np.ndarray, car: CarParams) -> None:
        self.base, self.car = base, car
        t0 = max(log.cmd_t[0], log.t[0])
        self.grid = np.arange(t0, log.t[-1], DT)
        k = np.clip(np.searchsorted(log.cmd_t, self.grid, side="right") - 1, 0, None)
        self.speed, self.steer = log.cmd_speed[k], log.cmd_steer[k]
        self.windows: list[tuple[int, int, np.ndarray, np.ndarray]] = []
        start = 0
        n_win = round(WINDOW_S / DT)
        while start + 10 < len(self.grid):
            stop = min(start + n_win, len(self.grid) - 1)
            sel = np.nonzero((log.t >= self.grid[start]) & (log.t <= self.grid[stop]))[0]
            if len(sel) >= 3:
                steps = np.round((log.t[sel] - self.grid[start]) / DT).astype(np.int64)
                self.windows.append((start, stop, sel, steps))
            start = stop
        self.log = log
        self.samples = sum(len(w[2]) for w in self.windows)

    def params(self, theta: np.ndarray) -> np.ndarray:
        p = self.base.copy()
        for i, value in zip(_INDEX, np.exp(theta), strict=True):
            p[i] = value
        return p

    def predict(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # the twin ramps at its profile's limits: the candidate's
        v_ref, d_ref, lag = _setpoints(self.speed, self.steer, p[st.P_A_MAX], p[st.P_A_DEC],
                                       self.car.max_steer_rate,
                                       DT, p[st.P_TAU_STEER])
        lr = p[st.P_LR]
        log = self.log
        out = [np.empty(self.samples) for _ in range(3)]
        at = 0
        for start, stop, sel, steps in self.windows:
            i0 = sel[0]
            vy_cg = log.vy[i0] + lr * log.r[i0]  # odometry is at the rear axle
            s0 = np.array([0.0, 0.0, 0.0, log.vx[i0], vy_cg, log.r[i0], lag[start]])
            states = st.simulate(p, v_ref[start:stop], d_ref[start:stop], DT, s0)
            steps = np.minimum(steps, len(states) - 1)
            seg = states[steps]
            n = len(sel)
            out[0][at:at + n] = seg[:, 3]
            out[1][at:at + n] = seg[:, 4] - lr * seg[:, 5]
            out[2][at:at + n] = seg[:, 5]
            at += n
        return out[0], out[1], out[2]

    def measured(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sel = np.concatenate([w[2] for w in self.windows])
        return self.log.vx[sel], self.log.vy[sel], self.log.r[sel]

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        pred = self.predict(self.params(theta))
        meas = self.measured()
        return np.concatenate([p - m for p, m in zip(pred, meas, strict=True)])


def _rms(problem: _Problem, p: np.ndarray) -> dict[str, float]:
    pred, meas = problem.predict(p), problem.measured()
    return {k: float(np.sqrt(np.mean((a - b) ** 2)))
            for k, a, b in zip(("vx", "vy", "yaw_rate"), pred, meas, strict=True)}


def calibrate(log: DriveLog, base: CarProfile, car: CarParams | None = None,
              name: str = "calibrated", source: str = "") -> Fit:
    """Fit ``NAMES`` of ``base`` to ``log``; returns the fitted profile and its quality.
    ``car`` (the command ramps of the recording): None takes ``base``'s."""
    car = base.car_params() if car is None else car
    p0 = st.params_from_profile(base)
    problem = _Problem(log, p0, car)
    if problem.samples < 50:
        raise UserInputError("the log has too few odometry samples under drive commands")
    theta0 = np.log(np.array([p0[i] if p0[i] > 0.0 else 0.05 for i in _INDEX]))
    result = least_squares(problem.residuals, theta0, method="trf", diff_step=1e-3,
                           bounds=(theta0 - 1.5, theta0 + 1.5), max_nfev=400)
    fitted = problem.params(result.x)
    raw = base.model_dump(mode="json")
    values: dict[str, tuple[float, float]] = {}
    for key, i in zip(NAMES, _INDEX, strict=True):
        obj = raw
        parts = key.split(".")
        for part in parts[:-1]:
            obj = obj[part]
        value = float(f"{fitted[i]:.4g}")
        values[key] = (float(obj[parts[-1]]), value)
        obj[parts[-1]] = value
        raw["sources"][key] = f"sbamp-twin calibrate {source}".strip()
    raw["name"] = name
    profile = CarProfile.model_validate(raw)
    meas_r = problem.measured()[2]
    rms = _rms(problem, fitted)
    ss = float(np.sum((meas_r - meas_r.mean()) ** 2)) or 1.0
    r2 = 1.0 - rms["yaw_rate"] ** 2 * len(meas_r) / ss
    return Fit(profile, values, rms, _rms(problem, p0), r2, problem.samples)


def format_fit(fit: Fit) -> str:
    lines = [f"{'parameter':<32} {'base':>9} {'fitted':>9}"]
    for key, (b, f) in fit.values.items():
        lines.append(f"{key:<32} {b:9.4f} {f:9.4f}")
    lines.append(f"fit over {fit.samples} odometry samples (2 s windows from measured states):")
    for k in fit.rms:
        lines.append(f"  RMS {k:<9} {fit.rms[k]:.4f} (base profile {fit.rms_base[k]:.4f})")
    lines.append(f"  yaw-rate R^2 {fit.r2_yaw:.4f}")
    return "\n".join(lines)


def excitation_hint(log: DriveLog) -> list[str]:
    """Warnings when the log cannot pin down some parameters."""
    out: list[str] = []
    ay = np.abs(log.vx * log.r)
    if ay.max() < 4.0:
        out.append(f"the log's lateral acceleration peaks at {ay.max():.1f} m/s^2: the tyres' "
                   "peak (front D) is barely excited; drive the excitation manoeuvre's "
                   "limit circles")
    if np.max(log.cmd_speed) - np.min(log.cmd_speed) < 3.0:
        out.append("no full-command speed steps: the acceleration limits are barely excited")
    return out

