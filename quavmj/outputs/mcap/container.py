"""The MCAP file around the messages: schemas, channels, chunks, their indexes and the summary.

Every record but the messages and the message indexes is ``mcap``'s own (``mcap.records``, written
with its ``RecordBuilder``), laid out as ``mcap.writer.Writer`` lays them out. The messages of a
chunk come as blocks of same-layout records (quavmj.outputs.mcap.cdr) and are merged here into
log-time order with numpy, and each channel's Message Index is built from the same offsets.
"""

from __future__ import annotations

import zlib
from collections import OrderedDict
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
        sid = len(self.schemas) + 1
        self.schemas[sid] = Schema(id=sid, name=name, encoding=SchemaEncoding.ROS2, data=text.encode())
        self._record(self.schemas[sid])
        return sid

    def add_channel(self, topic: str, schema_id: int) -> int:
        cid = len(self.channels) + 1
        self.channels[cid] = Channel(id=cid, topic=topic, message_encoding=MessageEncoding.CDR, schema_id=schema_id,
                                     metadata={})
        self.counts[cid] = 0
        self._record(self.channels[cid])
        return cid

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        start, length = self._record(Metadata(name=name, metadata=data))
        self.metadata_indexes.append(MetadataIndex(offset=start, length=length, name=name))

    def write_chunk(self, blocks: list[tuple[int, np.ndarray, np.ndarray]]) -> None:
        """One chunk of ``blocks``: (channel id, log times (M,) uint64, records (M, L) uint8).

        The records are put in log-time order (ties: in the order of ``blocks``), compressed with
        zstd, and followed by one Message Index per channel.
        """
        blocks = [b for b in blocks if len(b[1])]
        if not blocks:
            return
        times = np.concatenate([b[1] for b in blocks]).astype(np.uint64, copy=False)
        lengths = np.concatenate([np.full(len(b[1]), b[2].shape[1], np.int64) for b in blocks])
        order = np.argsort(times, kind="stable")
        start = np.empty(len(order), np.int64)
        start[order] = np.concatenate([[0], np.cumsum(lengths[order])[:-1]])
        raw = np.empty(int(lengths.sum()), np.uint8)
        at = 0
        index = []
        for cid, t, rec in blocks:
            m = len(t)
            mine = start[at:at + m]
            _window(raw, rec.shape[1])[mine] = rec
            index.append((cid, t, mine))
            at += m
        data = raw.data
        compressed = self.zstd.compress(data)
        t0, t1 = int(times.min()), int(times.max())
        chunk = Chunk(compression="zstd", data=compressed, message_start_time=t0, message_end_time=t1,
                      uncompressed_crc=zlib.crc32(data), uncompressed_size=raw.size)
        chunk_start, chunk_length = self._record(chunk)
        offsets: dict[int, int] = {}
        index_start = self.pos
        for cid, t, mine in self._merged(index):
            offsets[cid] = self.pos
            body = np.empty((len(t), 2), "<u8")
            o = np.argsort(t, kind="stable")
            body[:, 0], body[:, 1] = t[o], mine[o]
            head = np.zeros(1, np.dtype([("op", "u1"), ("len", "<u8"), ("chan", "<u2"), ("n", "<u4")]))
            head["op"], head["len"], head["chan"], head["n"] = Opcode.MESSAGE_INDEX, 6 + body.nbytes, cid, body.nbytes
            self._write(head.tobytes() + body.tobytes())
            self.counts[cid] += len(t)
        self.chunk_indexes.append(ChunkIndex(
            message_start_time=t0, message_end_time=t1, chunk_start_offset=chunk_start, chunk_length=chunk_length,
            message_index_offsets=offsets, message_index_length=self.pos - index_start, compression="zstd",
            compressed_size=len(compressed), uncompressed_size=raw.size))
        self.first_time = t0 if self.first_time is None else min(self.first_time, t0)
        self.last_time = max(self.last_time, t1)

    @staticmethod
    def _merged(index: list[tuple[int, np.ndarray, np.ndarray]]):
        """One entry per channel (a channel may come in several blocks of a chunk)."""
        by: OrderedDict[int, list] = OrderedDict()
        for cid, t, mine in index:
            by.setdefault(cid, []).append((t, mine))
        for cid, parts in by.items():
            yield cid, np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])

    def finish(self) -> None:
        """DataEnd, the summary section (schemas, channels, statistics, indexes), the footer."""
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
