"""Helpers for the two-process tests: start ``sbamp-twin`` commands and stop them."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

PRIORITY = -10  # nice value for the car and stack processes, where allowed


def _raise_priority() -> None:
    # These tests run in real time. On a car the control process gets a raised priority
    # too; here it keeps other work on a shared 2-core machine from starving the two nodes.
    # Without the permission the processes run at normal priority.
    try:
        os.nice(PRIORITY)
    except OSError:
        pass


def cli(*args: str, log: Path) -> subprocess.Popen[bytes]:
    """``python -m sbamp_twin.cli ARGS`` in the background, output to ``log``."""
    env = {**os.environ, "MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"}
    with open(log, "wb") as out:  # the child keeps its own copy of the descriptor
        return subprocess.Popen([sys.executable, "-m", "sbamp_twin.cli", *args], stdout=out,
                                stderr=subprocess.STDOUT, env=env,
                                preexec_fn=_raise_priority)


def stop(proc: subprocess.Popen[bytes], sig: int = signal.SIGTERM, timeout: float = 20.0) -> int:
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait(5)


def wait(proc: subprocess.Popen[bytes], timeout: float) -> int:
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)
        raise


def scenario_file(tmp: Path, name: str, **fields: Any) -> Path:
    """A scenario YAML with ``fields`` (a straightaway with no disturbances by default)."""
    doc: dict[str, Any] = {"name": name, "track": "straightaway", "arm": "sbamp",
                           "duration_s": 10.0, "seed": 0, "nominal_speed": 1.0,
                           "record": {"rerun": False, "mcap": False}}
    doc.update(fields)
    path = tmp / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def metrics(out: Path) -> dict[str, Any]:
    return json.loads((out / "metrics.json").read_text())


def wait_until(cond: Callable[[], Any], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


def start_pair(
    tmp: Path, scenario: Path, car_out: Path, *stack_args: str, bridge_args: tuple[str, ...] = ()
) -> tuple[subprocess.Popen[bytes], subprocess.Popen[bytes]]:
    """The bridge, then (once it is up) ``run --hardware``, as the docs say to start them."""
    log = tmp / "bridge.log"
    bridge = cli("bridge", str(scenario), "--out", str(car_out), *bridge_args, log=log)
    wait_until(lambda: "waiting for a node" in log.read_text() or bridge.poll() is not None,
               120, "the bridge to start")
    stack = cli("run", str(scenario), "--hardware", *stack_args, log=tmp / "stack.log")
    return bridge, stack
