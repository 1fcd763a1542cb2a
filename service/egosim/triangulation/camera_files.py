"""Reading camera calibrations: Pose2Sim / Anipose TOML and egosim's JSON form (docs/triangulation.md).

TOML (Pose2Sim, Anipose): one table per camera with `name`, `size` [w, h], `matrix` (K), `distortions`,
`rotation` (Rodrigues vector, world->camera), `translation`, optional `fisheye`; a `[metadata]` table is ignored.

JSON (egosim-calibration-v1): `{"units": "m", "up_axis": "z", "cameras": [{"name", "size", "K", "distortion",
"rvec" or "R", "tvec", "model"}]}`; `cameras` may also be an object keyed by name, and the TOML key names
(`matrix`, `distortions`, `rotation`, `translation`) are accepted as aliases.
"""

from __future__ import annotations

import json
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from egosim.errors import InputError
from egosim.triangulation.cameras import Camera, rotation_to_rvec

JSON_FORMAT_TAG = "egosim-calibration-v1"
UNIT_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001}
#: A median camera distance from the world origin above this (in file units) means the file is in millimetres
#: (Anipose boards measured in mm); no motion-capture room is 50 m across.
MM_GUESS_DISTANCE = 50.0
MAX_CAMERAS = 64


@dataclass
class CameraSet:
    """The calibrated cameras of one recording, in file order, plus what the file said about its world."""

    cameras: list[Camera]
    up_axis: str | None = None  # as declared by the file; None = not declared
    units: str | None = None  # as declared by the file; None = not declared (metres, or guessed mm)
    source: str = ""
    notes: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.cameras)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.cameras)

    def subset(self, indices: list[int]) -> CameraSet:
        return CameraSet([self.cameras[i] for i in indices], self.up_axis, self.units, self.source, list(self.notes))


def load_calibration(path: str | os.PathLike[str]) -> CameraSet:
    """Read a `.toml` (Pose2Sim/Anipose) or `.json` (egosim) calibration file."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"calibration {p}: no such file; pass the path of a Pose2Sim/Anipose .toml or egosim .json")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"calibration {p}: cannot read it as text ({exc}); pass a .toml or .json calibration") from exc
    stripped = text.lstrip()
    if p.suffix.lower() == ".json" or stripped.startswith("{"):
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(
                f"calibration {p}: invalid JSON ({exc.msg} at line {exc.lineno}); fix or re-export it"
            ) from exc
        cams = parse_json_calibration(data, str(p))
    else:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"calibration {p}: invalid TOML ({exc}); fix or re-export it") from exc
        cams = parse_toml_calibration(data, str(p))
    return _fix_units(cams)


def calibration_to_json(cameras: CameraSet | list[Camera], up_axis: str | None = None) -> dict[str, Any]:
    """The egosim JSON form of a set of cameras (metres)."""
    cams = cameras.cameras if isinstance(cameras, CameraSet) else list(cameras)
    up = up_axis if up_axis is not None else (cameras.up_axis if isinstance(cameras, CameraSet) else None)
    out: dict[str, Any] = {"format": JSON_FORMAT_TAG, "units": "m"}
    if up is not None:
        out["up_axis"] = up
    out["cameras"] = [
        {
            "name": c.name,
            "size": list(c.size) if c.size else None,
            "model": c.model,
            "K": c.K.tolist(),
            "distortion": c.distortion.tolist(),
            "rvec": c.rvec.tolist(),
            "tvec": c.t.tolist(),
        }
        for c in cams
    ]
    return out


def save_calibration(
    cameras: CameraSet | list[Camera], path: str | os.PathLike[str], up_axis: str | None = None
) -> None:
    """Write the egosim JSON calibration form."""
    Path(path).write_text(json.dumps(calibration_to_json(cameras, up_axis), indent=1) + "\n", encoding="utf-8")


def parse_toml_calibration(data: dict[str, Any], source: str = "") -> CameraSet:
    tables = [(key, value) for key, value in data.items() if isinstance(value, dict) and key != "metadata"]
    tables = [(key, value) for key, value in tables if "matrix" in value or "rotation" in value]
    if not tables:
        raise InputError(
            f"calibration {source}: no camera tables with `matrix`/`rotation`; is this a Pose2Sim/Anipose file?"
        )
    cameras = []
    for key, table in tables:
        name = str(table.get("name", key))
        missing = [k for k in ("matrix", "rotation", "translation") if k not in table]
        if missing:
            raise InputError(
                f"calibration {source}: camera {name} lacks {', '.join(missing)}; re-export the calibration"
            )
        model = "fisheye" if bool(table.get("fisheye", False)) else "pinhole"
        cameras.append(
            Camera.from_rvec(
                name, table["matrix"], _rvec_of(table["rotation"], name), table["translation"],
                table.get("distortions", ()), _size(table.get("size"), name), model,
            )
        )  # fmt: skip
    meta = data.get("metadata", {}) if isinstance(data.get("metadata"), dict) else {}
    return _finish(cameras, meta.get("up_axis"), meta.get("units"), source)


def parse_json_calibration(data: Any, source: str = "") -> CameraSet:
    if not isinstance(data, dict) or "cameras" not in data:
        raise InputError(f"calibration {source}: JSON calibration needs a `cameras` list (see docs/triangulation.md)")
    raw = data["cameras"]
    if isinstance(raw, dict):
        raw = [
            dict(value, name=value.get("name", key)) if isinstance(value, dict) else value for key, value in raw.items()
        ]
    if not isinstance(raw, list) or not all(isinstance(c, dict) for c in raw):
        raise InputError(f"calibration {source}: `cameras` must be a list of objects (see docs/triangulation.md)")
    cameras = []
    for i, cam in enumerate(raw):
        name = str(cam.get("name", f"cam{i + 1:02d}"))
        K = _first(cam, ("K", "matrix", "intrinsics"), name, source)
        t = _first(cam, ("tvec", "t", "translation"), name, source)
        distortion = cam.get("distortion", cam.get("distortions", ()))
        model = str(cam.get("model", "fisheye" if cam.get("fisheye") else "pinhole"))
        size = _size(cam.get("size"), name)
        if "R" in cam:
            cameras.append(Camera(name, K, _matrix(cam["R"], name), t, distortion, size, model))
        else:
            rvec = _rvec_of(_first(cam, ("rvec", "rotation"), name, source), name)
            cameras.append(Camera.from_rvec(name, K, rvec, t, distortion, size, model))
    return _finish(cameras, data.get("up_axis"), data.get("units"), source)


def _finish(cameras: list[Camera], up: Any, units: Any, source: str) -> CameraSet:
    if not cameras:
        raise InputError(f"calibration {source}: it lists no cameras; a calibration needs at least 2")
    if units is not None and units not in UNIT_SCALE:
        raise InputError(f"calibration {source}: units {units!r} unknown; use one of m, cm, mm")
    if len(cameras) > MAX_CAMERAS:
        raise InputError(f"calibration {source}: {len(cameras)} cameras is more than the {MAX_CAMERAS} supported")
    names = [c.name for c in cameras]
    if len(set(names)) != len(names):
        raise InputError(
            f"calibration {source}: camera names repeat ({', '.join(names)}); give each camera its own name"
        )
    return CameraSet(cameras, up_axis=_up(up, source) if up else None, units=units, source=source)


def _fix_units(cams: CameraSet) -> CameraSet:
    """Convert translations to metres: declared units win, else a millimetre guess from camera distances."""
    if cams.units is not None:
        scale = UNIT_SCALE[cams.units]
    else:
        distance = float(np.median([np.linalg.norm(c.center) for c in cams.cameras]))
        scale = 0.001 if distance > MM_GUESS_DISTANCE else 1.0
        if scale != 1.0:
            cams.notes.append(
                f"calibration translations look like millimetres (median camera distance {distance:.0f}); converted to metres"
            )
    if scale != 1.0:
        cams.cameras = [c.transformed(np.eye(3), scale) for c in cams.cameras]
    return cams


def _first(cam: dict[str, Any], keys: tuple[str, ...], name: str, source: str) -> Any:
    for key in keys:
        if key in cam:
            return cam[key]
    raise InputError(
        f"calibration {source}: camera {name} lacks `{keys[0]}`; see docs/triangulation.md for the JSON form"
    )


def _rvec_of(value: Any, name: str) -> Any:
    """TOML `rotation` is normally a Rodrigues vector; some exporters write a 3x3 matrix instead."""
    if np.asarray(value, dtype=object).size == 9:
        return rotation_to_rvec(_matrix(value, name))
    return value


def _matrix(value: Any, name: str) -> np.ndarray:
    try:
        mat = np.asarray(value, dtype=np.float64).reshape(3, 3)
    except (TypeError, ValueError) as exc:
        raise InputError(f"camera {name}: rotation must be a 3-vector or a 3x3 matrix ({exc})") from exc
    if not np.isfinite(mat).all():
        raise InputError(f"camera {name}: rotation contains NaN or infinity; check the calibration file")
    return mat


def _size(value: Any, name: str) -> tuple[float, float] | None:
    if value is None:
        return None
    try:
        w, h = (float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"camera {name}: size must be [width, height] in pixels ({exc})") from exc
    return (w, h)


def _up(value: Any, source: str) -> str:
    from egosim.triangulation.axes import parse_axis

    try:
        return parse_axis(value)
    except InputError as exc:
        raise InputError(f"calibration {source}: {exc}") from exc
