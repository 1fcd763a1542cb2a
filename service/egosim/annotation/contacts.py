"""An embodiment's raw contacts (``/touch/contacts``, CONTRACT §8 / `egosim.plugin`) → per frame, which touching
limb touches which canonical location, with how hard and on how many sensors.

Self-contact only: a contact counts when one body belongs to a touching limb (its `BodyMap.limbs`) and the other
carries a location there; floors, toys and unlabelled parts are left out. A limb's own chain is left out too (a
hand cannot touch its own forearm or shoulder, a foot its own shank): what touches there is the joint's geometry,
not behaviour. A mutual contact (hand on hand) counts for both limbs, as expert coders code it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from egosim.bodymap import BodyMap, split_location

#: Locations on a limb's own chain, never counted as that limb's touch.
OWN_CHAIN = {"LH": {"7L", "8L", "9L", "10L"}, "RH": {"7R", "8R", "9R", "10R"},
             "LF": {"1L", "2L", "3L", "4L"}, "RF": {"1R", "2R", "3R", "4R"}}  # fmt: skip

#: Per frame: limb → location → {"force": N or None, "taxels": count or None, "distance": m (≤ 0: overlap)}.
FrameState = dict[str, dict[str, dict[str, Any]]]


def frame_index(timestamps: np.ndarray, messages: Sequence[tuple[int, Any]]) -> list[int]:
    """The frame each message belongs to: its log time matched to the nearest session timestamp."""
    times = np.asarray(timestamps, dtype=float)
    if not len(messages):
        return []
    at = np.array([t_ns / 1e9 for t_ns, _ in messages])
    right = np.clip(np.searchsorted(times, at), 1, max(len(times) - 1, 1))
    left = right - 1
    nearer_left = np.abs(at - times[left]) <= np.abs(times[np.minimum(right, len(times) - 1)] - at)
    return np.where(nearer_left, left, right).astype(int).clip(0, len(times) - 1).tolist()


def label_contacts(message: Mapping[str, Any], body_map: BodyMap) -> FrameState:
    """One ``/touch/contacts`` message → which limb touches which location in that frame."""
    state: FrameState = {}
    for contact in message.get("contacts") or ():
        bodies = contact.get("bodies") or ()
        points = contact.get("points") or ()
        if len(bodies) != 2 or len(points) != 2:
            continue
        force = contact.get("force")
        taxels = contact.get("taxels") or (None, None)
        # a contact without a distance is a touch (the embodiment reports only real contacts then)
        distance = float(contact["distance"]) if contact.get("distance") is not None else 0.0
        for toucher, touched in ((0, 1), (1, 0)):
            limb = body_map.limb_of(bodies[toucher])
            if limb is None or body_map.limb_of(bodies[touched]) == limb:
                continue
            location = body_map.locate(bodies[touched], points[touched])
            if location is None or location in OWN_CHAIN[limb]:
                continue
            cell = state.setdefault(limb, {}).setdefault(location, {"force": None, "taxels": None, "distance": distance})
            cell["distance"] = min(cell["distance"], distance)
            if force is not None:
                cell["force"] = (cell["force"] or 0.0) + float(force)
            count = taxels[touched] if len(taxels) == 2 else None
            if count is not None:
                cell["taxels"] = (cell["taxels"] or 0) + int(count)
    return state


def contact_states(
    messages: Sequence[tuple[int, Mapping[str, Any]]], body_map: BodyMap, timestamps: np.ndarray
) -> list[FrameState]:
    """Every frame's state (empty where the embodiment logged no contact)."""
    states: list[FrameState] = [{} for _ in range(len(timestamps))]
    for index, (_, message) in zip(frame_index(timestamps, messages), messages, strict=True):
        for limb, cells in label_contacts(message, body_map).items():
            for location, cell in cells.items():
                merged = states[index].setdefault(limb, {}).setdefault(location, dict(cell, force=None, taxels=None))
                merged["distance"] = min(merged["distance"], cell["distance"])
                for key in ("force", "taxels"):
                    if cell[key] is not None:
                        merged[key] = (merged[key] or 0) + cell[key]
    return states


def state_message(state: FrameState) -> dict[str, Any]:
    """The per-frame ``/annotations/contact_state`` message (Foxglove plots it per limb)."""
    return {
        "limbs": {
            limb: [
                {"location": loc, "force": _round(cell["force"]), "taxels": cell["taxels"],
                 "distance": _round(cell.get("distance", 0.0))}
                for loc, cell in sorted(cells.items(), key=lambda kv: _sort_key(kv[0]))
            ]
            for limb, cells in state.items()
        }
    }


def state_from_message(message: Mapping[str, Any]) -> FrameState:
    """Inverse of `state_message` (`egosim annotate` re-reads a job's streams)."""
    return {
        limb: {
            c["location"]: {"force": c.get("force"), "taxels": c.get("taxels"), "distance": c.get("distance") or 0.0}
            for c in cells
        }
        for limb, cells in (message.get("limbs") or {}).items()
    }


def _round(value: float | None) -> float | None:
    return None if value is None else round(float(value), 6)


def _sort_key(location: str) -> tuple[str, str]:
    number, side = split_location(location)
    return (side, number.zfill(4))
