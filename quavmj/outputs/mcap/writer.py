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


def _records(topic: Topic, cid: int, template: np.ndarray, dtype: np.dtype, info: RunInfo, win: Window):
    """The channel's records in ``win``: (log times (M,), records (M, L) uint8)."""
    k, fields = topic.messages(win)
    m = len(k)
    raw = np.empty((m, template.size), np.uint8)
    raw[:] = template
    rec = raw.view(dtype).reshape(m)
    ns = info.ns(k)
    rec["log_time"] = ns
    rec["publish_time"] = ns
    rec["sequence"] = np.arange(topic.count, topic.count + m) % (1 << 32)
    topic.count += m
    names = dtype.names
    if "sec" in names or "t0_sec" in names:
        sec, nsec = (ns // 1_000_000_000).astype(np.int64), (ns % 1_000_000_000).astype(np.int64)
        for prefix in [""] if "sec" in names else [f"t{j}_" for j in range(info.n)]:
            rec[f"{prefix}sec"] = sec
            rec[f"{prefix}nanosec"] = nsec
    for name, value in fields.items():
        rec[name] = value
    return ns, raw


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
    per_row = sum(t.layout.size * {"row": 1, "control": info.log_every / info.control_every,
                                   "event": info.log_every}[t.rate] for t in topics)
    rows_per_chunk = max(1, int(CHUNK_BYTES // max(per_row, 1)))
    total = info.rows
    for r0 in range(0, total, rows_per_chunk):
        win = Window(info, source, r0, min(total, r0 + rows_per_chunk))
        blocks = []
        for t, cid, template, dtype in plans:
            ns, raw = _records(t, cid, template, dtype, info, win)
            blocks.append((cid, ns, raw))
        f.write_chunk(blocks)
        if progress is not None:
            progress(win.r1, total)
    f.finish()
    return {t.name: t.count for t in topics}
