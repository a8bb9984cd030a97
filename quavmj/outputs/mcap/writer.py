"""Write a run as MCAP: the topics of quavmj.outputs.mcap.topics, window by window, chunk by chunk."""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import BinaryIO

import numpy as np

from quavmj.outputs.mcap import schemas
from quavmj.outputs.mcap.container import McapFile
from quavmj.outputs.mcap.topics import (
    RunInfo,
    Topic,
    TopicProfile,
    Window,
    build_topics,
)

__all__ = ["CHUNK_BYTES", "FRAME_TREE", "write_mcap"]

#: Uncompressed bytes a chunk aims at (rosbag2's MCAP plugin writes 4 MiB chunks by default).
CHUNK_BYTES = 4 << 20
#: Written into the file's ``quavmj`` metadata record, and documented in docs/recordings/mcap.md.
FRAME_TREE = "world (ENU, z up) -> <agent> (body, FLU) via /tf"


def _fill(topic: Topic, raw: np.ndarray, template: np.ndarray, dtype: np.dtype, ns: np.ndarray,
          stamps: tuple[np.ndarray, np.ndarray], fields: dict[str, np.ndarray], n: int) -> None:
    """Write ``topic``'s records into ``raw`` (M, L) uint8 (rows of a larger array may be a view)."""
    m = raw.shape[0]
    raw[:] = template
    rec = raw.view(dtype)[:, 0]
    rec["log_time"] = ns
    rec["publish_time"] = ns
    rec["sequence"] = np.arange(topic.count, topic.count + m, dtype=np.int64) & 0xFFFFFFFF
    topic.count += m
    names = dtype.names
    if "sec" in names or "t0_sec" in names:
        for prefix in [""] if "sec" in names else [f"t{j}_" for j in range(n)]:
            rec[f"{prefix}sec"] = stamps[0]
            rec[f"{prefix}nanosec"] = stamps[1]
    for name, value in fields.items():
        rec[name] = value


def _stamps(ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return (ns // 1_000_000_000).astype(np.int64), (ns % 1_000_000_000).astype(np.int64)


def write_mcap(fh: BinaryIO, source, info: RunInfo, prof: TopicProfile, *, metadata: dict[str, str] | None = None,
               progress: Callable[[int, int], None] | None = None, library: str = "quavmj") -> dict[str, int]:
    """Write the run read from ``source`` (quavmj.outputs.mcap.source) as MCAP into ``fh``.

    Returns the number of messages written per topic. ``progress(rows_done, rows)`` after each chunk.
    """
    topics = build_topics(info, prof)
    f = McapFile(fh, library)
    meta = {"profile": prof.name, "frames": FRAME_TREE, "n_agents": str(info.n), "timestep_s": repr(info.h),
            "log_every": str(info.log_every), "control_every": str(info.control_every), "steps": str(info.steps),
            "agents": json.dumps([prof.agent(i) for i in range(info.n)]), **(metadata or {})}
    f.add_metadata("quavmj", meta)
    schema_ids: dict[str, int] = {}
    plans = []
    for t in topics:
        if t.msgtype not in schema_ids:
            schema_ids[t.msgtype] = f.add_schema(schemas.schema_name(t.msgtype), schemas.schema_text(t.msgtype))
        cid = f.add_channel(t.name, schema_ids[t.msgtype])
        plans.append((t, cid, t.layout.template(cid), t.layout.dtype()))
    row_plans = [p for p in plans if p[0].rate == "row"]
    event_plans = [p for p in plans if p[0].rate != "row"]
    offsets = np.concatenate([[0], np.cumsum([p[2].size for p in row_plans])]).astype(int)
    width = int(offsets[-1])
    per_row = width + sum(t.layout.size * (info.log_every / info.control_every if t.rate == "control" else
                                           info.log_every) for t, *_ in event_plans)
    rows_per_chunk = max(1, int(CHUNK_BYTES // max(per_row, 1)))
    row_channels = [(cid, int(off)) for (_, cid, _, _), off in zip(row_plans, offsets)]
    total = info.rows
    try:
        for r0 in range(0, total, rows_per_chunk):
            win = Window(info, source, r0, min(total, r0 + rows_per_chunk))
            row_ns = info.ns(win.row_steps())
            stamps = _stamps(row_ns)
            rows = np.empty((len(row_ns), width), np.uint8)
            for (t, _, template, dtype), off in zip(row_plans, offsets):
                _, fields = t.messages(win)
                _fill(t, rows[:, off:off + template.size], template, dtype, row_ns, stamps, fields, info.n)
            events = []
            for t, cid, template, dtype in event_plans:
                k, fields = t.messages(win)
                ns = info.ns(k)
                raw = np.empty((len(k), template.size), np.uint8)
                _fill(t, raw, template, dtype, ns, _stamps(ns), fields, info.n)
                events.append((cid, ns, raw))
            f.write_chunk(row_ns, rows, row_channels, events)
            if progress is not None:
                progress(win.r1, total)
        f.finish()
    finally:
        f.close()
    return {t.name: t.count for t in topics}
