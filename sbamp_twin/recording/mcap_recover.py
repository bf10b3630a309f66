"""An MCAP file cut short (its recorder was killed, a disk filled up), read up to the cut.

Such a file has no summary and no closing magic, so indexed readers (rosbags, the mcap
library's seeking reader) refuse it, although every chunk before the cut is intact. This
module streams the file's records from the start, keeps the schemas, channels and messages
of every complete record (a chunk cut in the middle is lost whole: its checksum cannot be
checked) and writes them to a new, complete MCAP that any reader opens: what the mcap
CLI's ``mcap recover`` does, without asking a user to install it.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from mcap.records import Channel, Header, McapRecord, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer


@dataclass(frozen=True)
class Recovered:
    """What ``recover`` wrote: ``path``, its message count and the last log time (ns)."""

    path: Path
    messages: int
    last_log_time_ns: int


def _readable_records(f: IO[bytes]) -> Iterator[McapRecord]:
    """The file's records in order, up to the first one that is cut off or damaged."""
    records = StreamReader(f, validate_crcs=True).records
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except Exception:  # EndOfFile at the cut; struct, CRC or codec errors in a torn record
            return
        yield record


def recover(source: Path, target: Path) -> Recovered | None:
    """Copy every readable message of ``source`` into a complete MCAP at ``target``.

    Returns None (and writes nothing) when ``source`` is not an MCAP or holds no readable
    message. Messages whose channel or schema record never came are left out (they cannot
    be decoded)."""
    with Path(source).open("rb") as f:
        records = _readable_records(f)
        header = next(records, None)
        if not isinstance(header, Header):
            return None
        kept: list[McapRecord] = []
        schema_ids: set[int] = set()
        channel_ids: set[int] = set()
        for record in records:
            if isinstance(record, Schema):
                schema_ids.add(record.id)
            elif isinstance(record, Channel) and (record.schema_id == 0
                                                  or record.schema_id in schema_ids):
                channel_ids.add(record.id)
            elif not (isinstance(record, Message) and record.channel_id in channel_ids):
                continue
            kept.append(record)
    messages = [r for r in kept if isinstance(r, Message)]
    if not messages:
        return None
    schemas: dict[int, int] = {}  # source id -> target id
    channels: dict[int, int] = {}
    with Path(target).open("wb") as out:
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start(profile=header.profile, library=header.library)
        for r in kept:
            if isinstance(r, Schema) and r.id not in schemas:
                schemas[r.id] = writer.register_schema(r.name, r.encoding, r.data)
            elif isinstance(r, Channel) and r.id not in channels:
                channels[r.id] = writer.register_channel(
                    r.topic, r.message_encoding, schemas.get(r.schema_id, 0), dict(r.metadata))
            elif isinstance(r, Message):
                writer.add_message(channels[r.channel_id], r.log_time, r.data,
                                   r.publish_time, r.sequence)
        writer.finish()
    return Recovered(Path(target), len(messages), max(m.log_time for m in messages))


__all__ = ["Recovered", "recover"]
