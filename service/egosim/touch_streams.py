"""Canonical touch topics, the same names and fields on every embodiment (docs/formats.md "Streams").

Each embodiment writes its own raw touch (MIMo ``/touch/totals`` + ``/touch/active``, EMFANT ``/touch/skin``,
pyCub ``/touch/taxels``; they stay, for their own detail) and, through the plugin contract, its contacts on
``/touch/contacts``. From those contacts and the embodiment's body map the pipeline writes, per frame:

- ``/touch/regions`` (`egosim.TouchRegions`): normal force (N) on each of the six regions, by anything (own limbs,
  the mattress), plus the total and the number of touching contacts — plot ``/touch/regions.head``;
- ``/touch/locations`` (`egosim.TouchLocations`): force and touched flag per TinyTouch location (one fixed list);
- ``/touch/scene`` (`foxglove.SceneUpdate`): a sphere at each touching contact point, locked to the touched
  body's ``/tf`` frame, coloured from yellow (light) to red (≥ `FULL_COLOR_N`).

A contact touches when its signed distance is at most `TOUCHING_M` (the annotation's onset distance) or it has
none; force is the contact's normal force (0 when the embodiment reports none).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from egosim.annotation.events import ONSET_DISTANCE_M
from egosim.bodymap import LOCATIONS, REGIONS, BodyMap, region_of

REGIONS_TOPIC = "/touch/regions"
LOCATIONS_TOPIC = "/touch/locations"
SCENE_TOPIC = "/touch/scene"
TOUCHING_M = ONSET_DISTANCE_M
FULL_COLOR_N = 2.0
MARKER_M = 0.012


def _colour(force: float) -> list[float]:
    x = min(max(force / FULL_COLOR_N, 0.0), 1.0)
    return [1.0, 0.9 * (1.0 - x), 0.0, 0.9]


def frame_touch(message: Mapping[str, Any], body_map: BodyMap) -> tuple[dict[str, Any], dict[str, Any], dict[str, list]]:
    """One ``/touch/contacts`` message → (regions message, locations message, touched points per body)."""
    regions = dict.fromkeys(REGIONS, 0.0)
    force_at = dict.fromkeys(LOCATIONS, 0.0)
    touched: set[str] = set()
    points: dict[str, list[tuple[list[float], float]]] = {}
    total, count, own = 0.0, 0, 0
    labelled = body_map.bodies() | {b for members in body_map.limbs.values() for b in members}
    for contact in message.get("contacts") or ():
        bodies, where = contact.get("bodies") or (), contact.get("points") or ()
        if len(bodies) != 2 or len(where) != 2:
            continue
        distance = contact.get("distance")
        if distance is not None and float(distance) > TOUCHING_M:
            continue
        force = float(contact.get("force") or 0.0)
        count += 1
        total += force
        own += bodies[0] in labelled and bodies[1] in labelled
        for body, point in zip(bodies, where, strict=True):
            location = body_map.locate(body, point)
            if location is not None:
                force_at[location] += force
                touched.add(location)
                regions[region_of(location)] += force
            if body in labelled:
                points.setdefault(body, []).append(([float(v) for v in point], force))
    regions_message = {**{r: round(v, 6) for r, v in regions.items()}, "total": round(total, 6), "contacts": count,
                       "self_contacts": own}  # fmt: skip
    locations_message = {"locations": list(LOCATIONS), "force": [round(force_at[loc], 6) for loc in LOCATIONS],
                         "touched": [loc in touched for loc in LOCATIONS]}  # fmt: skip
    return regions_message, locations_message, points


def write_canonical_touch(sink: Any, contacts: Sequence[tuple[int, Mapping[str, Any]]], body_map: BodyMap | None) -> None:
    """The canonical topics for every ``/touch/contacts`` message (log time kept); nothing without a body map."""
    if body_map is None:
        return
    shown: set[str] = set()
    for t_ns, message in contacts:
        regions, locations, points = frame_touch(message, body_map)
        sink.write_json(REGIONS_TOPIC, t_ns, regions, "egosim.TouchRegions")
        sink.write_json(LOCATIONS_TOPIC, t_ns, locations, "egosim.TouchLocations")
        entities = [
            {"id": f"touch:{body}", "frame_id": body,
             "primitives": [{"shape": "sphere", "position": p, "size": [MARKER_M] * 3, "color": _colour(f)}
                            for p, f in marks]}
            for body, marks in sorted(points.items())
        ]  # fmt: skip
        now = {e["id"] for e in entities}
        entities += [{"id": gone, "frame_id": gone.removeprefix("touch:"), "primitives": []} for gone in sorted(shown - now)]
        shown = now
        sink.write_scene(SCENE_TOPIC, t_ns, entities)
