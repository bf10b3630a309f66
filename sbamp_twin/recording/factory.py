"""Build the recorder set of a run from its options, and keep the files whole on Ctrl-C.

``open_recorders`` is what the runtime calls with the scenario's ``record`` options.
``interrupt_deferred`` is the one guarantee every recorder relies on: the few places that
mutate a file writer's state (flushing a buffer, writing a footer) hold SIGINT back until
they are done, so a Ctrl-C that lands there cannot leave a half-written record; the
KeyboardInterrupt is raised right after, and the runtime's ``finally: close()`` still runs.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType

from sbamp_twin.recording.base import MultiRecorder, NullRecorder, Recorder

RRD_NAME = "recording.rrd"
MCAP_NAME = "run.mcap"


@contextmanager
def interrupt_deferred() -> Iterator[None]:
    """Hold SIGINT back for the duration of the block, then deliver it.

    Only the main thread can change signal handlers; elsewhere this is a no-op (signals
    are delivered to the main thread anyway).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[tuple[int, FrameType | None]] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        pending.append((signum, frame))

    try:
        previous = signal.signal(signal.SIGINT, hold)
    except (ValueError, TypeError):  # e.g. an embedded interpreter without signals
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if pending:
            if callable(previous):
                previous(*pending[0])  # default_int_handler raises KeyboardInterrupt here
            elif previous == signal.SIG_DFL:
                signal.raise_signal(signal.SIGINT)


def open_recorders(
    out_dir: Path, *, rerun: bool = True, mcap: bool = True, every_n: int = 1
) -> Recorder:
    """The recorders a run asked for, writing into ``out_dir`` (created if missing).

    Returns a ``NullRecorder`` when both are off, the single recorder when one is on and a
    ``MultiRecorder`` otherwise. ``every_n`` thins scans, grids and DS fields (1 = all).
    """
    if every_n < 1:
        from sbamp_twin.errors import UserInputError

        raise UserInputError(f"record.every_n must be >= 1, got {every_n}")
    if not (rerun or mcap):
        return NullRecorder()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    recorders: list[Recorder] = []
    try:
        if rerun:
            from sbamp_twin.recording.rerun import RerunRecorder

            recorders.append(RerunRecorder(out_dir / RRD_NAME, every_n=every_n))
        if mcap:
            from sbamp_twin.recording.mcap import McapRecorder

            recorders.append(McapRecorder(out_dir / MCAP_NAME, every_n=every_n))
    except BaseException:
        for r in recorders:  # do not leak an open file when the second one fails
            r.close()
        raise
    return recorders[0] if len(recorders) == 1 else MultiRecorder(recorders)


__all__ = ["MCAP_NAME", "RRD_NAME", "interrupt_deferred", "open_recorders"]
