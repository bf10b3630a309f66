"""The recorder fan-out: every call reaches every recorder; close closes all."""

from __future__ import annotations

import pytest

from sbamp_twin.messages import Pose2D
from sbamp_twin.recording.base import MultiRecorder, NullRecorder, Recorder


class Counting(NullRecorder):
    def __init__(self, fail_close: bool = False) -> None:
        self.calls: list[tuple] = []
        self.closed = False
        self.fail_close = fail_close

    def set_time(self, t: float, step: int) -> None:
        self.calls.append(("set_time", t, step))

    def log_truth(self, pose: Pose2D, speed: float, steering: float) -> None:
        self.calls.append(("truth", pose, speed, steering))

    def close(self) -> None:
        self.closed = True
        if self.fail_close:
            raise OSError("disk full")


def test_calls_fan_out_in_order_and_close_reaches_everyone() -> None:
    a, b = Counting(fail_close=True), Counting()
    multi = MultiRecorder([a, b])
    assert isinstance(multi, Recorder)
    multi.set_time(1.0, 10)
    multi.log_truth(Pose2D(1, 2, 3), 0.5, 0.1)
    assert a.calls == b.calls == [("set_time", 1.0, 10), ("truth", Pose2D(1, 2, 3), 0.5, 0.1)]
    with pytest.raises(OSError):
        multi.close()
    assert a.closed and b.closed
    with pytest.raises(AttributeError):
        multi.not_a_method  # noqa: B018


class PlainClock(Counting):
    PLAIN_SET_TIME = True

    def set_time(self, t: float, step: int) -> None:
        self._t = t
        self._step = step


def test_recorders_with_a_plain_clock_get_the_time_from_one_call() -> None:
    a, b = PlainClock(), PlainClock()
    multi = MultiRecorder([a, b])
    multi.set_time(2.5, 25)
    assert (a._t, a._step, b._t, b._step) == (2.5, 25, 2.5, 25)
    mixed = MultiRecorder([PlainClock(), c := Counting()])  # one without: each is called
    mixed.set_time(1.0, 10)
    assert c.calls == [("set_time", 1.0, 10)]

    class Overriding(PlainClock):  # inherits the flag, not the plain set_time
        def set_time(self, t: float, step: int) -> None:
            self.calls.append(("set_time", t, step))

    d, e = Overriding(), PlainClock()
    e.set_time = lambda t, step: e.calls.append(("patched", t))  # type: ignore[method-assign]
    MultiRecorder([d, e]).set_time(4.0, 40)
    assert d.calls == [("set_time", 4.0, 40)] and e.calls == [("patched", 4.0)]


@pytest.mark.parametrize("kind", ["rerun", "mcap"])
def test_the_recorders_set_time_only_stores_the_time(tmp_path, kind: str) -> None:
    """The promise behind PLAIN_SET_TIME: MultiRecorder may assign _t and _step itself."""
    from sbamp_twin.recording.mcap import McapRecorder
    from sbamp_twin.recording.rerun import RerunRecorder

    rec = RerunRecorder(tmp_path) if kind == "rerun" else McapRecorder(tmp_path)
    assert type(rec).PLAIN_SET_TIME
    before = dict(vars(rec))
    rec.set_time(3.25, 3250)
    after = dict(vars(rec))
    changed = {k for k in after if after[k] is not before.get(k)}
    assert changed == {"_t", "_step"} and (rec._t, rec._step) == (3.25, 3250)
    rec.close()


def test_odometry_and_commands_reach_both_recorders_in_order() -> None:
    a, b = Counting(), Counting()
    seen: list[tuple] = []
    a.log_odometry = lambda odom: seen.append(("a", odom))  # type: ignore[method-assign]
    b.log_odometry = lambda odom: seen.append(("b", odom))  # type: ignore[method-assign]
    a.log_command = lambda c, s: seen.append(("a", c, s))  # type: ignore[method-assign]
    b.log_command = lambda c, s: seen.append(("b", c, s))  # type: ignore[method-assign]
    multi = MultiRecorder([a, b])
    multi.log_odometry("odom")
    multi.log_command("cmd", "state")
    assert seen == [("a", "odom"), ("b", "odom"), ("a", "cmd", "state"), ("b", "cmd", "state")]


def test_close_hands_every_buffer_to_its_writer_before_closing_any() -> None:
    """The writers (the Rerun SDK's threads, the MCAP writer's) then finish side by side;
    a flush that fails still leaves every recorder closed, and its error is raised."""
    events: list[str] = []

    class Buffered(NullRecorder):
        def __init__(self, name: str, fail_flush: bool = False) -> None:
            self.name, self.fail_flush, self.closed = name, fail_flush, False

        def flush(self) -> None:
            events.append(f"flush {self.name}")
            if self.fail_flush:
                raise OSError("disk full")

        def close(self) -> None:
            events.append(f"close {self.name}")
            self.closed = True

    a, b = Buffered("a", fail_flush=True), Buffered("b")
    with pytest.raises(OSError, match="disk full"):
        MultiRecorder([a, b]).close()
    assert events == ["flush a", "flush b", "close a", "close b"]
    assert a.closed and b.closed
