"""Build the recorder set of a run from its options.

``open_recorders`` is what the runtime calls with the scenario's ``record`` options. The
files are written under temporary names and moved into place when the recorders close
(``StagedRecorder``), so a run that fails or is killed never leaves a torn recording in
place of an earlier one. ``interrupt_deferred`` (from ``sbamp_twin.interrupts``, re-exported
here for the recorders) is the one guarantee every recorder relies on: the few places that
mutate a file writer's state (flushing a buffer, writing a footer) hold SIGINT and SIGTERM
back until they are done, so a signal that lands there cannot leave a half-written record;
the interrupt is raised right after, and the runtime's ``finally: close()`` still runs.
"""

from __future__ import annotations

from pathlib import Path

from sbamp_twin.errors import UserInputError
from sbamp_twin.interrupts import interrupt_deferred
from sbamp_twin.outputs import discard, staged_path
from sbamp_twin.recording.base import (
    MCAP_NAME,
    RRD_NAME,
    MultiRecorder,
    NullRecorder,
    Recorder,
    StagedRecorder,
)


def open_recorders(
    out_dir: Path,
    *,
    rerun: bool = True,
    mcap: bool = True,
    every_n: int = 1,
    full_rate: bool = False,
    writer: str = "process",
) -> Recorder:
    """The recorders a run asked for, writing into ``out_dir`` (created if missing).

    Returns a ``NullRecorder`` when both are off, else a ``StagedRecorder`` around the
    recorder (one on) or a ``MultiRecorder`` of both: the files appear under their final
    names when it closes. ``every_n`` thins scans, grids and DS fields (1 = all);
    ``full_rate`` records every sample (default: the viewer rates of each recorder);
    ``writer`` is where the files are encoded and written: "process" (the writer process
    beside the run, ``writer_host``) or "inline" (in the calling thread).
    """
    if every_n < 1:
        raise UserInputError(f"record.every_n must be >= 1, got {every_n}")
    if not (rerun or mcap):
        return NullRecorder()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    recorders: list[Recorder] = []
    files: list[tuple[Path, Path]] = []
    try:
        if rerun:
            # lazy: the rerun SDK (the viewer's format) loads only when a run records
            from sbamp_twin.recording.rerun import RerunRecorder

            files.append((staged_path(out_dir / RRD_NAME), out_dir / RRD_NAME))
            recorders.append(RerunRecorder(files[-1][0], every_n=every_n, full_rate=full_rate,
                                            writer=writer))
        if mcap:
            # lazy: the MCAP writer and its ROS schemas load only when a run records
            from sbamp_twin.recording.mcap import McapRecorder

            files.append((staged_path(out_dir / MCAP_NAME), out_dir / MCAP_NAME))
            recorders.append(McapRecorder(files[-1][0], every_n=every_n, full_rate=full_rate,
                                           writer=writer))
    except BaseException:
        for r in recorders:  # do not leak an open file when the second one fails
            r.close()
        for staged, _ in files:
            discard(staged)
        raise
    inner = recorders[0] if len(recorders) == 1 else MultiRecorder(recorders)
    return StagedRecorder(inner, files)


__all__ = ["MCAP_NAME", "RRD_NAME", "interrupt_deferred", "open_recorders"]
