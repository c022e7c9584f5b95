"""The live view: a Foxglove WebSocket server (the Foxglove SDK) that carries every message the run records, on
the same channels, with the same JSON schemas and log times as the MCAP file (the Recorder hands each message to
both; `murk run --foxglove [HOST:]PORT`, default bind 127.0.0.1). Open Foxglove, "Open connection", "Foxglove
WebSocket", ws://HOST:PORT, and import foxglove/murk_layout.json.

A "latest value" channel (LATEST_VALUE: the plan, its scene and GeoJSON, the EKF origin, home, the parameters) is
written once or seldom, and its newest message stands until the next: the live view keeps that message and sends it
again when a client subscribes (the SDK's ServerListener.on_subscribe), so a client that joins at any time gets it.
The SDK sends a message to every subscriber of its channel (it has no per-client send), so a client subscribed
already gets the same message once more: harmless for a latest value.
"""

from __future__ import annotations

import fnmatch
import json
import threading

DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8765

# The latest-value channels, by topic pattern (fnmatch): None keeps the newest message of the channel; a field name
# keeps the newest message per value of that field (PARAM_VALUE: one per parameter). Everything else is a stream.
LATEST_VALUE: dict[str, str | None] = {
    "/mission/plan": None,
    "/mission/plan_scene": None,
    "/mission/plan_geojson": None,
    "/mavlink/*/*/GPS_GLOBAL_ORIGIN": None,
    "/mavlink/*/*/HOME_POSITION": None,
    "/mavlink/*/*/PARAM_VALUE": "param_id",
}
_STREAM = object()  # a channel that keeps nothing


def latest_value_key(topic: str):
    """How a topic's messages are kept for late subscribers: _STREAM (not kept), None (the newest), or the field
    whose every value keeps its newest message."""
    for pattern, key in LATEST_VALUE.items():
        if fnmatch.fnmatchcase(topic, pattern):
            return key
    return _STREAM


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
            from foxglove.websocket import ServerListener

            import foxglove
        except ImportError:
            raise LiveError("the live view needs the Foxglove SDK: pip install 'murk-marine[live]'") from None
        self._fg = foxglove
        self._ctx = foxglove.Context()
        self._lock = threading.Lock()
        self._channels: dict[tuple[str, str], tuple[object, object]] = {}  # -> (channel, latest_value_key)
        self._latest: dict[int, dict[object, tuple[bytes, int]]] = {}  # channel id -> key -> (payload, log time)
        self._by_id: dict[int, object] = {}
        self.resent = 0  # latest values sent again to a new subscriber
        live = self

        class _Listener(ServerListener):  # the Protocol's defaults for all but the subscription
            def on_subscribe(self, client, channel) -> None:
                live._resend(channel.id)

        try:
            self.server = foxglove.start_server(name=name, host=host, port=port, context=self._ctx,
                                                server_listener=_Listener())
        except RuntimeError as exc:  # the SDK's FoxgloveError (a port in use, a bad host): one line
            raise LiveError(f"cannot serve Foxglove on {host}:{port}: {exc}") from None
        self.host, self.port = host, self.server.port
        self.published = 0

    def publish(self, topic: str, schema_name: str, schema: dict, payload: bytes, log_time_ns: int) -> None:
        """One message, as the Recorder wrote it to the MCAP."""
        key = (topic, schema_name)
        entry = self._channels.get(key)
        if entry is None:
            with self._lock:
                entry = self._channels.get(key)
                if entry is None:
                    channel = self._fg.Channel(topic, schema=self._fg.Schema(
                        name=schema_name, encoding="jsonschema", data=json.dumps(schema).encode()),
                        message_encoding="json", context=self._ctx)
                    entry = self._channels[key] = (channel, latest_value_key(topic))
                    self._by_id[channel.id()] = channel
        channel, keep = entry
        if keep is not _STREAM:
            self._keep(channel.id(), keep, payload, log_time_ns)
        channel.log(payload, log_time=log_time_ns)
        self.published += 1

    def _keep(self, channel_id: int, field: str | None, payload: bytes, log_time_ns: int) -> None:
        which = None
        if field is not None:
            try:
                which = json.loads(payload).get(field)
            except (ValueError, AttributeError):
                which = None
        with self._lock:
            self._latest.setdefault(channel_id, {})[which] = (payload, log_time_ns)

    def _resend(self, channel_id: int) -> None:
        """A client subscribed to a channel: its latest values again (the SDK's callback thread)."""
        channel, sent = self._by_id.get(channel_id), {}
        while channel is not None:  # until nothing newer was kept meanwhile: the client's last is the newest
            with self._lock:
                kept = [(k, v) for k, v in self._latest.get(channel_id, {}).items() if sent.get(k) is not v]
            if not kept:
                return
            for which, value in kept:
                channel.log(value[0], log_time=value[1])
                sent[which] = value
                self.resent += 1

    def close(self) -> None:
        self.server.stop()
