"""Real captures from `../shared/data` that egosim measures itself on (benchmark and regression tests).

None of them is an infant (no public 3D infant keypoint series exists); they are real people moving, recorded
by systems no one here wrote, so the bodies' proportions and keypoint conventions are not our model's. Each
entry says how to read it; `bone_length_sd_mm` tells a rigid capture (motion capture skeletons: bones
constant) from a noisy one (markerless triangulation: bones vary by centimetres).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from egosim.session import Session

_ROOT = Path(__file__).resolve().parents[3]
SHARED_DATA = Path(os.environ.get("EGOSIM_SHARED", _ROOT / ".." / "shared")).resolve() / "data"
_DEMO = "pose2sim_demo/S00_Demo_Session"
_TRIAL = f"{_DEMO}/S00_P00_SingleParticipant/S00_P00_T01_BalancingTrial"


@dataclass(frozen=True)
class RealCapture:
    name: str
    path: str  # relative to shared/data
    what: str
    options: dict[str, Any] = field(default_factory=dict)  # import options (egosim.io.read_input)
    calibration: str | None = None  # a camera calibration: `path` is a folder of per-camera 2D views

    def available(self) -> bool:
        return (SHARED_DATA / self.path).exists()

    def load(self) -> Session:
        if self.calibration is not None:
            from egosim.triangulation import triangulate_views

            views = sorted(str(p) for p in (SHARED_DATA / self.path).iterdir() if p.is_dir())
            session, _ = triangulate_views(SHARED_DATA / self.calibration, views)
            return session
        from egosim.io import read_input

        return read_input(SHARED_DATA / self.path, **self.options)


CAPTURES = (
    RealCapture("bvh-mocapbank", "bvh_samples/test_mocapbank.bvh", "optical motion capture skeleton (BVH)"),
    RealCapture(
        "bvh-meredith-walk", "bvh_samples/AV_8Walk_Meredith_HVHA_Rep1.bvh", "Mixamo-rigged walk (BVH, inches)",
        {"units": "in"},
    ),
    RealCapture("bvh-freebvh", "bvh_samples/test_freebvh.bvh", "motion capture skeleton (BVH, another rotation order)"),
    RealCapture("c3d-qualisys", "mocap_formats_c3d_trc_mot/ezc3d/Qualisys.c3d", "Qualisys marker capture (C3D)"),
    RealCapture(
        "pose2sim-trc", f"{_TRIAL}/pose-3d/S00_P00_T01_BalancingTrial_0-100.trc",
        "markerless, 4 cameras, Pose2Sim's triangulation (TRC, unfiltered)",
    ),
    RealCapture(
        "pose2sim-2d", f"{_TRIAL}/pose", "markerless, 4 cameras, triangulated here from OpenPose 2D (with the face)",
        calibration=f"{_DEMO}/S00_Calibration/Calib_qualisys.toml",
    ),
)  # fmt: skip


def bone_length_sd_mm(session: Session) -> float:
    """Median over the canonical bones of each bone's frame-to-frame robust standard deviation (mm), as the
    calibration measures it (`egosim.calibration.bone_measurements`)."""
    from egosim.calibration import bone_measurements

    spreads = [m.spread for m in bone_measurements(session).values()]
    return float(np.median(spreads)) * 1000 if spreads else float("nan")


def assert_fits_as_measured(name: str, embodiment: str, bounds: tuple[float, float, float], out: Path) -> None:
    """Retarget the first 300 frames of real capture `name` onto `embodiment` (defaults, proprioception, age 24
    months) and check position MAE (mm), orientation MAE (°) and the mean residual above the fit floor (mm) stay
    under `bounds`. A missing capture goes through the skip-or-fail helper (a failure in CI)."""
    from egosim.pipeline import run_retarget
    from egosim.testing.services import unavailable

    capture = next(c for c in CAPTURES if c.name == name)
    if not capture.available():
        unavailable(f"{capture.path} not found under ../shared/data (set EGOSIM_SHARED)")
    session = capture.load().slice(0, 300)
    report = run_retarget(session, embodiment, out, modalities=["proprioception"], age_months=24.0)
    position, orientation, above_floor = bounds
    assert report["mae_position_mm"] < position, report["per_keypoint_mae_mm"]
    assert report["mae_orientation_deg"] < orientation
    assert report["fit_floor"]["above_floor_mm"] < above_floor
