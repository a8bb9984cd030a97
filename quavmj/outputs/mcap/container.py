"""The MCAP file around the messages: schemas, channels, chunks, their indexes and the summary.

Every record but the messages and the message indexes is ``mcap``'s own (``mcap.records``, written
with its ``RecordBuilder``), laid out as ``mcap.writer.Writer`` lays them out. The messages of a
chunk come as blocks of same-layout records (quavmj.outputs.mcap.cdr) and are merged here into
log-time order with numpy, and each channel's Message Index is built from the same offsets.
"""

from __future__ import annotations

import zlib
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from typing import BinaryIO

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
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding

__all__ = ["MAGIC", "McapFile"]

MAGIC = b"\x89MCAP0\r\n"


def _window(out: np.ndarray, width: int) -> np.ndarray:
    """Every ``width``-byte window of ``out`` as a writable (len - width + 1, width) view."""
    return np.lib.stride_tricks.as_strided(out, shape=(out.size - width + 1, width), strides=(1, 1),
                                           writeable=True)


class McapFile:
    """An MCAP file being written to ``fh`` (any binary stream: offsets are counted here)."""

    def __init__(self, fh: BinaryIO, library: str, compression_level: int = 1):
        self.fh = fh
        self.pos = 0
        self.schemas: OrderedDict[int, Schema] = OrderedDict()
        self.channels: OrderedDict[int, Channel] = OrderedDict()
        self.chunk_indexes: list[ChunkIndex] = []
        self.metadata_indexes: list[MetadataIndex] = []
        self.counts: dict[int, int] = {}
        self.first_time: int | None = None
        self.last_time = 0
        self.zstd = zstandard.ZstdCompressor(level=compression_level)
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mcap-zstd")  # zstd releases the GIL
        self.pending = None
        self._write(MAGIC)
        rb = RecordBuilder()
        Header(Profile.ROS2, library).write(rb)
        self._write(rb.end())

    def _write(self, data: bytes | memoryview) -> None:
        self.fh.write(data)
        self.pos += len(data)

    def _record(self, record) -> tuple[int, int]:
        rb = RecordBuilder()
        record.write(rb)
        data = rb.end()
        start = self.pos
        self._write(data)
        return start, len(data)

    def add_schema(self, name: str, text: str) -> int:
        """Write a ROS 2 message-definition schema; its id (1, 2, …) for :meth:`add_channel`."""
        sid = len(self.schemas) + 1
        self.schemas[sid] = Schema(id=sid, name=name, encoding=SchemaEncoding.ROS2, data=text.encode())
        self._record(self.schemas[sid])
        return sid

    def add_channel(self, topic: str, schema_id: int) -> int:
        """Write a CDR channel of ``topic``; its id, the ``channel`` of that topic's records."""
        cid = len(self.channels) + 1
        self.channels[cid] = Channel(id=cid, topic=topic, message_encoding=MessageEncoding.CDR, schema_id=schema_id,
                                     metadata={})
        self.counts[cid] = 0
        self._record(self.channels[cid])
        return cid

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write a metadata record (the export's description of the run: profile, frames, sizes), indexed
        in the summary section."""
        start, length = self._record(Metadata(name=name, metadata=data))
        self.metadata_indexes.append(MetadataIndex(offset=start, length=length, name=name))

    def write_chunk(self, row_ns: np.ndarray, rows: np.ndarray, row_channels: list[tuple[int, int]],
                    events: list[tuple[int, np.ndarray, np.ndarray]]) -> None:
        """One chunk: logged rows and the messages between them, in log-time order.

        ``rows`` (R, S) uint8 holds, for each logged row at ``row_ns`` (R,), the records of every
        row-rate channel side by side (``row_channels``: (channel id, byte offset in the row));
        ``events`` are (channel id, log times (M,), records (M, L) uint8) at any instants. A
        message at a row's instant comes after that row's records (the row first: stable). The
        chunk is compressed with zstd in a worker thread while the caller builds the next one;
        each channel's Message Index follows it.
        """
        events = [e for e in events if len(e[1])]
        r, width = rows.shape
        if events:
            ev_ns = np.concatenate([e[1] for e in events]).astype(np.uint64, copy=False)
            ev_cid = np.concatenate([np.full(len(e[1]), e[0], np.int64) for e in events])
            ev_len = np.concatenate([np.full(len(e[1]), e[2].shape[1], np.int64) for e in events])
            order = np.argsort(ev_ns, kind="stable")
            ev_ns, ev_cid, ev_len = ev_ns[order], ev_cid[order], ev_len[order]
            cum = np.concatenate([[0], np.cumsum(ev_len)])
            if (ev_len == ev_len[0]).all():  # one record size (the usual case): a row gather
                ev_raw = np.concatenate([e[2] for e in events])[order].reshape(-1)
            else:
                ev_raw = np.empty(int(cum[-1]), np.uint8)
                where = np.empty(len(order), np.int64)
                where[order] = cum[:-1]
                at = 0
                for _, t, rec in events:
                    _window(ev_raw, rec.shape[1])[where[at:at + len(t)]] = rec
                    at += len(t)
            bucket = np.searchsorted(row_ns.astype(np.uint64), ev_ns, side="right") - 1  # the row before
            bnd = np.searchsorted(bucket, np.arange(-1, r + 1), side="left")  # events of bucket b: bnd[b+1]:bnd[b+2]
        else:
            ev_ns = np.zeros(0, np.uint64)
            ev_cid = np.zeros(0, np.int64)
            cum = np.zeros(1, np.int64)
            ev_raw = np.zeros(0, np.uint8)
            bucket = np.zeros(0, np.int64)
            bnd = np.zeros(r + 2, np.int64)
        row_start = np.arange(r, dtype=np.int64) * width + cum[bnd[1:r + 1]]
        ev_pos = (bucket + 1) * width + cum[:-1]
        rows_mv, ev_mv = memoryview(rows.reshape(-1)), memoryview(ev_raw)
        pieces = [ev_mv[cum[bnd[0]]:cum[bnd[1]]]]
        for j in range(r):
            pieces.append(rows_mv[j * width:(j + 1) * width])
            pieces.append(ev_mv[cum[bnd[j + 1]]:cum[bnd[j + 2]]])
        data = b"".join(pieces)
        if not data:
            return
        index = [(cid, row_ns, row_start + off) for cid, off in row_channels]
        if len(ev_cid):
            by = np.argsort(ev_cid, kind="stable")
            cids, first = np.unique(ev_cid[by], return_index=True)
            for c, part in zip(cids, np.split(by, first[1:])):
                index.append((int(c), ev_ns[part], ev_pos[part]))
        t0 = int(min(row_ns.min() if r else ev_ns.min(), ev_ns.min() if len(ev_ns) else row_ns.min()))
        t1 = int(max(row_ns.max() if r else ev_ns.max(), ev_ns.max() if len(ev_ns) else row_ns.max()))
        self._flush_pending()
        self.pending = (self.pool.submit(self._compress, data), index, t0, t1, len(data))

    def _compress(self, data: bytes) -> tuple[bytes, int]:
        return self.zstd.compress(data), zlib.crc32(data)

    def _flush_pending(self) -> None:
        """Write the chunk compressed in the background, and its Message Indexes."""
        if self.pending is None:
            return
        job, index, t0, t1, size = self.pending
        self.pending = None
        compressed, crc = job.result()
        chunk = Chunk(compression="zstd", data=compressed, message_start_time=t0, message_end_time=t1,
                      uncompressed_crc=crc, uncompressed_size=size)
        chunk_start, chunk_length = self._record(chunk)
        offsets: dict[int, int] = {}
        index_start = self.pos
        head_type = np.dtype([("op", "u1"), ("len", "<u8"), ("chan", "<u2"), ("n", "<u4")])
        for cid, t, pos in index:
            offsets[cid] = self.pos
            body = np.empty((len(t), 2), "<u8")
            body[:, 0], body[:, 1] = t, pos
            head = np.zeros(1, head_type)
            head["op"], head["len"], head["chan"], head["n"] = Opcode.MESSAGE_INDEX, 6 + body.nbytes, cid, body.nbytes
            self._write(head.tobytes() + body.tobytes())
            self.counts[cid] += len(t)
        self.chunk_indexes.append(ChunkIndex(
            message_start_time=t0, message_end_time=t1, chunk_start_offset=chunk_start, chunk_length=chunk_length,
            message_index_offsets=offsets, message_index_length=self.pos - index_start, compression="zstd",
            compressed_size=len(compressed), uncompressed_size=size))
        self.first_time = t0 if self.first_time is None else min(self.first_time, t0)
        self.last_time = max(self.last_time, t1)

    def close(self) -> None:
        """Stop the compression worker (after :meth:`finish`, or on a failure)."""
        self.pool.shutdown(wait=True, cancel_futures=True)

    def finish(self) -> None:
        """DataEnd, the summary section (schemas, channels, statistics, indexes), the footer."""
        self._flush_pending()
        self._record(DataEnd(data_section_crc=0))
        summary_start = self.pos
        rb = RecordBuilder()
        groups: list[SummaryOffset] = []

        def group(opcode: int, records) -> None:
            first = rb.count
            for r in records:
                r.write(rb)
            groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + first,
                                        group_length=rb.count - first))

        group(Opcode.SCHEMA, self.schemas.values())
        group(Opcode.CHANNEL, self.channels.values())
        group(Opcode.STATISTICS, [Statistics(
            message_count=sum(self.counts.values()), schema_count=len(self.schemas),
            channel_count=len(self.channels), attachment_count=0, metadata_count=len(self.metadata_indexes),
            chunk_count=len(self.chunk_indexes), message_start_time=self.first_time or 0,
            message_end_time=self.last_time, channel_message_counts=dict(self.counts))])
        group(Opcode.CHUNK_INDEX, self.chunk_indexes)
        group(Opcode.METADATA_INDEX, self.metadata_indexes)
        offset_start = summary_start + rb.count
        for g in groups:
            g.write(rb)
        summary = rb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(np.array([Opcode.FOOTER], "u1").tobytes()
                         + np.array([20, summary_start, offset_start], "<u8").tobytes(), crc)
        self._write(summary)
        self._record(Footer(summary_start=summary_start, summary_offset_start=offset_start, summary_crc=crc))
        self._write(MAGIC)
