"""JSON Schemas of egosim's JSON channels (the typed ones are Foxglove's protobuf messages, see `egosim.streams`).

Every JSON channel of a job's `streams.mcap` carries one of these, or — for a plugin's own topic that names no
schema here — one inferred from its first message (`infer_schema`: the field names and JSON types it has), so no
channel is a bare ``{"type": "object"}``. Foxglove's Plot panel reads numbers straight from these messages:
``/vestibular/imu.linear_acceleration[2]``, ``/touch/regions.head``, ``/proprioception/joints.position[3]``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

_TIME = {
    "type": "object",
    "description": "session time of the frame",
    "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0}},
    "required": ["sec", "nsec"],
}
_NUMBERS = {"type": "array", "items": {"type": ["number", "null"]}}
_NAMES = {"type": "array", "items": {"type": "string"}}
_XYZ = {
    "anyOf": [
        {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
        {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}, "required": list("xyz")},
    ]
}
_LIMBS = ("LH", "RH", "LF", "RF")


def _schema(name: str, description: str, properties: Mapping[str, Any], required: list[str] | None = None) -> dict[str, Any]:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": name,
        "description": description,
        "type": "object",
        "properties": dict(properties),
        **({"required": required} if required else {}),
    }


SCHEMAS: dict[str, dict[str, Any]] = {
    "egosim.JointStates": _schema(
        "egosim.JointStates",
        "Joint positions (rad or m), velocities and efforts (N·m or N) of one frame, one column per joint, in the "
        "order of `name` (missing values are null). Columnar rather than foxglove.JointStates so that exports and "
        "analyses read whole vectors; plot one joint as `.position[i]`.",
        {"timestamp": _TIME, "name": _NAMES, "position": _NUMBERS, "velocity": _NUMBERS, "effort": _NUMBERS},
        ["name", "position"],
    ),
    "egosim.Keypoints": _schema(
        "egosim.Keypoints",
        "Named 3D keypoints of one frame in metres, world frame (z up); a missing point is null. The same points "
        "drawn as a skeleton are on `<topic>/skeleton` (foxglove.SceneUpdate).",
        {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "names": _NAMES,
            "points": {"type": "array", "items": {"anyOf": [
                {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}, {"type": "null"}]}},
        },
        ["names", "points"],
    ),
    "egosim.KeypointError": _schema(
        "egosim.KeypointError",
        "Mean distance (mm) between the input keypoints and the embodiment's in this frame, over the keypoints "
        "the metrics compare (report.json's mae_position_mm is its mean); null where none is compared.",
        {"mean_mm": {"type": ["number", "null"], "minimum": 0}},
        ["mean_mm"],
    ),
    "egosim.Imu": _schema(
        "egosim.Imu",
        "The head's vestibular signal: specific force (linear acceleration minus gravity, m/s², so a still head "
        "reads +9.81 along its up axis) and angular velocity (rad/s), both in the head frame `frame_id`. Foxglove "
        "has no IMU message; plot `.linear_acceleration[0..2]` and `.angular_velocity[0..2]`.",
        {"frame_id": {"type": "string"}, "linear_acceleration": _XYZ, "angular_velocity": _XYZ},
        ["linear_acceleration", "angular_velocity"],
    ),
    "egosim.Contacts": _schema(
        "egosim.Contacts",
        "The embodiment's contacts of one frame (egosim.plugin CONTACTS_TOPIC): the two bodies, the contact point "
        "in each body's own frame (m), the normal force (N, null when none), active sensors per body and the "
        "signed surface distance (m, < 0 overlap).",
        {"contacts": {"type": "array", "items": {"type": "object", "properties": {
            "bodies": {**_NAMES, "minItems": 2, "maxItems": 2},
            "points": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
            "force": {"type": ["number", "null"]},
            "taxels": {"type": ["array", "null"]},
            "distance": {"type": ["number", "null"]},
        }, "required": ["bodies", "points"]}}},
        ["contacts"],
    ),
    "egosim.HandViews": _schema(
        "egosim.HandViews",
        "Per eye and hand: whether the hand is in the field of view, occluded, how far (m) and how large (px).",
        {"eyes": {"type": "object", "additionalProperties": {"type": "object", "additionalProperties": {
            "type": "object", "properties": {
                "in_view": {"type": "boolean"}, "occluded": {"type": "boolean"},
                "distance_m": {"type": ["number", "null"]}, "area_px": {"type": ["number", "null"]}}}}}},
        ["eyes"],
    ),
    "egosim.ContactState": _schema(
        "egosim.ContactState",
        "Per touching limb (LH RH LF RF), the canonical body locations it touches in this frame (egosim.annotation).",
        {"limbs": {"type": "object", "properties": {limb: {"type": "array", "items": {"type": "object", "properties": {
            "location": {"type": "string"}, "force": {"type": ["number", "null"]},
            "taxels": {"type": ["integer", "array", "null"]}, "distance": {"type": ["number", "null"]}}}}
            for limb in _LIMBS}}},
        ["limbs"],
    ),
    "egosim.RegardState": _schema(
        "egosim.RegardState",
        "Per hand, whether the infant looks at it in this frame (egosim.annotation).",
        {"LH": {"type": "boolean"}, "RH": {"type": "boolean"}},
    ),
    "egosim.Episode": _schema(
        "egosim.Episode",
        "One detected self-touch or hand-regard episode, logged at its onset (egosim.annotation).",
        {
            "kind": {"type": "string", "enum": ["self_touch", "hand_regard"]},
            "limb": {"type": "string"},
            "onset_s": {"type": "number"},
            "offset_s": {"type": "number"},
            "duration_s": {"type": "number"},
            "locations": _NAMES,
            "location": {"type": ["string", "null"]},
            "region": {"type": ["string", "null"]},
            "data": {"type": "object"},
        },
        ["kind", "limb", "onset_s", "offset_s"],
    ),
    "egosim.TouchRegions": _schema(
        "egosim.TouchRegions",
        "Canonical touch, the same on every embodiment: total normal force (N) on each of the six body regions "
        "from the embodiment's contacts, by anything (own limbs, the mattress), located through its body map. "
        "Plot `/touch/regions.<region>`.",
        {
            **{r: {"type": "number", "minimum": 0} for r in ("head", "torso", "left_arm", "right_arm", "left_leg",
                                                             "right_leg")},
            "total": {"type": "number", "minimum": 0, "description": "all located and unlocated contact force, N"},
            "contacts": {"type": "integer", "minimum": 0, "description": "touching contacts in this frame"},
            "self_contacts": {"type": "integer", "minimum": 0, "description": "of which body-to-body"},
        },
        ["total", "contacts"],
    ),
    "egosim.TouchLocations": _schema(
        "egosim.TouchLocations",
        "Canonical touch per TinyTouch location (`locations`, the same list on every embodiment): normal force (N) "
        "and whether anything touches it in this frame.",
        {"locations": _NAMES, "force": {"type": "array", "items": {"type": "number"}},
         "touched": {"type": "array", "items": {"type": "boolean"}}},
        ["locations", "force", "touched"],
    ),
}


def _infer(value: Any, depth: int = 0) -> dict[str, Any]:
    if isinstance(value, bool):
        return {"type": "boolean"}
    if isinstance(value, (int, float)):
        return {"type": ["number", "null"]}  # a NaN-free float may be an integer in the first frame, null later
    if isinstance(value, str):
        return {"type": "string"}
    if value is None:
        return {}
    if depth >= 6:
        return {"type": ["object", "array"]}
    if isinstance(value, Mapping):
        return {"type": "object", "properties": {str(k): _infer(v, depth + 1) for k, v in value.items()}}
    if isinstance(value, (list, tuple)):
        first = next((v for v in value if v is not None), None)
        return {"type": "array", **({"items": _infer(first, depth + 1)} if first is not None else {})}
    return {}


def infer_schema(name: str, topic: str, message: Mapping[str, Any]) -> dict[str, Any]:
    """A JSON Schema for a topic that names none of `SCHEMAS`: its first message's field names and JSON types."""
    schema = _infer(message)
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": name,
        "description": f"{topic}: inferred by egosim from the first message (field names and JSON types)",
        "type": "object",
        "properties": schema.get("properties", {}),
    }
