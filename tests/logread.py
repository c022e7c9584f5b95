"""Independent reading of murk's MCAP logs for the tests: the plain `mcap` reader, never autonomy's own code."""

from __future__ import annotations

import json
from collections import defaultdict

from mcap.reader import make_reader


def read_all(path: str) -> dict[str, list[tuple[float, dict]]]:
    """topic -> [(log_time seconds, decoded JSON)] in log-time order."""
    out: dict[str, list[tuple[float, dict]]] = defaultdict(list)
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for _schema, channel, message in reader.iter_messages(log_time_order=True):
            out[channel.topic].append((message.log_time / 1e9, json.loads(message.data)))
    return dict(out)


def channel_metadata(path: str) -> dict[str, dict]:
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    return {c.topic: dict(c.metadata) for c in summary.channels.values()}


def events(topics) -> list[str]:
    return [d["event"] for _, d in topics.get("/mission/events", [])]
