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
