"""The log's fixed channel schemas in one place: the Foxglove well-known schemas murk writes (under their exact
names, JSON encoding, the fields murk fills), for the MCAP file and the live view alike (both go through
`Recorder.write`). MAVLink channels get their schemas from the dialect (write.mavlink_schema), murk's own records
from their first message (write._infer_schema).
"""

from __future__ import annotations

_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_COLOR = {"type": "object", "properties": {k: {"type": "number"} for k in "rgba"}}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}
_PRIMITIVE = {"type": "object", "properties": {"pose": _POSE, "size": _VEC3, "color": _COLOR}}
_ENTITY = {"type": "object", "properties": {
    "timestamp": _TIME, "frame_id": {"type": "string"}, "id": {"type": "string"}, "lifetime": _TIME,
    "frame_locked": {"type": "boolean"}, "metadata": {"type": "array", "items": {"type": "object"}},
    "spheres": {"type": "array", "items": _PRIMITIVE}, "cylinders": {"type": "array", "items": _PRIMITIVE},
    "lines": {"type": "array", "items": {"type": "object", "properties": {
        "type": {"type": "integer"}, "pose": _POSE, "thickness": {"type": "number"},
        "scale_invariant": {"type": "boolean"}, "points": {"type": "array", "items": _VEC3}, "color": _COLOR}}},
    "texts": {"type": "array", "items": {"type": "object", "properties": {
        "pose": _POSE, "billboard": {"type": "boolean"}, "font_size": {"type": "number"},
        "scale_invariant": {"type": "boolean"}, "color": _COLOR, "text": {"type": "string"}}}}}}
FOXGLOVE_SCHEMAS = {
    "foxglove.PoseInFrame": {"type": "object", "properties": {
        "timestamp": _TIME, "frame_id": {"type": "string"},
        "pose": {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}}},
    "foxglove.LocationFix": {"type": "object", "properties": {
        "timestamp": _TIME, "frame_id": {"type": "string"}, "latitude": {"type": "number"},
        "longitude": {"type": "number"}, "altitude": {"type": "number"},
        "position_covariance": {"type": "array", "items": {"type": "number"}},
        "position_covariance_type": {"type": "integer"}}},
    "foxglove.FrameTransform": {"type": "object", "properties": {
        "timestamp": _TIME, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
        "translation": _VEC3, "rotation": _QUAT}},
    "foxglove.SceneUpdate": {"type": "object", "properties": {
        "deletions": {"type": "array", "items": {"type": "object"}},
        "entities": {"type": "array", "items": _ENTITY}}},
    "foxglove.GeoJSON": {"type": "object", "properties": {"geojson": {"type": "string"}}},
    "foxglove.Log": {"type": "object", "properties": {
        "timestamp": _TIME, "level": {"type": "integer"}, "message": {"type": "string"}, "name": {"type": "string"},
        "file": {"type": "string"}, "line": {"type": "integer"}}},
}
