"""Log replay: feed a ROS 2 MCAP's /scan and odometry through the stack, offline.

Messages are replayed in recorded time order on the same tick grid and through the same
``StackDriver`` as the simulator, so an MCAP that sbamp-twin recorded (with
``record.every_n: 1``) reproduces that run's drive commands; a car log shows what the
stack would have commanded. Writes ``commands.csv`` (t, speed, steering_angle, valid) and
``metrics.json``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader

from sbamp_twin.errors import UserInputError
from sbamp_twin.outputs import atomic_path, check_out_dir, make_out_dir, write_json
from sbamp_twin.recording.base import NullRecorder
from sbamp_twin.ros.bag_log import (
    check_topic_types,
    choose_topic,
    log_source,
    read_log,
    retimed,
)
from sbamp_twin.ros.convert import (
    LASER_SCAN,
    ODOMETRY,
    odometry_from_ros,
    ros2_typestore,
    scan_from_ros,
    stamp_to_time,
)
from sbamp_twin.runtime.driver import StackDriver
from sbamp_twin.runtime.sim_runner import named_seeds
from sbamp_twin.runtime.stack import Stack
from sbamp_twin.scenario import Scenario
from sbamp_twin.sim.tracks import load_track

SCAN_TOPIC = "/scan"
ODOM_TOPICS = ("/odom", "/pf/pose/odom", "/ego_racecar/odom")


def read_sensor_log(log: Path, *, scan_topic: str | None = None,
                    odom_topic: str | None = None,
                    scan_topics: Sequence[str] = (SCAN_TOPIC,),
                    odom_topics: Sequence[str] = ODOM_TOPICS,
                    notes: list[str] | None = None) -> list[tuple[float, int, Any]]:
    """(stamp, order, message) for every scan (order 1) and odometry (order 0) message,
    sorted by header stamp, odometry first within a stamp (as the simulator feeds them).

    ``log`` is an .mcap file or a rosbag2 directory. A topic not named (``scan_topic``,
    ``odom_topic``) is the first of its candidates that the log has; when the log has
    several odometry candidates, a note says which one was taken. Messages whose header
    stamps are unset or on another clock are timed by when the log received them
    (``bag_log``); what was re-timed is appended to ``notes``."""
    log = log_source(log)

    def read(path: Path) -> tuple[str, str, list[str], list[tuple[float, float, Any]],
                                  list[tuple[float, float, Any]]]:
        """(scan topic, odometry topic, the other odometry candidates, scans, odometry),
        messages as (header stamp, receive time, message)."""
        scans: list[tuple[float, float, Any]] = []
        odoms: list[tuple[float, float, Any]] = []
        with AnyReader([path], default_typestore=ros2_typestore()) as reader:
            topics = {c.topic for c in reader.connections}
            has = ", ".join(sorted(topics)) or "none"
            for name, topic in (("--scan-topic", scan_topic), ("--odom-topic", odom_topic)):
                if topic is not None and topic not in topics:
                    raise UserInputError(f"{log}: {name} {topic}: no such topic in the log "
                                         f"(it has: {has})")
            scan, _ = choose_topic(scan_topic, scan_topics, topics)
            if scan is None:
                raise UserInputError(
                    f"{log}: no scan topic ({', '.join(dict.fromkeys(scan_topics))}); it has: "
                    f"{has} (name one with --scan-topic)")
            odom, others = choose_topic(odom_topic, odom_topics, topics)
            if odom is None:
                raise UserInputError(
                    f"{log}: no odometry topic ({', '.join(dict.fromkeys(odom_topics))}); it "
                    f"has: {has} (name one with --odom-topic)")
            check_topic_types(log, reader.connections, {scan: LASER_SCAN, odom: ODOMETRY})
            conns = [c for c in reader.connections if c.topic in (scan, odom)]
            for conn, log_ns, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                if conn.topic == scan:
                    scans.append((_stamp(msg), log_ns * 1e-9, scan_from_ros(msg)))
                else:
                    odoms.append((_stamp(msg), log_ns * 1e-9, odometry_from_ros(msg)))
        return scan, odom, others, scans, odoms

    scan, odom, others, scans, odoms = read_log(log, read, notes)
    if others and notes is not None:
        notes.append(f"odometry from {odom}; the log also has {', '.join(others)} (choose "
                     "with --odom-topic or the scenario's hardware.odom_topic)")
    for rows, topic in ((scans, scan), (odoms, odom)):
        if not rows:
            raise UserInputError(f"{log}: topic {topic} has no messages")
    timed = retimed({scan: scans, odom: odoms}, notes)
    events = [(t, 1, msg) for t, msg in timed[scan]]
    events += [(t, 0, msg) for t, msg in timed[odom]]
    events.sort(key=lambda e: (e[0], e[1]))
    return events


def _stamp(msg: Any) -> float:
    return stamp_to_time(msg.header.stamp.sec, msg.header.stamp.nanosec)


def replay_log(log: Path, scenario: Scenario, out_dir: Path, *,
               odom_topic: str | None = None, scan_topic: str | None = None,
               notes: list[str] | None = None) -> dict[str, Any]:
    """Replay ``log`` (an .mcap file or a rosbag2 directory) through the scenario's stack;
    writes ``out_dir``/commands.csv and metrics.json (checked, loaded and computed before
    anything is written). Topics not named are the scenario's ``hardware`` ones (what the
    stack read on the car) when the log has them, else the usual names (a sim run's
    run.mcap has /scan and /odom). What had to be re-timed is appended to ``notes``."""
    out_dir = check_out_dir(out_dir)
    hw = scenario.hardware
    events = read_sensor_log(log, scan_topic=scan_topic, odom_topic=odom_topic,
                             scan_topics=(hw.scan_topic, SCAN_TOPIC),
                             odom_topics=(hw.odom_topic, *ODOM_TOPICS), notes=notes)
    track = load_track(scenario.track, centerline=scenario.centerline)
    stack = Stack(scenario.stack_config(), track.centerline,
                  bounds=track.bounds, seed=named_seeds(scenario.seed)["stack"])
    dt = scenario.rates.physics_dt
    driver = StackDriver(stack, scenario.rates, scenario.latency, NullRecorder())
    # Replay in time since the log's first whole second: stamps near a Unix epoch (car logs,
    # sbamp-twin's MCAPs) have ~1e-7 s float steps, which would shift tick decisions.
    base = float(np.floor(events[0][0]))
    events = [(s - base, order, msg) for s, order, msg in events]
    t0_tick = round(events[0][0] / dt)
    # The driver's clocks start at the log's first tick, as the sim's start at 0.
    driver.control_clock.offset_ticks = t0_tick
    driver.plan_clock.offset_ticks = t0_tick
    rows: list[tuple[float, float, float, int]] = []
    i, n = 0, len(events)
    tick = t0_tick
    end_tick = round(events[-1][0] / dt)
    while tick <= end_tick:
        # Every message stamped in this tick, re-stamped on the tick grid.
        while i < n and round(events[i][0] / dt) <= tick:
            _, order, msg = events[i]
            msg = dataclasses.replace(msg, stamp=tick * dt)
            (stack.on_odometry if order == 0 else stack.on_scan)(msg)
            i += 1
        out = driver.tick(tick)
        if out is not None:
            cmd, state = out
            rows.append((base + tick * dt, cmd.speed, cmd.steering_angle,
                         int(state.valid_reference)))
        nxt = driver.next_tick()
        if i < n:
            nxt = min(nxt, round(events[i][0] / dt))
        tick = max(tick + 1, nxt)
    make_out_dir(out_dir)
    table = np.asarray(rows, dtype=np.float64).reshape(-1, 4)
    with atomic_path(out_dir / "commands.csv") as tmp:
        np.savetxt(tmp, table, delimiter=",", fmt=["%.6f", "%.9g", "%.9g", "%d"],
                   header="t,speed,steering_angle,valid_reference", comments="")
    duration = (end_tick - t0_tick) * dt
    metrics = {
        "log": str(log),
        "scenario": scenario.name,
        "arm": scenario.arm,
        "messages": n,
        "commands": len(rows),
        "duration_s": round(duration, 6),
        "valid_command_rate_hz": round(float(table[:, 3].sum()) / max(duration, 1e-9), 6),
        "safety_interventions": stack.safety.report(),
    }
    write_json(out_dir / "metrics.json", metrics, sort_keys=True)
    if notes is not None:
        n_scans = sum(e[1] == 1 for e in events)  # (order 1: a scan, 0: odometry)
        notes.extend(refusal_notes(stack.safety.rejected, n_scans, n - n_scans))
    return metrics


def refusal_notes(rejected: dict[str, int], scans: int, odometry: int) -> list[str]:
    """A line for each input the safety layer refused most of (the replayed commands are
    zero while it does): how many, and why."""
    out = []
    for source, total in (("scan", scans), ("odometry", odometry)):
        reasons = {k[len(source) + 1:]: v for k, v in rejected.items()
                   if k.startswith(source + "_")}
        refused = sum(reasons.values())
        if total and refused > total / 2:
            why = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in
                            sorted(reasons.items(), key=lambda kv: -kv[1]))
            out.append(f"the safety layer refused {refused} of {total} {source} messages "
                       f"({why}): the car is held at zero speed without them")
    return out

