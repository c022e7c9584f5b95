"""Foxglove's own schema definitions, from the Foxglove SDK (its protobuf descriptors), as a strict check of
murk's JSON messages: every field must exist in Foxglove's schema with a compatible type. JSON timestamps
{sec, nsec} are turned into the protobuf JSON form (RFC 3339) first, as Foxglove's JSON schemas and its protobuf
schemas describe the same message."""

from __future__ import annotations

import datetime as dt

import foxglove.messages as fm
from google.protobuf import descriptor_pb2, descriptor_pool, json_format, message_factory

_CLASSES = {}


def _message_class(schema_name: str):
    if schema_name not in _CLASSES:
        name = schema_name.split(".", 1)[1]
        cls = getattr(fm, {"GeoJSON": "GeoJson"}.get(name, name))
        schema = cls.get_schema()
        files = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
        pool = descriptor_pool.DescriptorPool()
        for f in files.file:
            pool.Add(f)
        _CLASSES[schema_name] = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
    return _CLASSES[schema_name]


def _to_proto_json(x, key: str = ""):
    if isinstance(x, dict):
        if set(x) == {"sec", "nsec"}:
            if key == "lifetime":
                return f"{x['sec'] + x['nsec'] / 1e9:.9f}s"
            t = dt.datetime.fromtimestamp(x["sec"], dt.UTC).replace(microsecond=0)
            return t.strftime("%Y-%m-%dT%H:%M:%S") + f".{x['nsec']:09d}Z"
        return {k: _to_proto_json(v, k) for k, v in x.items()}
    if isinstance(x, list):
        return [_to_proto_json(v, key) for v in x]
    return x


def check(schema_name: str, data: dict) -> None:
    """Raises json_format.ParseError when data does not fit Foxglove's schema of that name."""
    json_format.ParseDict(_to_proto_json(data), _message_class(schema_name)(), ignore_unknown_fields=False)
