"""SIGINT and SIGTERM, sent as real signals to a `sbamp-twin` child (default disposition),
stop `run` and `sweep` cleanly: readable recordings, metrics.json and summary.json."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sbamp_twin.interrupts import (
    Terminated,
    exit_code,
    interrupt_deferred,
    sigterm_as_interrupt,
    was_terminated,
)

ROOT = Path(__file__).resolve().parents[1]
EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143}


def test_sigterm_becomes_an_interrupt_inside_the_block_only() -> None:
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Terminated), sigterm_as_interrupt():
        signal.raise_signal(signal.SIGTERM)
    assert signal.getsignal(signal.SIGTERM) == before
    assert exit_code() == 143
    assert issubclass(Terminated, KeyboardInterrupt)  # every Ctrl-C cleanup path runs


def test_sigterm_inside_a_deferred_block_is_delivered_after_it() -> None:
    finished = []
    with pytest.raises(Terminated), sigterm_as_interrupt():
        with interrupt_deferred():
            signal.raise_signal(signal.SIGTERM)
            finished.append("block ran to the end")
    assert finished == ["block ran to the end"]


def _env() -> dict[str, str]:
    return {**os.environ, "COLUMNS": "120", "PYTHONUNBUFFERED": "1"}


def _wait_for(predicate, proc: subprocess.Popen, what: str, timeout: float = 300.0) -> None:
    deadline = time.time() + timeout  # a fresh clone compiles the numba kernels first
    while time.time() < deadline:
        if predicate():
            return
        if proc.poll() is not None:
            raise AssertionError(f"child ended before {what}: {proc.communicate()[1]}")
        time.sleep(0.1)
    proc.kill()
    raise AssertionError(f"timed out waiting for {what}")


def assert_recordings_readable(out: Path) -> None:
    from mcap.reader import make_reader
    from rerun.chunk import RrdReader

    rows = {c.entity_path: c.num_rows for c in RrdReader(out / "recording.rrd").stream()
            .to_chunks()}
    assert rows.get("/map/scan", 0) > 0
    with (out / "run.mcap").open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None  # footer written
        topics = {ch.topic for _, ch, _ in reader.iter_messages()}
    assert {"/scan", "/odom", "/drive"} <= topics


@pytest.mark.slow
@pytest.mark.parametrize(("sig", "group"), [(signal.SIGINT, False), (signal.SIGTERM, False),
                                            (signal.SIGINT, True)],
                         ids=["SIGINT", "SIGTERM", "Ctrl-C to the process group"])
def test_signal_stops_run_with_recordings_metrics_and_trajectory(
        tmp_path: Path, sig: signal.Signals, group: bool) -> None:
    # "group": what a terminal's Ctrl-C does, the recording writer process gets it too
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sbamp_twin.cli", "run",
         str(ROOT / "scenarios" / "exp3_loop_disturbances.yaml"), "--duration", "120",
         "--record", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
        start_new_session=group)
    # The staged recordings are opened once everything has loaded, right before the loop;
    # the MCAP grows batch by batch (2,048 messages, a few sim seconds) as the run goes.
    staged = out / ".run.partial.mcap"
    _wait_for(lambda: staged.exists() and staged.stat().st_size > 50_000, proc,
              "the run to get going")
    if group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == EXIT[sig], err
    assert "Traceback" not in err and "interrupted" in err
    metrics = json.loads((out / "metrics.json").read_text(), parse_constant=_no_constants)
    assert metrics["interrupted"] is True
    assert 0 < metrics["duration_s"] < 120
    traj = (out / "trajectory.csv").read_text().splitlines()
    assert traj[0] == "t,x,y,theta,speed" and len(traj) > 2
    assert float(traj[-1].split(",")[0]) <= metrics["duration_s"] + 1e-6
    assert_recordings_readable(out)
    assert not list(out.glob(".*.partial*")), "staged files left behind"


@pytest.mark.slow
def test_sigterm_stops_a_sweep_with_a_summary_and_readable_trial_recordings(
        tmp_path: Path) -> None:
    scen = tmp_path / "tiny.yaml"
    scen.write_text(
        "name: tiny\ntrack: corridor_5x2\nduration_s: 2.0\n"
        "disturbances:\n  - {kind: teleport, at: 0.5, trigger: before_planning_cycle, "
        "dtheta: 0.5}\nsweep:\n  trials: 6\n  parameter: disturbances.0.dtheta\n"
        "  values: [0.3, 0.6]\n")
    out = tmp_path / "sweep"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sbamp_twin.cli", "sweep", str(scen), "--out", str(out),
         "--workers", "1", "--record"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    _wait_for(lambda: len(list(out.glob("*/*/seed_*/metrics.json"))) >= 2, proc,
              "two finished trials")
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text(), parse_constant=_no_constants)
    assert summary["interrupted"] is True
    assert 2 <= summary["completed"] < summary["planned"] == 24
    listed = {tr["out_dir"] for tr in summary["trials"]}
    for tr in summary["trials"]:
        assert tr["metrics"]["interrupted"] is False
        assert_recordings_readable(Path(tr["out_dir"]))
    # The trial the signal cut short wrote its part (interrupted: true), is not in the
    # summary and runs again on resume.
    for m in out.glob("*/*/seed_*/metrics.json"):
        if json.loads(m.read_text())["interrupted"]:
            assert str(m.parent) not in listed


def _no_constants(name: str) -> None:
    raise AssertionError(f"metrics hold {name}: not strict JSON")


def test_a_sigterm_whose_exception_was_lost_in_a_finaliser_still_stops_a_run(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # Seen in CI: SIGTERM landed in rerun's RecordingStream.__del__, the Terminated raised
    # there was printed as "Exception ignored" and the sweep ran to its end with exit 0.
    import sbamp_twin.interrupts as interrupts
    from sbamp_twin.runtime.sim_runner import run_scenario
    from sbamp_twin.scenario import load_scenario

    monkeypatch.setattr(interrupts, "_received", [])
    monkeypatch.setattr(interrupts, "_terminated_in_block", [False])

    class Finaliser:
        def __del__(self) -> None:
            os.kill(os.getpid(), signal.SIGTERM)  # the handler raises here: lost

    sc = load_scenario(ROOT / "scenarios" / "straightaway.yaml").with_overrides(duration_s=1.0)
    with sigterm_as_interrupt():
        f = Finaliser()
        del f
        assert was_terminated()
        with pytest.raises(Terminated, match="raised again"):
            run_scenario(sc, None, record=False)
    run_scenario(sc, None, record=False)  # outside the block an old SIGTERM stops nothing
