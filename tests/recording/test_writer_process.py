"""The writer process: the same files as inline writing, errors raised where the run sees
them, and complete files however the run's process ends."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from sbamp_twin.errors import RecordingError
from sbamp_twin.messages import Odometry, Pose2D, Scan, Twist2D
from sbamp_twin.recording import writer_host
from sbamp_twin.recording.base import StaticScene
from sbamp_twin.recording.factory import open_recorders
from sbamp_twin.recording.mcap import McapRecorder
from sbamp_twin.recording.writer_host import ProcessLink
from sbamp_twin.runtime.sim_runner import run_scenario
from sbamp_twin.scenario import load_scenario
from tests.bridge.ros_procs import wait_until
from tests.recording.test_rerun_equivalence import rrd_content

ROOT = Path(__file__).resolve().parents[2]


def _scene() -> StaticScene:
    from sbamp_twin.params import F1TENTH

    return StaticScene("test", [], np.array([[0.0, 0.0], [10.0, 0.0]]), False, F1TENTH,
                       (-1.0, -1.0, 11.0, 1.0))


def _mcap_summary(path: Path):  # type: ignore[no-untyped-def]
    from mcap.reader import make_reader

    with path.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        topics = sorted({ch.topic for _, ch, _ in reader.iter_messages()})
    return summary, topics


def _complete_mcap(path: Path):  # type: ignore[no-untyped-def]
    """The summary and topics of ``path``, which must be a complete file (footer, stats)."""
    summary, topics = _mcap_summary(path)
    assert summary is not None and summary.statistics is not None
    return summary, topics


def _empty_recording(path: Path) -> None:
    """A process-written MCAP opened, begun and closed: it must be complete."""
    rec = McapRecorder(path, writer="process")
    rec.begin(_scene())
    rec.close()
    _complete_mcap(path)


def test_the_writer_process_writes_what_inline_writing_does(tmp_path: Path) -> None:
    # disturbances, an obstacle and events included: every stream of both files
    sc = load_scenario(ROOT / "scenarios" / "exp2_combined.yaml").with_overrides(
        duration_s=10.0)
    for writer in ("process", "inline"):
        record = {**sc.record.model_dump(), "writer": writer}
        run_scenario(sc.with_overrides(record=record), tmp_path / writer)
    proc, inline = tmp_path / "process", tmp_path / "inline"
    assert (proc / "run.mcap").read_bytes() == (inline / "run.mcap").read_bytes()
    a, ta = rrd_content(proc / "recording.rrd")
    b, tb = rrd_content(inline / "recording.rrd")
    # the planner's latency is wall-clock time, measured afresh in every run
    latency = [k for k in a if k[0] == "/series/planner/latency_ms"]
    assert latency and all(len(a[k]) == len(b[k]) for k in latency)
    for k in latency:
        del a[k], b[k]
    assert a.keys() == b.keys() and ta == tb
    for key in a:
        assert a[key] == b[key], key


def test_relative_paths_are_this_process_s_working_directory(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    writer_host.writer_host()  # started elsewhere, as a test session's or a sweep's is
    monkeypatch.chdir(tmp_path)
    _empty_recording(Path("rel.mcap"))
    _complete_mcap(tmp_path / "rel.mcap")


def test_a_writer_that_fails_is_reported_with_its_file_at_the_next_hand_over(
        tmp_path: Path) -> None:
    link = ProcessLink("run.mcap", "mcap", {"path": str(tmp_path / "no such dir" / "x.mcap")})
    wait_until(lambda: link.host.failure(link.id) is not None, 60.0, "the failure to come back")
    with pytest.raises(RecordingError, match=r"run\.mcap: .*FileNotFoundError"):
        link.call("write", None)
    link.close()  # already reported: closing says nothing more
    # the writer process itself is fine: the next writer works
    _empty_recording(tmp_path / "good.mcap")


def test_a_file_the_writer_cannot_create_is_one_error_line_from_the_cli(
        tmp_path: Path) -> None:
    from tests.cli_run import run_cli

    out = tmp_path / "run"
    out.mkdir()
    # the staged MCAP's name leads nowhere (a dangling link): only the writer finds out
    (out / ".run.partial.mcap").symlink_to(tmp_path / "no such dir" / "run.mcap")
    code, text = run_cli("run", str(ROOT / "scenarios" / "straightaway.yaml"),
                         "--duration", "6", "--record", "--out", str(out))
    errors = [line for line in text.splitlines() if line.startswith("error:")]
    assert code == 1 and "Traceback" not in text, text
    assert len(errors) == 1 and ".run.partial.mcap" in errors[0], text
    assert "FileNotFoundError" in errors[0], text
    assert not (out / "run.mcap").exists() and not (out / "recording.rrd").exists()


def test_commands_for_writers_that_are_not_open_do_not_end_the_writer_process(
        tmp_path: Path) -> None:
    host = writer_host.writer_host()
    host.send(("call", 10**9, "write", (None,)))
    host.send(("close", 10**9))
    _empty_recording(tmp_path / "after.mcap")
    assert writer_host.writer_host() is host and host.proc.poll() is None


def test_an_error_while_writing_is_raised_by_close(tmp_path: Path) -> None:
    link = ProcessLink("run.mcap", "mcap", {"path": str(tmp_path / "x.mcap")})
    link.call("write", "not a batch")  # fails in the writer process
    with pytest.raises(RecordingError, match=r"run\.mcap: the recording writer failed: "
                                             r"AttributeError"):
        link.close()


def _log_some(rec: McapRecorder, n: int) -> None:
    for i in range(n):
        rec.set_time(0.01 * i, i)
        rec.log_odometry(Odometry(0.01 * i, Pose2D(0.01 * i, 0.0, 0.0), Twist2D(1.0)))
        if i % 7 == 0:
            rec.log_scan(Scan(0.01 * i, -2.0, 0.005, 0.05, 25.0,
                              np.full(812, 3.0, np.float32)), Pose2D(0, 0, 0))


def test_hand_overs_held_back_until_the_queue_drains_lose_nothing(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    host = writer_host.writer_host()
    monkeypatch.setattr(host, "MAX_QUEUED_BYTES", 0)  # each hand-over waits for the last
    rec = McapRecorder(tmp_path / "slow.mcap", writer="process")
    rec.FLUSH_MESSAGES = 40  # ~60 hand-overs
    rec.begin(_scene())
    _log_some(rec, 1200)
    rec.close()
    assert host._queued == 0
    summary, _ = _complete_mcap(tmp_path / "slow.mcap")
    counts = summary.statistics.channel_message_counts
    assert sum(counts.values()) == 2 * 1200 + 1200 // 7 + 1 + 1  # odom, tf, scans, tf_static


def test_a_killed_writer_process_is_a_clear_error_and_the_next_run_gets_a_new_one(
        tmp_path: Path) -> None:
    rec = McapRecorder(tmp_path / "a.mcap", writer="process")
    rec.begin(_scene())
    host = writer_host.writer_host()
    os.kill(host.proc.pid, signal.SIGKILL)
    wait_until(lambda: host._broken is not None, 60.0, "the host to notice")
    with pytest.raises(RecordingError, match=r"writer process exited \(code -9\)"):
        _log_some(rec, 3000)  # a hand-over after the death
        rec.close()
    again = McapRecorder(tmp_path / "b.mcap", writer="process")
    again.begin(_scene())
    _log_some(again, 500)
    again.close()
    assert writer_host.writer_host() is not host
    _, topics = _mcap_summary(tmp_path / "b.mcap")
    assert {"/odom", "/scan", "/tf", "/tf_static"} <= set(topics)


def test_files_are_finished_when_the_run_process_is_killed(tmp_path: Path) -> None:
    out = tmp_path / "out"
    script = textwrap.dedent(f"""
        import os, signal, sys
        sys.path.insert(0, {str(ROOT)!r})
        import numpy as np
        from pathlib import Path
        from sbamp_twin.recording import writer_host
        from sbamp_twin.recording.factory import open_recorders
        from tests.recording.test_writer_process import _log_some, _scene
        rec = open_recorders(Path({str(out)!r}), rerun=True, mcap=True)
        rec.begin(_scene())
        for r in rec.recorder.recorders:
            _log_some(r, 2500)
            r.flush()
        print(writer_host.writer_host().proc.pid, flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    writer_pid = int(proc.stdout.split()[-1])

    def gone() -> bool:
        try:
            os.kill(writer_pid, 0)
        except ProcessLookupError:
            return True
        # a zombie (its parent is dead; init reaps it) has finished too
        stat = Path(f"/proc/{writer_pid}/stat")
        return not stat.exists() or stat.read_text().rsplit(")", 1)[1].split()[0] == "Z"

    wait_until(gone, 120.0, "the writer process to finish the files")
    # A killed run never replaces an earlier one: its files stay under their staged names,
    # and they are complete, with what reached the writer process before the kill (what
    # was still queued in the killed process is lost, as unflushed buffers would be).
    assert not (out / "run.mcap").exists()
    summary, topics = _complete_mcap(out / ".run.partial.mcap")
    assert summary.statistics.message_count > 1000 and "/scan" in topics
    from rerun.chunk import RrdReader

    chunks = RrdReader(out / ".recording.partial.rrd").stream().to_chunks()
    assert {"/map/car/footprint", "/map/centerline"} <= {c.entity_path for c in chunks}


def test_a_forked_process_starts_its_own_writer_process(tmp_path: Path) -> None:
    first = McapRecorder(tmp_path / "parent.mcap", writer="process")
    first.begin(_scene())
    parent_host = writer_host.writer_host()
    pid = os.fork()
    if pid == 0:  # the child: record with a host of its own, then report by exit code
        code = 1
        try:
            rec = McapRecorder(tmp_path / "child.mcap", writer="process")
            rec.begin(_scene())
            _log_some(rec, 300)
            rec.close()
            ok = writer_host.writer_host().pid == os.getpid()
            code = 0 if ok and (tmp_path / "child.mcap").stat().st_size > 1000 else 2
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    _log_some(first, 300)  # the parent's host is untouched by the child's
    first.close()
    assert writer_host.writer_host() is parent_host
    _complete_mcap(tmp_path / "parent.mcap")


def test_without_a_writer_process_the_files_are_written_inline(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(writer_host, "_HOST", None)
    monkeypatch.setattr(sys, "executable", str(tmp_path / "no-python"))
    with pytest.warns(RuntimeWarning, match="no recording writer process"):
        rec = open_recorders(tmp_path, rerun=False, mcap=True)
    rec.begin(_scene())
    rec.close()
    _complete_mcap(tmp_path / "run.mcap")
