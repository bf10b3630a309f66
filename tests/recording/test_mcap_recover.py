"""An MCAP cut short (a recorder killed before it wrote the end) is still a log: read up to
the cut by replay and calibrate, with a note; nothing readable is one clear line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sbamp_twin.errors import UserInputError
from sbamp_twin.recording.mcap import McapRecorder
from sbamp_twin.recording.mcap_recover import recover


def _messages(path: Path) -> list[tuple[str, int, int, bytes]]:
    from mcap.reader import make_reader

    with path.open("rb") as f:
        return [(c.topic, m.log_time, m.sequence, bytes(m.data))
                for _, c, m in make_reader(f, validate_crcs=True).iter_messages()]


@pytest.fixture
def whole(tmp_path: Path, frames, scene) -> Path:
    (tmp_path / "whole").mkdir()
    rec = McapRecorder(tmp_path / "whole", chunk_size=20_000, full_rate=True)
    rec.begin(scene)
    frames(rec, 300, np.random.default_rng(2))
    rec.close()
    return tmp_path / "whole" / "run.mcap"


def test_a_cut_file_yields_the_messages_of_its_complete_chunks(tmp_path: Path, whole) -> None:
    data = whole.read_bytes()
    everything = _messages(whole)
    cut = tmp_path / "killed.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    got = recover(cut, tmp_path / "copy.mcap")
    assert got is not None
    kept = _messages(got.path)
    assert 0 < len(kept) == got.messages < len(everything)
    assert sorted(kept) == sorted(everything[: len(kept)])  # a prefix, nothing made up
    assert got.last_log_time_ns == max(m[1] for m in kept)


def test_replay_and_calibrate_read_a_cut_log_up_to_the_cut(tmp_path: Path, whole) -> None:
    from sbamp_twin.runtime.replay import read_sensor_log
    from sbamp_twin.sim.calibrate import read_drive_log

    data = whole.read_bytes()
    cut = tmp_path / "killed.mcap"
    cut.write_bytes(data[: len(data) * 3 // 4])
    notes: list[str] = []
    events = read_sensor_log(cut, notes=notes)
    full = read_sensor_log(whole)
    assert 0 < len(events) < len(full)
    assert [e[:2] for e in events] == [e[:2] for e in full[: len(events)]]
    assert any("killed.mcap" in n and "breaks off" in n for n in notes)
    notes.clear()
    log = read_drive_log(cut, notes=notes)
    assert len(log.cmd_t) > 0 and len(log.t) > 0 and any("breaks off" in n for n in notes)


def test_a_file_cut_before_its_first_message_is_one_clear_line(tmp_path: Path, whole) -> None:
    from sbamp_twin.runtime.replay import read_sensor_log

    cut = tmp_path / "killed.mcap"
    cut.write_bytes(whole.read_bytes()[:300])  # the header and a schema or two
    assert recover(cut, tmp_path / "copy.mcap") is None
    not_mcap = tmp_path / "notes.mcap"
    not_mcap.write_text("hello")
    assert recover(not_mcap, tmp_path / "copy.mcap") is None
    for path in (cut, not_mcap):
        with pytest.raises(UserInputError) as err:
            read_sensor_log(path)
        assert path.name in str(err.value) and "\n" not in str(err.value)
