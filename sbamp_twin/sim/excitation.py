"""A scripted excitation manoeuvre for calibrating a car profile, and the twin driving it.

The manoeuvre (38 s, speeds up to 5 m/s; the twin's path spans about 40 x 30 m, so a car
park or sports hall): full-command launch and braking ramps (drivetrain limits), steady circles from
gentle to the grip limit (tyre cornering stiffness and peak), and step steers left and right
(steering servo lag, yaw dynamics). Teams drive it on the car by publishing the commands of
``schedule()`` on /drive (e.g. from the CSV that ``sbamp-twin calibrate --excitation-csv``
writes) while recording /drive and odometry; ``record_twin`` drives the twin through it and
writes the same topics, so calibration can be checked end to end.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from sbamp_twin.messages import ControllerState, DriveCommand, Odometry, Pose2D
from sbamp_twin.recording.base import StaticScene
from sbamp_twin.recording.mcap import McapRecorder
from sbamp_twin.sim.world import World

# (duration s, speed m/s, steering rad): each held for its duration
SEGMENTS: tuple[tuple[float, float, float], ...] = (
    # speed changes only with the wheels straight, steering changes only at constant speed:
    # braking at the grip limit is a different experiment (and spins some cars)
    (1.5, 0.0, 0.0),
    (2.0, 5.0, 0.0),  # full-command launch (the ramp is the car's accel limit)
    (2.0, 0.0, 0.0),  # full-command braking
    (1.5, 2.0, 0.0),
    (3.0, 2.0, 0.15),  # gentle circle
    (1.0, 2.0, 0.0),
    (1.0, 3.0, 0.0),
    (3.0, 3.0, 0.1),
    (3.0, 3.0, -0.2),
    (1.0, 3.0, 0.0),
    (1.0, 4.0, 0.0),
    (3.0, 4.0, 0.3),  # at the grip limit
    (1.5, 4.0, 0.0),
    (1.5, 4.0, 0.1),  # step steers
    (1.5, 4.0, -0.1),
    (1.0, 4.0, 0.0),
    (1.0, 3.0, 0.0),
    (1.5, 3.0, 0.12),
    (1.5, 3.0, -0.12),
    (1.0, 3.0, 0.0),
    (2.0, 5.0, 0.0),
    (2.0, 0.0, 0.0),  # braking again, from 5 m/s
)


def schedule() -> list[tuple[float, float, float]]:
    """(start time s, speed m/s, steering rad) of each held command."""
    out, t = [], 0.0
    for duration, speed, steer in SEGMENTS:
        out.append((t, speed, steer))
        t += duration
    return out


def duration() -> float:
    return float(sum(s[0] for s in SEGMENTS))


def open_floor_xml() -> Path:
    """A bare 100 x 100 m floor (TRACK CONTRACT: a plane named floor in group 1)."""
    path = Path(tempfile.gettempdir()) / "sbamp_twin_open_floor.xml"
    path.write_text('<mujoco model="open_floor"><worldbody><geom name="floor" type="plane" '
                    'size="50 50 0.1" group="1" contype="1" conaffinity="1"/>'
                    '</worldbody></mujoco>\n')
    return path


def write_csv(path: Path) -> None:
    rows = ["t,speed,steering_angle"] + [f"{t:.3f},{v:.3f},{d:.3f}" for t, v, d in schedule()]
    path.write_text("\n".join(rows) + "\n")


def record_twin(world: World, out: Path, rate_hz: float = 50.0) -> None:
    """Drive ``world`` through the manoeuvre from rest, writing /drive and /odom (true
    twist of base_link, as a well-tuned odometry gives) to the MCAP ``out``."""
    world.reset(Pose2D(0.0, 0.0, 0.0))
    rec = McapRecorder(out)
    rec.begin(StaticScene("excitation", [], np.zeros((0, 2)), False, world.config.car,
                          (-50.0, -50.0, 50.0, 50.0)))
    steps = round(1.0 / (rate_hz * world.config.physics_dt))
    plan = schedule()
    k, end = 0, duration()
    try:
        while world.time < end:
            while k + 1 < len(plan) and world.time >= plan[k + 1][0] - 1e-9:
                k += 1
            t = world.time
            cmd = DriveCommand(t, plan[k][1], plan[k][2])
            world.apply(cmd)
            rec.set_time(t, world.step_count)
            rec.log_command(cmd, ControllerState(t, "excitation", True))
            rec.log_odometry(Odometry(t, world.pose(), world.twist()))
            world.step(steps)
    finally:
        rec.close()
