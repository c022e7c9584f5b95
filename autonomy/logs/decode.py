"""A decoder factory for the plain `mcap` reader: murk writes every message as JSON (message encoding "json",
jsonschema schemas), and the `mcap` library ships no JSON decoder, so `iter_decoded_messages` on a murk log
raises DecoderNotFoundError without this.

    from mcap.reader import make_reader
    from autonomy.logs.decode import JsonDecoderFactory

    with open("logs/run.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[JsonDecoderFactory()])
        for schema, channel, message, data in reader.iter_decoded_messages(topics=["/nav/estimate"]):
            print(message.log_time, data["pose"]["position"])

Decoding is orjson's (the standard json module is the bottleneck on small messages); it needs nothing else of
murk, so a notebook can use it on logs from anywhere.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import orjson
from mcap.decoder import DecoderFactory
from mcap.records import Schema

JSON_ENCODING = "json"


class JsonDecoderFactory(DecoderFactory):
    """Decodes channels whose message encoding is "json" to Python dicts; any other encoding is left to the
    reader's other factories (None)."""

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Callable[[bytes], Any] | None:
        return orjson.loads if message_encoding == JSON_ENCODING else None
