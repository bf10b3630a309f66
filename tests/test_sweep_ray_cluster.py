"""The Ray executor against a real Ray cluster (a head node the test starts on loopback):
the same trials as the local pool, bit for bit, with every trial's files collected back
to the driver's OUT."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from sbamp_twin.metrics import without_wall_clock

pytest.importorskip("ray")
pytestmark = pytest.mark.slow

SCENARIO = """\
name: ray_cluster
track: corridor_5x2
duration_s: 1.5
disturbances:
  - {kind: teleport, at: 0.5, trigger: before_planning_cycle, dtheta: 0.5}
record: {rerun: false, mcap: false}
sweep: {trials: 2, arms: [sbamp, rrt_pure_pursuit]}
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def ray_cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A one-node Ray cluster in its own process group (stopped with it, so no other Ray
    instance on the machine is touched); yields its address."""
    port = _free_port()
    tmp = tmp_path_factory.mktemp("ray")
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    cmd = [sys.executable, "-m", "ray.scripts.scripts", "start", "--head", "--block",
           f"--port={port}", "--node-ip-address=127.0.0.1", "--num-cpus=2",
           "--include-dashboard=false", "--disable-usage-stats",
           f"--temp-dir={tmp}"]
    head = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    address = f"127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 90
        while True:
            probe = subprocess.run([sys.executable, "-c", "import ray; "
                                    f"ray.init(address='{address}'); ray.shutdown()"],
                                   env=env, capture_output=True, text=True)
            if probe.returncode == 0:
                break
            if head.poll() is not None or time.monotonic() > deadline:
                out = head.stdout.read() if head.stdout else ""
                pytest.fail(f"the Ray head did not come up: {out[-2000:]}")
            time.sleep(1.0)
        yield address
    finally:
        try:
            # SIGINT: `ray start --block` stops its processes at once (~1 s); on SIGTERM
            # it waits ~30 s for them
            os.killpg(head.pid, signal.SIGINT)
            head.wait(timeout=30)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            os.killpg(head.pid, signal.SIGKILL)


def _sweep(scenario: Path, out: Path, *extra: str, env: dict[str, str]) -> dict:
    proc = subprocess.run([sys.executable, "-m", "sbamp_twin.cli", "sweep", str(scenario),
                           "--out", str(out), "--workers", "2", *extra],
                          env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads((out / "summary.json").read_text())


def test_a_sweep_on_a_ray_cluster_equals_the_local_one(ray_cluster: str,
                                                       tmp_path: Path) -> None:
    scenario = tmp_path / "ray_cluster.yaml"
    scenario.write_text(SCENARIO)
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    local = _sweep(scenario, tmp_path / "local", env=env)
    remote = _sweep(scenario, tmp_path / "ray", "--executor", "ray",
                    env={**env, "RAY_ADDRESS": ray_cluster, "RAY_USAGE_STATS_ENABLED": "0"})
    assert remote["executor"] == "ray" and local["executor"] == "local"
    assert remote["ray"]["address"] == ray_cluster
    assert remote["ray"]["nodes"] and remote["ray"]["peak_worker_rss_mib"] > 50
    assert remote["completed"] == local["completed"] == 4
    by_key = {(t["arm"], t["seed"]): t for t in local["trials"]}
    collected = 0
    for tr in remote["trials"]:
        mine = by_key[(tr["arm"], tr["seed"])]
        # deterministic per seed, whichever executor ran it
        assert without_wall_clock(tr["metrics"]) == without_wall_clock(mine["metrics"])
        out = Path(tr["out_dir"])
        assert out.is_relative_to(tmp_path / "ray")  # collected under the driver's OUT
        names = sorted(p.name for p in out.iterdir())
        assert names == ["metrics.json", "scene.json", "trajectory.csv"]
        assert (out / "trajectory.csv").read_bytes() == (
            Path(mine["out_dir"]) / "trajectory.csv").read_bytes()
        on_disk = json.loads((out / "metrics.json").read_text())
        assert without_wall_clock(on_disk) == without_wall_clock(tr["metrics"])
        collected += sum(p.stat().st_size for p in out.iterdir())
    assert remote["ray"]["collected_mib"] == pytest.approx(collected / 2**20, abs=1e-3)


def test_an_unreachable_ray_address_is_one_line(tmp_path: Path) -> None:
    scenario = tmp_path / "ray_cluster.yaml"
    scenario.write_text(SCENARIO)
    env = {**os.environ, "RAY_ADDRESS": f"127.0.0.1:{_free_port()}",
           "RAY_USAGE_STATS_ENABLED": "0"}
    proc = subprocess.run([sys.executable, "-m", "sbamp_twin.cli", "sweep", str(scenario),
                           "--out", str(tmp_path / "out"), "--executor", "ray"],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert re.search(r"RAY_ADDRESS=127\.0\.0\.1:\d+: cannot connect", lines[-1]), lines
    assert "Traceback" not in proc.stderr
