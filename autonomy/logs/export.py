"""`murk logs export` and `murk logs recover`: topics to CSV / Parquet / JSON lines, and a truncated MCAP rewritten
into a whole, indexed one (everything up to the last whole record is kept)."""

from __future__ import annotations

import os
import re

import numpy as np
import orjson
from mcap.writer import CompressionType, Writer

from .read import RunLog

FORMATS = ("csv", "parquet", "jsonl")


def _safe(topic: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", topic.strip("/")) or "root"


def export(log: RunLog, topics: list[str], fmt: str, out_dir: str) -> list[str]:
    if fmt not in FORMATS:
        raise ValueError(f"format {fmt!r} (allowed: {', '.join(FORMATS)})")
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for topic in topics:
        path = os.path.join(out_dir, f"{_safe(topic)}.{fmt}")
        if fmt == "jsonl":
            with open(path, "wb") as fh:
                for t, d in log.messages(topic):
                    fh.write(orjson.dumps({"vehicle_time": t, **d}) + b"\n")
        else:
            df = log.frame(topic)
            if fmt == "csv":  # arrays as JSON text, so a CSV cell reads back
                df = df.map(lambda v: orjson.dumps(v, option=orjson.OPT_SERIALIZE_NUMPY).decode()
                            if isinstance(v, list | dict | np.ndarray) else v)
                df.to_csv(path, index=False)
            else:
                df.to_parquet(path, index=False)
        paths.append(path)
    return paths


def recover(log: RunLog, out_path: str) -> int:
    """Write the records of `log` (read tolerantly) into a complete MCAP. Returns the message count."""
    with open(out_path, "wb") as fh:
        w = Writer(fh, compression=CompressionType.ZSTD)
        w.start(profile="murk", library="murk logs recover")
        schema_ids: dict[str, int] = {}
        channel_ids: dict[tuple[str, str], int] = {}
        seq: dict[int, int] = {}
        for r in log.records:
            sid = schema_ids.get(r.schema)
            if sid is None:
                sid = schema_ids[r.schema] = w.register_schema(r.schema, "jsonschema", r.schema_data or b"{}")
            key = (r.topic, r.schema)
            cid = channel_ids.get(key)
            if cid is None:
                cid = channel_ids[key] = w.register_channel(r.topic, "json", sid, r.channel_metadata)
            n = seq.get(cid, 0)
            seq[cid] = n + 1
            w.add_message(cid, r.log_time, r.data, r.publish_time, n)
        for name, meta in log.metadata.items():
            w.add_metadata(name, meta)
        for name, data in log.attachments.items():
            w.add_attachment(0, 0, name, "application/octet-stream", data)
        w.finish()
    return len(log.records)
