"""Configurable mapping from named points (mocap markers, body parts) onto BODY_25 keypoints.

Used by every importer whose points carry names rather than a fixed order: TRC, C3D, MOT/STO, NWB, named
CSV columns. Resolution, per canonical keypoint:
1. a user marker map (`marker_map=` option, `--marker-map FILE`) wins for the keypoints it names;
2. the default table: exact canonical names, then common marker-set names (Plug-in Gait `RKNE`, ISB/Qualisys
   `R_FLE`, the Pose2Sim LSTM `r_knee_study`, OpenSim `RHJC`, plain words like `right_knee`), each tried as
   a list of alternatives; an alternative naming several markers means their midpoint (e.g. the lateral and
   medial epicondyles give the knee centre);
3. hip joint centres that no marker names are estimated from the pelvis markers (both ASIS and both PSIS, or
   a sacrum marker) with Harrington et al.'s (2007) regression.
Names are compared after dropping a `Subject:` prefix, ignoring case and punctuation.

A marker-map file is JSON or TOML: `{"RKnee": ["R_FLE", "R_FME"], "RShoulder": "R_SAJ"}` (keypoint -> marker
or markers to average), or plain lines `RKnee = R_FLE, R_FME`. A map written the other way round
(`{"R_SAJ": "RShoulder", ...}`, marker -> keypoint) is recognised and inverted.
"""

from __future__ import annotations

import json
import os
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from egosim.errors import InputError
from egosim.io.skeletons import finalize
from egosim.keypoints import BODY_25, INDEX

MarkerMap = Mapping[str, str | Sequence[str]]

_SIDED: dict[str, list[tuple[str, ...]]] = {
    "Shoulder": [("shoulder",), ("sho",), ("saj",), ("acromion",), ("acr",), ("shoulderstudy",)],
    "Elbow": [("hle", "hme"), ("lelbowstudy", "melbowstudy"), ("elb", "melb"), ("elbow",), ("elb",), ("hle",)],
    "Wrist": [
        ("rsp", "usp"),
        ("rsp", "uhe"),
        ("lwriststudy", "mwriststudy"),
        ("wra", "wrb"),
        ("wrist",),
        ("wri",),
        ("rsp",),
    ],  # fmt: skip
    "Hip": [("hip",), ("hjc",), ("hjcstudy",)],
    "Knee": [
        ("fle", "fme"),
        ("kneestudy", "mkneestudy"),
        ("kne", "mkne"),
        ("kne", "kneemed"),
        ("knee",),
        ("kne",),
        ("fle",),
    ],  # fmt: skip
    "Ankle": [
        ("fal", "tam"),
        ("anklestudy", "manklestudy"),
        ("ank", "mank"),
        ("ank", "mmal"),
        ("ankle",),
        ("ank",),
        ("fal",),
    ],  # fmt: skip
    "Heel": [("heel",), ("hee",), ("fcc",), ("calc",), ("cal",), ("calcstudy",)],
    "BigToe": [("bigtoe",), ("fm1",), ("mt1",), ("toe",), ("toestudy",)],
    "SmallToe": [("smalltoe",), ("fm5",), ("mt5",), ("5meta",), ("5metastudy",)],
    "Eye": [("eye",)],
    "Ear": [("ear",)],
}
_MIDLINE: dict[str, list[tuple[str, ...]]] = {"Nose": [("nose",)], "Neck": [("neck",)], "MidHip": [("midhip",)]}
#: Keypoints of the trunk and limbs: at least one must map, or the points are not taken for a human body.
_BODY = {s + p for s in "RL" for p in ("Shoulder", "Elbow", "Wrist", "Hip", "Knee", "Ankle")} | {"Neck", "MidHip"}
_ASIS = ("asis", "asi", "ias", "asisstudy")
_PSIS = ("psis", "psi", "ips", "psisstudy")
_SACRUM = ("sacrum", "sacr", "sac")
#: Harrington et al. 2007 hip joint centre regression, metres: posterior, inferior, lateral (coefficient, offset).
_HARRINGTON = {"posterior": (0.24, 0.0099), "inferior": (0.30, 0.0109), "lateral": (0.33, 0.0073)}


def normalize(name: str) -> str:
    """'Daphnee:R_FLE' -> 'rfle'; 'r.ASIS_study' -> 'rasisstudy'."""
    text = str(name).rsplit(":", 1)[-1].strip()
    return "".join(ch for ch in text.lower() if ch.isalnum())


def _side_variants(base: str, side: str) -> tuple[str, ...]:
    short, word = ("r", "right") if side == "R" else ("l", "left")
    return (short + base, word + base, base + short, base + word)


def default_rules() -> dict[str, list[tuple[tuple[str, ...], ...]]]:
    """canonical -> alternatives; each alternative is a tuple of markers, each marker a tuple of spellings."""
    rules: dict[str, list[tuple[tuple[str, ...], ...]]] = {}
    for concept, alternatives in _SIDED.items():
        for side in ("R", "L"):
            rules[side + concept] = [tuple(_side_variants(b, side) for b in alt) for alt in alternatives]
    for target, alternatives in _MIDLINE.items():
        rules[target] = [tuple((b,) for b in alt) for alt in alternatives]
    for name in BODY_25:  # the canonical name itself always comes first
        rules.setdefault(name, []).insert(0, ((normalize(name),),))
    return rules


def load_marker_map(source: str | os.PathLike[str] | MarkerMap) -> dict[str, tuple[str, ...]]:
    """A user marker map from a dict or a JSON / TOML / `Keypoint = m1, m2` file, validated."""
    if isinstance(source, Mapping):
        raw: Any = dict(source)
    else:
        path = Path(source)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"cannot read marker map {path}: {exc}; pass a JSON or TOML file") from exc
        try:
            if path.suffix.lower() == ".json" or text.lstrip().startswith("{"):
                raw = json.loads(text)
            elif path.suffix.lower() == ".toml":
                raw = tomllib.loads(text)
            else:
                raw = {}
                for line in text.splitlines():
                    line = line.split("#", 1)[0].strip()
                    if line:
                        key, sep, value = line.partition("=") if "=" in line else line.partition(":")
                        if not sep:
                            raise ValueError(f"line {line!r} has no '='")
                        raw[key.strip()] = [v.strip() for v in value.split(",") if v.strip()]
        except (ValueError, tomllib.TOMLDecodeError) as exc:
            raise InputError(f'marker map {path} is not valid ({exc}); write JSON like {{"RKnee": ["R_FLE"]}}') from exc
    if isinstance(raw, dict) and raw and not set(raw) & set(INDEX):
        if all(isinstance(v, str) and v in INDEX for v in raw.values()):  # written marker -> keypoint: invert
            inverted: dict[str, list[str]] = {}
            for marker, keypoint in raw.items():
                inverted.setdefault(keypoint, []).append(marker)
            raw = inverted
    if not isinstance(raw, dict):
        raise InputError('a marker map must map keypoint names to marker names, e.g. {"RKnee": ["R_FLE"]}')
    out: dict[str, tuple[str, ...]] = {}
    for key, value in raw.items():
        if key not in INDEX:
            raise InputError(
                f"marker map names {key!r}, which is not a BODY_25 keypoint; use one of {', '.join(BODY_25)}"
            )
        markers = (value,) if isinstance(value, str) else tuple(value) if isinstance(value, list | tuple) else None
        if not markers or not all(isinstance(m, str) for m in markers):
            raise InputError(f"marker map entry {key!r} must be a marker name or a list of names, got {value!r}")
        out[key] = markers
    return out


def map_named_points(
    names: Sequence[str],
    values: np.ndarray,
    confidence: np.ndarray | None = None,
    marker_map: str | os.PathLike[str] | MarkerMap | None = None,
) -> tuple[np.ndarray, np.ndarray, dict[str, list[str]]]:
    """(T, M, D) named points -> (T, 25, D) canonical keypoints, confidence and {keypoint: markers used}.

    Raises InputError when no point maps to any keypoint (the message suggests --marker-map)."""
    values = np.asarray(values, dtype=np.float64)
    t, m, d = values.shape
    conf = np.ones((t, m)) if confidence is None else np.asarray(confidence, dtype=np.float64)
    lookup: dict[str, int] = {}
    for i, name in enumerate(names):
        lookup.setdefault(normalize(name), i)
    user = load_marker_map(marker_map) if marker_map is not None else {}
    out = np.full((t, len(BODY_25), d), np.nan)
    out_conf = np.zeros((t, len(BODY_25)))
    used: dict[str, list[str]] = {}

    def put(target: str, cols: list[int]) -> None:
        with np.errstate(invalid="ignore"):
            out[:, INDEX[target]] = values[:, cols].mean(axis=1)
        out_conf[:, INDEX[target]] = conf[:, cols].min(axis=1)
        used[target] = [str(names[c]) for c in cols]

    for target, markers in user.items():
        cols = [lookup.get(normalize(mk)) for mk in markers]
        if any(c is None for c in cols):
            absent = [mk for mk, c in zip(markers, cols, strict=True) if c is None]
            raise InputError(f"marker map: {target} needs marker(s) {', '.join(absent)}, which the file does not have")
        put(target, [c for c in cols if c is not None])
    for target, alternatives in default_rules().items():
        if target in used:
            continue
        for alt in alternatives:
            cols = [next((lookup[s] for s in spellings if s in lookup), None) for spellings in alt]
            if all(c is not None for c in cols):
                put(target, [c for c in cols if c is not None])
                break
    if d == 3:
        _hip_centres(lookup, values, conf, out, out_conf, used, names)
    # Pose2Sim / BODY_25B marker sets call the upper neck "Neck" (with a "Head" point above it); the BODY_25
    # Neck sits on the shoulder line, so `finalize` derives it from the shoulders instead.
    if "Neck" in used and "Neck" not in user and "head" in lookup and {"RShoulder", "LShoulder"} <= set(used):
        out[:, INDEX["Neck"]] = np.nan
        out_conf[:, INDEX["Neck"]] = 0.0
        used["Neck"] = ["midpoint of RShoulder and LShoulder (the file's Neck is an upper-neck point)"]
    if not used:
        shown = ", ".join(str(n) for n in list(names)[:6]) + (", ..." if m > 6 else "")
        raise InputError(
            f"none of the {m} marker/point names ({shown}) maps to a BODY_25 keypoint; "
            'pass --marker-map FILE (JSON like {"RKnee": ["R_FLE", "R_FME"]})'
        )
    if not user and not set(used) & _BODY:
        raise InputError(
            f"only head points ({', '.join(f'{k}<-{v[0]}' for k, v in used.items())}) match BODY_25 names, which "
            "cannot place a body (is this a human?); pass --marker-map FILE to import them anyway"
        )
    positions, out_conf = finalize(out, out_conf, copy=False)  # `out` is ours: no second copy (#19)
    return positions, out_conf, used


def _find(lookup: dict[str, int], bases: tuple[str, ...], side: str | None) -> int | None:
    for base in bases:
        for spelling in _side_variants(base, side) if side else (base,):
            if spelling in lookup:
                return lookup[spelling]
    return None


def pelvis_up(names: Sequence[str], values: np.ndarray) -> np.ndarray | None:
    """Median superior direction of the pelvis (from both ASIS and PSIS/sacrum markers), or None."""
    lookup: dict[str, int] = {}
    for i, name in enumerate(names):
        lookup.setdefault(normalize(name), i)
    rasis, lasis = _find(lookup, _ASIS, "R"), _find(lookup, _ASIS, "L")
    back = [_find(lookup, _PSIS, "R"), _find(lookup, _PSIS, "L")]
    back = [b for b in back if b is not None] if None not in back else [_find(lookup, _SACRUM, None)]
    if rasis is None or lasis is None or None in back:
        return None
    with np.errstate(invalid="ignore", divide="ignore"):
        lateral = values[:, rasis] - values[:, lasis]
        forward = 0.5 * (values[:, rasis] + values[:, lasis]) - values[:, back].mean(axis=1)
        up = np.cross(lateral, forward)
        up /= np.linalg.norm(up, axis=-1, keepdims=True)
    up = up[np.isfinite(up).all(-1)]
    return np.median(up, axis=0) if len(up) else None


def _hip_centres(lookup, values, conf, out, out_conf, used, names) -> None:
    """Fill RHip/LHip from pelvis markers with Harrington's regression where no marker named them."""
    if "RHip" in used and "LHip" in used:
        return
    rasis, lasis = _find(lookup, _ASIS, "R"), _find(lookup, _ASIS, "L")
    rpsis, lpsis = _find(lookup, _PSIS, "R"), _find(lookup, _PSIS, "L")
    sacrum = _find(lookup, _SACRUM, None)
    if rasis is None or lasis is None or ((rpsis is None or lpsis is None) and sacrum is None):
        return
    back_cols = [rpsis, lpsis] if rpsis is not None and lpsis is not None else [sacrum]
    ra, la = values[:, rasis], values[:, lasis]
    back = values[:, back_cols].mean(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        origin = 0.5 * (ra + la)
        width = np.linalg.norm(ra - la, axis=-1, keepdims=True)
        lateral = (ra - la) / width
        forward = origin - back
        forward -= (forward * lateral).sum(-1, keepdims=True) * lateral
        depth = np.linalg.norm(origin - back, axis=-1, keepdims=True)
        forward /= np.linalg.norm(forward, axis=-1, keepdims=True)
        up = np.cross(lateral, forward)
        post = _HARRINGTON["posterior"][0] * depth + _HARRINGTON["posterior"][1]
        inf = _HARRINGTON["inferior"][0] * width + _HARRINGTON["inferior"][1]
        lat = _HARRINGTON["lateral"][0] * width + _HARRINGTON["lateral"][1]
    cols = [rasis, lasis, *back_cols]
    c = conf[:, cols].min(axis=1)
    for target, sign in (("RHip", 1.0), ("LHip", -1.0)):
        if target in used:
            continue
        out[:, INDEX[target]] = origin - post * forward - inf * up + sign * lat * lateral
        out_conf[:, INDEX[target]] = c
        used[target] = ["Harrington regression"] + [str(names[i]) for i in cols]
