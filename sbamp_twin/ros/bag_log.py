"""Reading other people's ROS 2 logs: where the log is, and which clock its messages are on.

``ros2 bag record`` writes a directory (``metadata.yaml`` plus ``.mcap`` or ``.db3``
files); a single ``.mcap`` file is a log too. rosbags reads both.

Each message carries two times: its header stamp (when the sensor or node says it was
made) and its log time (when the recorder received it). Header stamps are the better
clock, but on real cars they are not always set: drive commands from teleop or a
controller are often published with a zero stamp, some drivers never stamp, and a clock
can jump. ``message_times`` keeps the header stamps wherever they agree with the log's
receive times (up to a constant offset per topic: a transport delay, or a sim-time bag
recorded on the wall clock) and maps the others onto the best-stamped topic's clock
through their receive times, so every topic of a log shares one clock.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from sbamp_twin.errors import UserInputError
from sbamp_twin.messages import FloatArray

# Header and receive time of a topic may differ by a steady offset; a message whose own
# offset strays further than this from its topic's is re-timed (an unset stamp, a clock
# jump), and a topic whose offset differs this much from the reference topic's is on
# another clock. Transport and driver latency on a car are tens of milliseconds.
CLOCK_TOLERANCE_S = 1.0

T = TypeVar("T")
# MCAP schema encodings of other middlewares (https://mcap.dev/spec/registry)
NON_ROS_SCHEMAS = ("jsonschema", "protobuf", "flatbuffer", "ros1msg")


def log_source(path: Path) -> Path:
    """The log to open: an MCAP file, a rosbag2 directory, or a directory holding one .mcap
    (a run directory); checked, with one-line errors."""
    path = Path(path).expanduser()
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return path
        mcaps = sorted(path.glob("*.mcap"))
        if len(mcaps) == 1:  # e.g. a run directory of sbamp-twin (run.mcap)
            return mcaps[0]
        raise UserInputError(f"{path}: a directory, but not a ROS 2 bag (no metadata.yaml) "
                             f"and {'no' if not mcaps else len(mcaps)} .mcap files in it; give "
                             "the bag's directory or an .mcap file")
    if not path.is_file():
        raise UserInputError(f"log not found: {path}")
    return path


def unreadable_log(path: Path, exc: Exception) -> UserInputError:
    """The one-line error for a log rosbags cannot read (an MCAP cut short before its first
    readable message says so, and so does one with channels of non-ROS messages)."""
    if isinstance(exc, KeyError) and exc.args and exc.args[0] in NON_ROS_SCHEMAS:
        # rosbags refuses the whole file over one schema encoding it does not know
        return UserInputError(
            f"{path}: has channels of {exc.args[0]} messages beside the ROS 2 ones, and the "
            "ROS 2 log reader refuses the file over them; keep the ROS 2 topics with the "
            f"mcap CLI: mcap filter {path.name} -o ros2_only.mcap "
            "-y '^(/scan|/odom|/pf/pose/odom|/drive)$'")
    text = " ".join(str(exc).split()) or type(exc).__name__
    hint = ""
    if "magic" in text.lower() and path.suffix == ".mcap":
        hint = ("; the file has no end (a recording that was killed?) and no complete "
                "message before the cut")
    return UserInputError(f"{path}: cannot read as a ROS 2 log ({text}){hint}")


def read_log(path: Path, read: Callable[[Path], T], notes: list[str] | None = None) -> T:
    """``read(path)``: a reader of the log (rosbags) whose failures become one-line errors.

    An .mcap file that rosbags refuses is streamed up to where it breaks off (a recorder
    killed before it wrote the file's end, a full disk: ``recording.mcap_recover``), and
    ``read`` runs on that complete copy; a note in ``notes`` says how much was read."""
    try:
        return read(path)
    except UserInputError:
        raise
    except Exception as exc:  # rosbags raises several types for unreadable files
        if path.is_file() and path.suffix == ".mcap":
            # lazy: only a log rosbags refused needs the stream reader
            from sbamp_twin.recording.mcap_recover import recover

            with tempfile.TemporaryDirectory(prefix="sbamp-twin-log-") as d:
                try:
                    got = recover(path, Path(d) / path.name)
                    if got is not None:
                        result = read(got.path)
                        if notes is not None:
                            notes.append(f"{path.name}: the file breaks off (a recording that "
                                         f"was killed?); read its first {got.messages:,} "
                                         "messages, up to the cut")
                        return result
                except UserInputError:
                    raise
                except Exception:
                    pass  # not even the copy reads: the original error says why
        raise unreadable_log(path, exc) from None


def check_topic_types(path: Path, connections: Any, wanted: dict[str, str]) -> None:
    """A one-line error if a topic of ``wanted`` (topic -> ROS type name) carries another
    type in the log (rosbags connections, each with ``topic`` and ``msgtype``)."""
    for c in connections:
        if c.topic in wanted and c.msgtype != wanted[c.topic]:
            raise UserInputError(f"{path}: topic {c.topic} carries {c.msgtype}, "
                                 f"not {wanted[c.topic]}")


def choose_topic(named: str | None, candidates: Sequence[str], topics: Collection[str]
                 ) -> tuple[str | None, list[str]]:
    """The topic to read: ``named`` if given, else the first of ``candidates`` that the log
    has (None: none of them); and the other candidates the log has, for a note saying which
    was taken (none when one was named)."""
    found = [t for t in dict.fromkeys(candidates) if t in topics]
    chosen = named or (found[0] if found else None)
    return chosen, [] if named is not None else [t for t in found if t != chosen]


@dataclass(frozen=True)
class Retimed:
    """What ``message_times`` changed on one topic."""

    topic: str
    messages: int  # re-timed from their receive time
    total: int
    whole_topic: bool  # the topic's header stamps are on another clock (or unset)

    def describe(self) -> str:
        if self.whole_topic:
            return (f"{self.topic}: header stamps are unset or on another clock than the "
                    "other topics; its messages are timed by when the log received them")
        return (f"{self.topic}: {self.messages} of {self.total} messages have header stamps "
                "that disagree with when they were received (unset or a clock jump); those "
                "are timed by their receive time")


def _offsets(header: FloatArray, received: FloatArray) -> tuple[float, float]:
    """(median, median absolute deviation) of receive time - header stamp."""
    off = received - header
    med = float(np.median(off))
    return med, float(np.median(np.abs(off - med)))


def message_times(topics: dict[str, tuple[FloatArray, FloatArray]]
                  ) -> tuple[dict[str, FloatArray], list[Retimed]]:
    """One clock for every topic of a log.

    ``topics`` maps a topic to (header stamps, receive times) of its messages, in seconds.
    Returns the times to use per topic (header stamps where they hold, else receive times
    moved onto the reference topic's header clock) and what was re-timed. The reference is
    the topic whose stamps track its receive times most steadily. A topic whose messages
    all carry one stamp (unset: a driver that never stamps) is never the reference; when
    no topic has stamps, every message is timed by when the log received it."""
    if not topics:
        return {}, []
    # unset stamps say nothing about the clock (their offset's median is a receive time)
    unset = {t for t, (h, _) in topics.items() if len(h) > 1 and np.ptp(h) == 0.0}
    stats = {t: _offsets(np.asarray(h, np.float64), np.asarray(r, np.float64))
             for t, (h, r) in topics.items() if len(h) and t not in unset}
    if not stats and not unset:
        return {t: np.asarray(h, np.float64) for t, (h, _) in topics.items()}, []
    ref = min(stats, key=lambda t: (stats[t][1], t)) if stats else None
    ref_offset = stats[ref][0] if ref is not None else 0.0
    out: dict[str, FloatArray] = {}
    changes: list[Retimed] = []
    for topic, (header, received) in topics.items():
        h = np.asarray(header, np.float64)
        r = np.asarray(received, np.float64)
        if not len(h):
            out[topic] = h
            continue
        if topic in unset or abs(stats[topic][0] - ref_offset) > CLOCK_TOLERANCE_S:
            out[topic] = r - ref_offset
            changes.append(Retimed(topic, len(h), len(h), whole_topic=True))
            continue
        offset = stats[topic][0]
        bad = np.abs((r - h) - offset) > CLOCK_TOLERANCE_S
        times = h.copy()
        if bad.any():
            times[bad] = r[bad] - ref_offset
            changes.append(Retimed(topic, int(bad.sum()), len(h), whole_topic=False))
        out[topic] = times
    return out, changes


Row = tuple[Any, ...]


def retimed(rows: dict[str, list[Row]], notes: list[str] | None = None
            ) -> dict[str, list[Row]]:
    """Rows of (header stamp, receive time, value...) per topic as rows of (time, value...)
    on one clock (``message_times``); what was re-timed is appended to ``notes``."""
    times, changes = message_times({
        topic: (np.array([r[0] for r in rs], np.float64), np.array([r[1] for r in rs], np.float64))
        for topic, rs in rows.items()})
    if notes is not None:
        notes.extend(c.describe() for c in changes)
    return {topic: [(float(t), *r[2:]) for t, r in zip(times[topic], rs, strict=True)]
            for topic, rs in rows.items()}


__all__ = ["CLOCK_TOLERANCE_S", "Retimed", "check_topic_types", "choose_topic", "log_source",
           "message_times", "read_log", "retimed", "unreadable_log"]
