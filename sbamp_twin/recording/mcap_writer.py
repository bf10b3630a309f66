"""A small MCAP file writer that takes messages in batches, with chunk bytes built by numpy.

The ``mcap`` library's ``Writer.add_message`` costs ~6 us per message in pure Python (a
record object, a dozen small stream writes, an index entry), which made it the largest
part of the MCAP recorder. Here a batch of N messages becomes one packed numpy array of
31-byte Message record headers interleaved with the payloads in a single join, cut into
chunks of ``chunk_size`` however big the batch is, and the per-channel Message Index
records of a chunk are built from arrays of times and offsets.
The few other records (header, schemas, channels, metadata, chunk, chunk index,
statistics, summary offsets, footer) are serialized by the ``mcap`` library's own record
classes, so their layout is the library's, not a copy of the spec. A finished chunk is
checksummed, compressed and written by one writer thread (zlib, zstd and file writes
release the GIL), in order with the metadata; ``finish`` waits for it.

File layout (the spec's indexed layout, so seeking and streaming readers both work):
magic, Header, Schemas and Channels (in the data section, before any chunk), Metadata,
then per chunk a Chunk (LZ4 frame, CRC of its records) followed by its Message Index
records; Data End (with the data-section CRC); a summary of repeated Schemas and
Channels, Statistics, Chunk Indexes and Metadata Indexes with one Summary Offset per
group; Footer (with the summary CRC); magic. Tests read the files with rosbags, with
mcap_ros2 and with the ``mcap`` library's seeking and streaming readers, CRCs checked.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from operator import itemgetter
from typing import IO

import lz4.frame
import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"

# Message record: opcode, record length, then channel id, sequence, log and publish time.
_MSG_HEADER = np.dtype(
    [("op", "u1"), ("len", "<u8"), ("ch", "<u2"), ("seq", "<u4"), ("log", "<u8"), ("pub", "<u8")]
)
_MSG_HEADER_SIZE = _MSG_HEADER.itemsize  # 31 (numpy packs structured dtypes by default)
_MSG_FIXED = _MSG_HEADER_SIZE - 9  # record content before the payload


COMPRESSIONS = ("zstd", "lz4", "")  # chunk compressions this writer makes ("": none)


def checked_compression(compression: str) -> str:
    """``compression`` if it is one of ``COMPRESSIONS`` (else a ValueError naming them)."""
    if compression not in COMPRESSIONS:
        raise ValueError(f"compression must be 'zstd', 'lz4' or '', got {compression!r}")
    return compression


class McapBatchWriter:
    """Writes one MCAP file; messages arrive in time-ordered batches (``write_batch``).

    ``chunk_size`` is the uncompressed size at which a chunk is closed; ``compression`` is
    "zstd" (level ``ZSTD_LEVEL``), "lz4" (frame format, as the ``mcap`` library writes it)
    or "" (none).
    """

    ZSTD_LEVEL = 3

    def __init__(
        self,
        stream: IO[bytes],
        *,
        profile: str,
        library: str,
        chunk_size: int = 1 << 20,
        compression: str = "zstd",
    ) -> None:
        self._compression = checked_compression(compression)
        self._stream = stream
        self._chunk_size = int(chunk_size)
        self._pos = 0
        self._crc = 0
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._seq: dict[int, int] = {}
        self._counts: dict[int, int] = {}
        self._metadata_indexes: list[MetadataIndex] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._n_metadata = 0
        self._n_messages = 0
        self._t_min: int | None = None
        self._t_max = 0
        # the open chunk: record bytes, and per batch (channels, log times, offsets)
        self._chunk_parts: list[memoryview] = []
        self._chunk_len = 0
        self._chunk_index: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        # the writer thread (started by the first finished chunk) and its pending work
        self._executor: ThreadPoolExecutor | None = None
        self._futures: list[Future[None]] = []
        self._write(MAGIC)
        self._write_record(Header(profile=profile, library=library))

    # ------------------------------------------------------------------ low level

    def _write(self, data: bytes) -> None:
        self._stream.write(data)
        self._crc = zlib.crc32(data, self._crc)
        self._pos += len(data)

    def _write_record(self, record: McapRecord) -> int:
        """Serialize one small record with the mcap library; returns its length."""
        builder = RecordBuilder()
        record.write(builder)
        data = builder.end()
        self._write(data)
        return len(data)

    # ------------------------------------------------------------------ definitions

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._write_record(schema)
        return schema.id

    def add_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]
    ) -> int:
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            metadata=dict(metadata),
            schema_id=schema_id,
        )
        self._channels.append(channel)
        self._seq[channel.id] = 0
        self._counts[channel.id] = 0
        self._write_record(channel)
        return channel.id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._finish_chunk()  # metadata lives outside chunks
        self._n_metadata += 1
        self._in_writer(self._write_metadata, name, dict(data))

    def _write_metadata(self, name: str, data: dict[str, str]) -> None:
        offset = self._pos
        length = self._write_record(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    # ------------------------------------------------------------------ messages

    def write_batch(
        self, channels: np.ndarray, log_times: np.ndarray, payloads: Sequence[bytes]
    ) -> None:
        """Append N messages (log time = publish time; sequence numbers per channel).

        ``channels`` and ``log_times`` (ns) are length-N arrays; the batch should be sorted
        by log time and start no earlier than the previous batch ended.
        """
        self.write_blocks(channels, log_times, payloads, [], sort=False)

    def write_blocks(
        self,
        channels: np.ndarray,
        log_times: np.ndarray,
        payloads: Sequence[bytes],
        blocks: Sequence[tuple[int, np.ndarray, np.ndarray]],
        *,
        sort: bool = True,
    ) -> None:
        """Append messages given as ``payloads`` (one bytes each, on ``channels`` at
        ``log_times``) and as ``blocks`` of fixed-size payloads: (channel, log times (n,),
        payload rows (n, size) uint8). With ``sort`` the records are written in log-time
        order, at equal times by channel id (then the payloads first, then the blocks in
        order).

        Fixed-size payloads (the high-rate topics) are encoded as arrays of rows and cost
        one bytes slice per message here, not an object per field."""
        chs = [np.asarray(channels, dtype=np.uint16).reshape(-1)]
        times = [np.asarray(log_times, dtype=np.uint64).reshape(-1)]
        sizes = [np.fromiter(map(len, payloads), dtype=np.int64, count=len(payloads))]
        for ch, t, rows in blocks:
            chs.append(np.full(len(rows), ch, dtype=np.uint16))
            times.append(np.asarray(t, dtype=np.uint64).reshape(-1))
            sizes.append(np.full(len(rows), rows.shape[1], dtype=np.int64))
        ch_all, t_all, size_all = np.concatenate(chs), np.concatenate(times), np.concatenate(sizes)
        n = len(ch_all)
        if n == 0:
            return
        # at equal times by channel, then as given (rows arrive grouped by topic)
        order = np.lexsort((ch_all, t_all)) if sort else np.arange(n)
        record_sizes = size_all + _MSG_HEADER_SIZE
        start_sorted = np.zeros(n, dtype=np.int64)
        np.cumsum(record_sizes[order][:-1], out=start_sorted[1:])
        hdr = np.empty(n, dtype=_MSG_HEADER)
        hdr["op"] = Opcode.MESSAGE
        hdr["len"] = size_all + _MSG_FIXED
        hdr["ch"] = ch_all
        hdr["log"] = t_all
        hdr["pub"] = t_all
        # per-channel sequence numbers follow log-time order and continue across batches
        ch_sorted = ch_all[order]
        seq_sorted = np.empty(n, dtype=np.uint32)
        for ch in np.unique(ch_sorted).tolist():
            mask = ch_sorted == ch
            k = int(mask.sum())
            first = self._seq[ch]
            seq_sorted[mask] = np.arange(first, first + k, dtype=np.uint32)
            self._seq[ch] = first + k
            self._counts[ch] += k
        seq = np.empty(n, dtype=np.uint32)
        seq[order] = seq_sorted
        hdr["seq"] = seq
        # The records in log-time order: a variable payload after its header slice; the
        # fixed-size ones cut from one (n, 31 + size) array per block (header and payload
        # side by side), so a high-rate message costs one bytes slice.
        k = len(payloads)
        h = hdr.view(np.uint8).reshape(n, _MSG_HEADER_SIZE)
        records: list[bytes] = [h[i].tobytes() + payloads[i] for i in range(k)]
        j = k
        for _, _, rows in blocks:
            m = len(rows)
            if m:
                width = _MSG_HEADER_SIZE + rows.shape[1]
                block = np.concatenate((h[j : j + m], rows), axis=1).tobytes()
                records += [block[i : i + width] for i in range(0, m * width, width)]
            j += m
        # the records in log-time order, gathered in C (no Python loop per message)
        buf = b"".join(itemgetter(*order.tolist())(records)) if n > 1 else records[0]
        self._n_messages += n
        t0, t1 = int(t_all.min()), int(t_all.max())
        self._t_min = t0 if self._t_min is None else min(self._t_min, t0)
        self._t_max = max(self._t_max, t1)
        self._append_records(buf, ch_sorted, t_all[order], start_sorted,
                             start_sorted + record_sizes[order])

    def _append_records(self, buf: bytes, channels: np.ndarray, times: np.ndarray,
                        starts: np.ndarray, ends: np.ndarray) -> None:
        """Add a batch's records (``buf``, record i at ``starts[i]:ends[i]``) to the open
        chunk, closing chunks as they reach ``chunk_size``: a chunk ends with the record
        that fills it, however the batches were cut."""
        view = memoryview(buf)
        n = len(starts)
        lo = 0
        while lo < n:
            base = int(starts[lo])
            room = self._chunk_size - self._chunk_len
            # up to and including the first record that brings the chunk to chunk_size
            hi = min(max(int(np.searchsorted(ends, base + room, side="left")) + 1, lo + 1), n)
            stop = int(ends[hi - 1])
            self._chunk_parts.append(view[base:stop])
            self._chunk_index.append((channels[lo:hi], times[lo:hi],
                                      (self._chunk_len + starts[lo:hi] - base).astype(np.uint64)))
            self._chunk_len += stop - base
            if self._chunk_len >= self._chunk_size:
                self._finish_chunk()
            lo = hi

    def _finish_chunk(self) -> None:
        """Close the open chunk: its checksum, compression and writing go to the writer
        thread (zlib, zstd and file writes release the GIL, so the run goes on meanwhile);
        chunks and metadata are written in the order they were finished."""
        if not self._chunk_parts:
            return
        parts, size = self._chunk_parts, self._chunk_len
        channels = np.concatenate([c for c, _, _ in self._chunk_index])
        times = np.concatenate([t for _, t, _ in self._chunk_index])
        offsets = np.concatenate([o for _, _, o in self._chunk_index])
        self._chunk_parts, self._chunk_len, self._chunk_index = [], 0, []
        self._in_writer(self._write_chunk, parts, size, channels, times, offsets)

    def _in_writer(self, fn: Callable[..., None], *args: object) -> None:
        """Run ``fn(*args)`` on the writer thread, after everything handed to it before."""
        if self._executor is None:
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mcap-writer")
        self._futures = [f for f in self._futures if not f.done() or f.exception()]
        self._futures.append(self._executor.submit(fn, *args))

    def _drain(self) -> None:
        """Wait for the writer thread; re-raise the first error it met."""
        futures, self._futures = self._futures, []
        try:
            for f in futures:
                f.result()
        finally:
            if self._executor is not None:
                self._executor.shutdown(wait=True)
                self._executor = None

    def _write_chunk(self, parts: list[memoryview], size: int, channels: np.ndarray,
                     times: np.ndarray, offsets: np.ndarray) -> None:
        crc = 0
        for part in parts:
            crc = zlib.crc32(part, crc)
        compressed = self._compress(parts, size)
        chunk = Chunk(
            compression=self._compression,
            data=compressed,
            message_start_time=int(times.min()),
            message_end_time=int(times.max()),
            uncompressed_crc=crc,
            uncompressed_size=size,
        )
        chunk_start = self._pos
        chunk_length = self._write_record(chunk)
        index_start = self._pos
        index_offsets: dict[int, int] = {}
        index_parts: list[bytes] = []
        at = index_start
        for ch in np.unique(channels).tolist():
            mask = channels == ch
            order = np.argsort(times[mask], kind="stable")
            pairs = np.column_stack((times[mask][order], offsets[mask][order])).astype("<u8")
            body = pairs.tobytes()
            rec = struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(body), ch, len(body))
            index_offsets[ch] = at
            index_parts.append(rec + body)
            at += len(rec) + len(body)
        self._write(b"".join(index_parts))
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=chunk.message_start_time,
                message_end_time=chunk.message_end_time,
                chunk_start_offset=chunk_start,
                chunk_length=chunk_length,
                message_index_offsets=index_offsets,
                message_index_length=at - index_start,
                compression=chunk.compression,
                compressed_size=len(compressed),
                uncompressed_size=chunk.uncompressed_size,
            )
        )

    def _compress(self, parts: list[memoryview], size: int) -> bytes:
        """The chunk's records, batch by batch into one frame: no copy of the whole chunk."""
        if self._compression == "zstd":
            zc = zstandard.ZstdCompressor(level=self.ZSTD_LEVEL).compressobj(size=size)
            return b"".join([*(zc.compress(p) for p in parts), zc.flush()])
        if self._compression == "lz4":
            compressor = lz4.frame.LZ4FrameCompressor()
            pieces = [compressor.begin(), *(compressor.compress(p) for p in parts)]
            return b"".join([*pieces, compressor.flush()])
        return b"".join(parts)

    # ------------------------------------------------------------------ end

    def finish(self) -> None:
        """Close the open chunk and write Data End, the summary and the footer."""
        self._finish_chunk()
        self._drain()
        builder = RecordBuilder()
        DataEnd(data_section_crc=self._crc).write(builder)
        self._write(builder.end())
        summary_start = self._pos
        summary = RecordBuilder()
        offsets: list[SummaryOffset] = []
        stats = Statistics(
            message_count=self._n_messages,
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=0,
            metadata_count=self._n_metadata,
            chunk_count=len(self._chunk_indexes),
            message_start_time=self._t_min or 0,
            message_end_time=self._t_max,
            channel_message_counts={c: k for c, k in self._counts.items() if k},
        )
        for opcode, records in (
            (Opcode.SCHEMA, self._schemas),
            (Opcode.CHANNEL, self._channels),
            (Opcode.STATISTICS, [stats]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.METADATA_INDEX, self._metadata_indexes),
        ):
            if not records:
                continue
            start = summary.count
            for record in records:
                record.write(summary)
            offsets.append(SummaryOffset(opcode, summary_start + start, summary.count - start))
        summary_offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        data = summary.end()
        crc = zlib.crc32(data)
        crc = zlib.crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc
        )
        self._stream.write(data)
        builder = RecordBuilder()
        Footer(
            summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc
        ).write(builder)
        self._stream.write(builder.end())
        self._stream.write(MAGIC)


__all__ = ["COMPRESSIONS", "MAGIC", "McapBatchWriter", "checked_compression"]
