"""`murk logs export` and `murk logs recover`: topics to CSV / Parquet / JSON lines, and a killed or damaged MCAP
rewritten into a whole, indexed one (what `read.salvage_log` kept: every chunk whose CRC checks).

CSV: nested objects are flattened into dotted columns (`pose.position.x`), as `RunLog.frame` and Parquet have them;
an array (of numbers, of arrays, of objects) is one cell of JSON text, so that `json.loads` reads it back."""

from __future__ import annotations

import os
import re

import numpy as np
import orjson
import pandas as pd
from mcap.writer import CompressionType, Writer

from .read import RECOVERED_METADATA, Losses, RunLog, flatten, is_json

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
            if fmt == "csv":
                _csv_cells(log, topic, df).to_csv(path, index=False)
            else:
                df.to_parquet(path, index=False)
        paths.append(path)
    return paths


def _csv_cells(log: RunLog, topic: str, df: pd.DataFrame) -> pd.DataFrame:
    """The frame with every array cell as JSON text (nested objects are dotted columns already). The text is
    the logged array itself: pyarrow's reading of an array of objects gives each object every key any of them
    has (null where it had none), which a CSV must not claim the message said."""
    arrays = [c for c in df.columns if pd.api.types.is_object_dtype(df[c])
              and df[c].map(lambda v: isinstance(v, list | np.ndarray)).any()]
    if not arrays:
        return df
    rows = [flatten(d) for _, d in log.messages(topic)]  # the same order as the frame's rows (by log time, stable)
    out = df.copy()
    for col in arrays:
        out[col] = [_cell(r.get(col)) for r in rows]
    return out


def _cell(v):
    return orjson.dumps(v).decode() if isinstance(v, list | dict) else v


def recover(log: RunLog, out_path: str) -> int:
    """Write the messages of `log` (read tolerantly: `read.salvage_log`) into a complete MCAP, with a metadata
    record RECOVERED_METADATA that says what was lost (so the new file does not pass for a whole run). A message
    that is not JSON (damage in a chunk without a CRC) is dropped, not copied. Returns the messages written."""
    good = [r for r in log.records if is_json(r.data)]
    with open(out_path, "wb") as fh:
        w = Writer(fh, compression=CompressionType.ZSTD)
        w.start(profile="murk", library="murk logs recover")
        schema_ids: dict[str, int] = {}
        channel_ids: dict[tuple[str, str], int] = {}
        seq: dict[int, int] = {}
        for r in good:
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
            if name != RECOVERED_METADATA:
                w.add_metadata(name, meta)
        w.add_metadata(RECOVERED_METADATA, recovered_note(log, recovered_losses(log, len(good))))
        for name, data in log.attachments.items():
            w.add_attachment(0, 0, name, "application/octet-stream", data)
        w.finish()
    return len(good)


def recovered_losses(log: RunLog, written: int) -> Losses:
    """What reading lost, plus the messages recover dropped for not being JSON."""
    read = log.losses()
    return Losses(written, read.dropped + read.kept - written, read.exact)


def recovered_note(log: RunLog, losses: Losses) -> dict[str, str]:
    """What a recovered log says of its source: the file, what was kept and dropped, each damaged stretch."""
    return {"source": os.path.basename(log.path), "kept": str(losses.kept), "dropped": str(losses.dropped),
            "dropped_exact": str(losses.exact).lower(), "losses": losses.describe(),
            "truncated": str(log.truncated).lower(), "damage": "; ".join(d.describe() for d in log.damage)}
