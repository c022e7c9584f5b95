"""The live view: a Foxglove WebSocket server (the Foxglove SDK) that carries every message the run records, on
the same channels, with the same JSON schemas and log times as the MCAP file (the Recorder hands each message to
both; `murk run --foxglove [HOST:]PORT`, default bind 127.0.0.1). Open Foxglove, "Open connection", "Foxglove
WebSocket", ws://HOST:PORT, and import foxglove/murk_layout.json.
"""

from __future__ import annotations

import json
import threading

DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8765


class LiveError(RuntimeError):
    """The live view cannot start: one line for a person."""


def parse_endpoint(text: str) -> tuple[str, int]:
    """'[HOST:]PORT' -> (host, port); the host defaults to loopback."""
    host, _, port = text.rpartition(":")
    try:
        number = int(port)
    except ValueError:
        raise LiveError(f"--foxglove expects [HOST:]PORT, got {text!r}") from None
    if not 0 <= number <= 65535:
        raise LiveError(f"--foxglove: port {number} is not 0..65535")
    return host or DEFAULT_HOST, number


class LiveView:
    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, name: str = "murk"):
        try:
            import foxglove
        except ImportError:
            raise LiveError("the live view needs the Foxglove SDK: pip install 'murk-marine[live]'") from None
        self._fg = foxglove
        self._ctx = foxglove.Context()
        self._lock = threading.Lock()
        self._channels: dict[tuple[str, str], object] = {}
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port, context=self._ctx)
        except RuntimeError as exc:  # the SDK's FoxgloveError (a port in use, a bad host): one line
            raise LiveError(f"cannot serve Foxglove on {host}:{port}: {exc}") from None
        self.host, self.port = host, self.server.port
        self.published = 0

    def publish(self, topic: str, schema_name: str, schema: dict, payload: bytes, log_time_ns: int) -> None:
        """One message, as the Recorder wrote it to the MCAP."""
        key = (topic, schema_name)
        with self._lock:
            channel = self._channels.get(key)
            if channel is None:
                channel = self._fg.Channel(topic, schema=self._fg.Schema(
                    name=schema_name, encoding="jsonschema", data=json.dumps(schema).encode()),
                    message_encoding="json", context=self._ctx)
                self._channels[key] = channel
        channel.log(payload, log_time=log_time_ns)
        self.published += 1

    def close(self) -> None:
        self.server.stop()
