"""The Python API a notebook needs (`import egosim`): read a session, list plugins, retarget, look at the result.

    import egosim
    session = egosim.read("capture.c3d", age_months=6)
    result = egosim.retarget(session, "mimo", "out/")
    result.report["mae_position_mm"], result.joint_angles.shape, result.mcap_path

Everything here is the same code the CLI and the service run (`egosim.io.read_input`, `egosim.pipeline.run_retarget`);
a `Result` reads its arrays back from the job's folder, so `Result.load(folder)` works on any finished job,
including one downloaded from the API.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from egosim.errors import InputError
from egosim.session import Session, Session2D

SAMPLES = Path(__file__).resolve().parent / "samples"


def sample_path(name: str = "synthetic_infant.npz") -> Path:
    """A session bundled with egosim (`samples/README.md`): by default the synthetic 4-month-old, 2,900 frames."""
    path = SAMPLES / name
    if not path.is_file():
        raise InputError(f"no bundled sample {name!r}; there are {', '.join(sorted(p.name for p in SAMPLES.glob('*.npz')))}")
    return path


def read(path: str | os.PathLike[str], *, format: str | None = None, fps: float | None = None,
         age_months: float | None = None, **options: Any) -> Session | Session2D:
    """Any supported input (docs/formats.md) as a canonical session: 3D keypoints in metres, z up, or 2D per camera.
    `options` are the import options of `egosim import` (e.g. `marker_map=`, `units=`, `person=`)."""
    from egosim.io import read_input

    return read_input(path, format=format, fps=fps, age_months=age_months, **options)


def plugins() -> list[dict[str, Any]]:
    """Every installed embodiment: name, status ("ok", "error", "disabled"), version, modalities, whether it
    resizes to the infant, and the error of a broken one."""
    from egosim import registry

    return [
        {"name": p.name, "status": p.status, "version": p.manifest.version if p.manifest else None,
         "modalities": list(p.manifest.modalities) if p.manifest else [],
         "resizable": p.manifest.resizable if p.manifest else None, "error": p.error}
        for p in registry.discover()
    ]


def retarget(session: Session | Session2D | str | os.PathLike[str], embodiment: str,
             out_dir: str | os.PathLike[str] | None = None, *, frames: tuple[int | None, int | None] | None = None,
             modalities: Sequence[str] | None = None, options: dict[str, Any] | None = None,
             age_months: float | None = None, exports: Sequence[str] | None = None) -> Result:
    """Calibrate, retarget and replay `session` (or the file at that path) on `embodiment`, writing report.json,
    streams.mcap and the exports into `out_dir` (a new temporary folder when None). `frames=(start, stop)` as a
    Python slice; `modalities` a subset of the plugin's; `options` the plugin's options."""
    from egosim.pipeline import run_retarget

    if not isinstance(session, (Session, Session2D)):
        session = read(session, age_months=age_months)
    folder = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix=f"egosim-{embodiment}-"))
    report = run_retarget(session, embodiment, folder, frames=frames, modalities=modalities, options=options,
                          age_months=age_months, exports=exports)
    return Result(folder, report)


@dataclass
class Result:
    """A finished job's folder: the report, the MCAP and the arrays a notebook plots."""

    out_dir: Path
    report: dict[str, Any]
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def load(cls, out_dir: str | os.PathLike[str]) -> Result:
        folder = Path(out_dir)
        if not (folder / "report.json").is_file():
            raise InputError(f"{folder}: no report.json (not the folder of a finished egosim job)")
        return cls(folder, json.loads((folder / "report.json").read_text()))

    @property
    def mcap_path(self) -> Path:
        """streams.mcap: open it in Foxglove, or read it with the `mcap` library."""
        return self.out_dir / "streams.mcap"

    @property
    def joint_names(self) -> list[str]:
        return self._joints()[0]

    @property
    def times(self) -> np.ndarray:
        """(T,) seconds from the session's start."""
        return self._joints()[1]

    @property
    def joint_angles(self) -> np.ndarray:
        """(T, J) the embodiment's joint angles, radians, in `joint_names` order."""
        return self._joints()[2]

    @property
    def keypoints(self) -> np.ndarray:
        """(T, 25, 3) the embodiment's own keypoints (canonical BODY_25 order, metres; NaN where it has none)."""
        return self._points("/keypoints/retargeted")

    @property
    def input_keypoints(self) -> np.ndarray:
        """(T, 25, 3) the input keypoints the job compared against (after frame selection, before cleaning)."""
        return self._points("/keypoints/input")

    def _joints(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        if "joints" not in self._cache:
            npz, table = self.out_dir / "proprioception.npz", self.out_dir / "joint_angles.csv"
            if npz.is_file() and "joints.position" in (arrays := np.load(npz)):
                value = ([str(n) for n in arrays["joints.name"]], arrays["joints.t"], arrays["joints.position"])
            elif table.is_file():
                columns = table.read_text().splitlines()[0].split(",")
                data = np.loadtxt(table, delimiter=",", skiprows=1, ndmin=2)
                first = 7 if "root_tx" in columns else 1
                value = (columns[first:], data[:, 0], np.radians(data[:, first:]))
            else:
                raise InputError(f"{self.out_dir}: no joint trajectories (run with exports including npz or csv)")
            self._cache["joints"] = value
        return self._cache["joints"]

    def _points(self, topic: str) -> np.ndarray:
        if topic not in self._cache:
            from egosim.streams import read_messages

            messages = read_messages(self.mcap_path, topic)
            self._cache[topic] = np.array(
                [[p if p is not None else [np.nan] * 3 for p in m["points"]] for _, m in messages], dtype=np.float64)
        return self._cache[topic]
