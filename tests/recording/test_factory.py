"""open_recorders and the Ctrl-C guarantee: both files readable after SIGINT."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from sbamp_twin.errors import UserInputError
from sbamp_twin.recording.base import MultiRecorder, NullRecorder, StagedRecorder
from sbamp_twin.recording.factory import interrupt_deferred, open_recorders


def test_both_off_gives_a_null_recorder_and_writes_nothing(tmp_path: Path) -> None:
    rec = open_recorders(tmp_path / "out", rerun=False, mcap=False)
    assert isinstance(rec, NullRecorder)
    assert not (tmp_path / "out").exists()


def test_one_on_gives_that_recorder_and_both_give_a_multi_recorder(tmp_path: Path) -> None:
    from sbamp_twin.recording.mcap import McapRecorder

    only = open_recorders(tmp_path / "a", rerun=False, mcap=True)
    assert isinstance(only, StagedRecorder) and isinstance(only.recorder, McapRecorder)
    only.close()
    both = open_recorders(tmp_path / "b")
    assert isinstance(both, StagedRecorder)
    assert isinstance(both.recorder, MultiRecorder) and len(both.recorder.recorders) == 2
    both.close()
    assert (tmp_path / "b" / "recording.rrd").is_file()
    assert (tmp_path / "b" / "run.mcap").is_file()
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == ["recording.rrd", "run.mcap"]


def _earlier_run(out: Path) -> dict[str, bytes]:
    out.mkdir(parents=True)
    (out / "recording.rrd").write_bytes(b"earlier rrd")
    (out / "run.mcap").write_bytes(b"earlier mcap")
    return {p.name: p.read_bytes() for p in out.iterdir()}


def test_files_appear_under_their_names_only_on_close(tmp_path: Path) -> None:
    from tests.recording.conftest import corridor_scene

    out = tmp_path / "run"
    before = _earlier_run(out)
    rec = open_recorders(out)
    rec.begin(corridor_scene())
    assert {p.name: p.read_bytes() for p in out.glob("*") if not p.name.startswith(".")} \
        == before  # still the earlier run's, while the new one is being written
    rec.close()
    assert sorted(p.name for p in out.iterdir()) == ["recording.rrd", "run.mcap"]
    assert (out / "run.mcap").read_bytes() != before["run.mcap"]


def test_discard_leaves_an_earlier_run_untouched(tmp_path: Path) -> None:
    from tests.recording.conftest import corridor_scene

    out = tmp_path / "run"
    before = _earlier_run(out)
    rec = open_recorders(out)
    assert isinstance(rec, StagedRecorder)
    rec.begin(corridor_scene())
    rec.discard()
    rec.close()  # a no-op after discard
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_every_n_below_one_is_a_user_error(tmp_path: Path) -> None:
    with pytest.raises(UserInputError, match="every_n"):
        open_recorders(tmp_path, every_n=0)


def test_sigint_inside_deferred_block_is_raised_after_it() -> None:
    finished = []
    with pytest.raises(KeyboardInterrupt):
        with interrupt_deferred():
            signal.raise_signal(signal.SIGINT)
            finished.append("block ran to the end")
    assert finished == ["block ran to the end"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_nested_deferred_blocks_deliver_once_at_the_outermost() -> None:
    trace = []
    with pytest.raises(KeyboardInterrupt):
        with interrupt_deferred():
            with interrupt_deferred():
                signal.raise_signal(signal.SIGINT)
            trace.append("after inner block")
    assert trace == ["after inner block"]


CHILD = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    import numpy as np
    sys.path.insert(0, sys.argv[2])
    from conftest import corridor_scene, log_frames
    from sbamp_twin.recording.factory import open_recorders

    rec = open_recorders(Path(sys.argv[1]))
    try:
        rec.begin(corridor_scene())
        rng = np.random.default_rng(0)
        first = True
        while True:
            log_frames(rec, 50, rng)
            if first:
                print("logging", flush=True)
                first = False
    finally:
        rec.close()
    """
)


@pytest.mark.slow
def test_child_stopped_by_sigint_leaves_both_files_readable(tmp_path: Path) -> None:
    from rerun.chunk import RrdReader
    from rosbags.highlevel import AnyReader

    from sbamp_twin.ros.convert import ros2_typestore

    out = tmp_path / "run"
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(out), str(Path(__file__).parent)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "logging", child.stderr.read()
        time.sleep(0.5)  # let it get into the middle of logging and flushing
        child.send_signal(signal.SIGINT)
        _, err = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode != 0 and "KeyboardInterrupt" in err
    with AnyReader([out / "run.mcap"], default_typestore=ros2_typestore()) as reader:
        n = sum(1 for conn, _, raw in reader.messages() if reader.deserialize(raw, conn.msgtype))
        assert n > 0
        assert reader.topics["/odom"].msgcount > 0
    reader = RrdReader(out / "recording.rrd")
    rows = {c.entity_path: c.num_rows for c in reader.store().stream().to_chunks()}
    assert rows.get("/map/scan", 0) > 0
