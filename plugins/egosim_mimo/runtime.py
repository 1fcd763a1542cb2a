"""The `mimo` embodiment: build the infant from the calibration, retarget by IK, replay the senses."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from functools import partial
from typing import Any

import numpy as np
from egosim.calibration import BodyCalibration, frames_needed
from egosim.errors import InputError
from egosim.keypoints import BODY_25
from egosim.plugin import BodyMap, Embodiment, Motion, Progress, Retargeted, StreamSink, no_progress
from egosim.spectrum import AUTO, NoiseEstimate, noise_cutoff_hz
from scipy.signal import butter, sosfiltfilt

from egosim_mimo.contacts import ContactResolver
from egosim_mimo.filtering import CONFIDENCE_POWER, smooth_targets
from egosim_mimo.ik import KeypointIK, solve_sequence
from egosim_mimo.manifest import MANIFEST
from egosim_mimo.model import build_model

#: `resolve_contacts`: overlap left between body parts (0.3 mm: a light touch, ≈ 0.01 N through the soft skin).
CONTACT_OVERLAP_M = 3e-4
#: A frame is flagged when its IK residual exceeds this (mm) or more than this many joints sit at a limit.
FLAG_RESIDUAL_MM = 15.0
FLAG_LIMIT_JOINTS = 6
#: A Neck keypoint closer than this (m) to the shoulder midpoint is taken to be that midpoint.
NECK_TOLERANCE_M = 0.003


def _cutoff(option: Any, noise: NoiseEstimate) -> float:
    """A smoothing option's cutoff in Hz (0 = off): the number given, or for "auto" the session's own."""
    if option == AUTO:
        return noise.cutoff_hz or 0.0
    return float(option)


def _lowpass(x: np.ndarray, fps: float, cutoff_hz: float) -> np.ndarray:
    if cutoff_hz <= 0 or cutoff_hz >= 0.5 * fps or len(x) < 16:
        return x
    return sosfiltfilt(butter(4, cutoff_hz, fs=fps, output="sos"), x, axis=0)


def smooth_trajectory(
    hinges: np.ndarray, roots: np.ndarray, fps: float, cutoff_hz: float
) -> tuple[np.ndarray, np.ndarray]:
    """Zero-phase low-pass of joint angles and root pose (quaternions kept on one hemisphere, renormalised)."""
    roots = roots.copy()
    for t in range(1, len(roots)):
        if roots[t, 3:] @ roots[t - 1, 3:] < 0:
            roots[t, 3:] *= -1
    hinges = _lowpass(hinges, fps, cutoff_hz)
    roots = _lowpass(roots, fps, cutoff_hz)
    roots[:, 3:] /= np.linalg.norm(roots[:, 3:], axis=1, keepdims=True)
    return hinges, roots


def neck_above_shoulders(positions: np.ndarray, valid: np.ndarray, trunk_length: float) -> float:
    """How far this tracker's Neck keypoint sits above the shoulder midpoint, along the trunk (median over
    frames; 0 when it is within NECK_TOLERANCE_M or cannot be measured), clamped to a plausible range."""
    i = {n: BODY_25.index(n) for n in ("Neck", "RShoulder", "LShoulder", "MidHip")}
    ok = valid[:, list(i.values())].all(axis=1)
    if ok.sum() < frames_needed(len(positions)):  # as for the bones: one frame is enough for a one-frame session
        return 0.0
    p = positions[ok]
    mid = (p[:, i["RShoulder"]] + p[:, i["LShoulder"]]) / 2
    axis = mid - p[:, i["MidHip"]]
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    lift = float(np.median(np.sum((p[:, i["Neck"]] - mid) * axis, axis=1)))
    if abs(lift) < NECK_TOLERANCE_M:
        return 0.0
    return float(np.clip(lift, -0.1 * trunk_length, 0.4 * trunk_length))


class MimoEmbodiment(Embodiment):
    """MIMo-like infant resized to the calibration (MIMo's 46 DoF, 53 with the extended joint set, + free root)."""

    manifest = MANIFEST

    def __init__(self, calibration: BodyCalibration, options: Mapping[str, Any] | None = None) -> None:
        super().__init__(calibration, options)  # options checked against the manifest's declarations
        self.neck_lift = 0.0
        self.body = build_model(calibration, joint_set=self.options["joint_set"], body_mass_kg=self.options["body_mass_kg"])
        self.model = self.body.compile()

    def _ik(self) -> KeypointIK:
        o = self.options
        return KeypointIK(
            self.model,
            self.body,
            posture_weight=float(o["posture_weight"]),
            smoothness_weight=float(o["smoothness_weight"]),
            tolerance=float(o["tolerance_mm"]) / 1000.0,
            max_iterations=int(o["max_iterations"]),
        )

    def retarget(self, motion: Motion, progress: Progress = no_progress) -> Retargeted:
        o = self.options
        positions = np.full((len(motion.positions), len(BODY_25), 3), np.nan)
        confidence = np.zeros(positions.shape[:2])
        for k, name in enumerate(motion.names):  # any keypoint order; names we do not know are ignored
            if name in BODY_25:
                positions[:, BODY_25.index(name)] = motion.positions[:, k]
                confidence[:, BODY_25.index(name)] = motion.confidence[:, k]
        valid = np.isfinite(positions).all(axis=-1) & (confidence > motion.min_confidence)
        if not (valid.sum(axis=1) >= 3).any():
            raise InputError("no frame has 3 or more usable keypoints; check the input's confidences and names")
        fps = float(motion.fps)
        lift = neck_above_shoulders(positions, valid, self.calibration.trunk_length)
        if lift != self.neck_lift:  # this tracker's Neck is not the shoulder midpoint: move the site
            self.neck_lift = lift
            self.body = build_model(
                self.calibration, neck_above_shoulders=lift, joint_set=o["joint_set"], body_mass_kg=o["body_mass_kg"]
            )
            self.model = self.body.compile()
        # detector confidence scales each keypoint's weight in the target smoother and its pull in the IK: an
        # uncertain detection is usually a worse one
        power = CONFIDENCE_POWER if o["confidence_weighting"] else 0.0
        noise = noise_cutoff_hz(positions, valid, fps)
        target_hz, joint_hz = (_cutoff(o[key], noise) for key in ("target_smoothing_hz", "smoothing_hz"))
        targets = smooth_targets(positions, valid, confidence, fps, target_hz, power)
        ik = self._ik()
        started = time.perf_counter()
        weights = np.where(valid, confidence, 0.0) if o["confidence_weighting"] else None
        out = solve_sequence(ik, targets, valid, progress=progress, weights=weights)
        ik_seconds = time.perf_counter() - started
        hinges, roots = smooth_trajectory(out["hinges"], out["roots"], fps, joint_hz)
        lower, upper = self.model.jnt_range[ik.hinge_ids].T
        hinges = np.clip(hinges, lower, upper)
        sites = np.empty_like(out["sites"])
        resolver = ContactResolver(ik, allowed_overlap=CONTACT_OVERLAP_M) if o["resolve_contacts"] else None
        contact = {"frames_resolved": 0, "max_overlap_before_mm": 0.0, "max_overlap_after_mm": 0.0}
        carry = np.zeros(len(ik.ind_names))
        for t in range(len(hinges)):
            ik.set_state(roots[t, :3], roots[t, 3:], hinges[t])
            if resolver is not None:
                # physically consistent mode: limbs give way where the keypoints drive them into the body
                # (the previous frame's correction carries over, fading, so a limb stays on its side)
                before = max((ov.depth for ov in resolver.overlaps()), default=0.0)
                free = ik.q.copy()
                ik.q = np.clip(free + 0.9 * carry, ik.lower, ik.upper)
                resolver.resolve()
                after = max((ov.depth for ov in resolver.overlaps()), default=0.0)
                if after > 2 * CONTACT_OVERLAP_M:
                    # the carried correction can wedge a limb; resolve again from the uncorrected pose
                    carried = ik.q.copy()
                    ik.q = free.copy()
                    resolver.resolve()
                    retry = max((ov.depth for ov in resolver.overlaps()), default=0.0)
                    if retry < after:
                        after = retry
                    else:
                        ik.q = carried
                carry = ik.q - free
                hinges[t] = ik.hinge_angles()
                contact["frames_resolved"] += int(before > CONTACT_OVERLAP_M)
                contact["max_overlap_before_mm"] = max(contact["max_overlap_before_mm"], before * 1000)
                contact["max_overlap_after_mm"] = max(contact["max_overlap_after_mm"], after * 1000)
            sites[t] = ik.sites()
        fit = np.linalg.norm(sites - positions, axis=-1)[valid] * 1000
        hits = ((hinges - lower < 0.035) | (upper - hinges < 0.035)).sum(axis=1)
        flagged = (out["residual"] * 1000 > FLAG_RESIDUAL_MM) | (hits > FLAG_LIMIT_JOINTS)
        details = {
            "model": {
                "dof": int(self.model.nv),
                "independent_joints": len(ik.ind_names),
                "hinges": len(ik.hinge_names),
                "mass_kg": round(float(self.model.body_subtreemass[1]), 4),
                # where the mass comes from (#22): the option, or the WHO median weight for age × size factor³
                "mass_source": "body_mass_kg" if self.options["body_mass_kg"] is not None else "WHO median for age",
                "age_months": float(self.calibration.age_months),
                "neck_above_shoulders_m": round(self.neck_lift, 5),
            },
            "ik": {
                "seconds": round(ik_seconds, 4),
                "frames_per_second": round(len(hinges) / max(ik_seconds, 1e-9), 1),
                "iterations_mean": round(float(out["iterations"].mean()), 3),
                "iterations_max": int(out["iterations"].max()),
                "converged_fraction": round(float(out["converged"].mean()), 4),
                "fit_rms_mm_before_smoothing": round(float(np.sqrt(np.nanmean(out["residual"] ** 2)) * 1000), 4),
                "fit_mean_mm": round(float(fit.mean()), 4) if fit.size else None,
                "smoothing_hz": round(joint_hz, 3),
                "target_smoothing_hz": round(target_hz, 3),
            },
            "noise": {
                "cutoff_hz": None if noise.cutoff_hz is None else round(noise.cutoff_hz, 3),
                "noise_mm": round(noise.noise_mm, 4) if np.isfinite(noise.noise_mm) else None,
                "keypoints": noise.keypoints,
            },
            "flagged_frames": int(flagged.sum()),
            "timings": {"ik": round(ik_seconds, 4)},  # parts of the report's "retarget" step
            **({"contacts": {k: round(v, 4) for k, v in contact.items()}} if resolver is not None else {}),
        }
        return Retargeted(
            keypoints=sites,
            joint_names=list(ik.hinge_names),
            joint_positions=hinges,
            root_poses=roots,
            limit_hits=hits.astype(np.int32),
            details=details,
            state={"timestamps": np.asarray(motion.timestamps, dtype=float), "fps": fps, "flagged": flagged},
        )

    def body_map(self) -> BodyMap:
        from egosim_mimo.bodymap import mimo_body_map

        return mimo_body_map(self.model)

    def scene(self, retargeted: Retargeted) -> list[dict[str, Any]]:
        """The body's capsules, boxes and spheres in their bodies' /tf frames (``/scene/body``)."""
        from egosim.scene import mujoco_entities

        return mujoco_entities(self.model)

    def replay(
        self,
        retargeted: Retargeted,
        modalities: Sequence[str],
        sink: StreamSink,
        progress: Progress = no_progress,
    ) -> dict[str, Any]:
        from egosim.plausibility import still_frames

        from egosim_mimo.replay import Replayer

        qpos_hint = np.tile(self.model.qpos0, (len(retargeted.joint_positions), 1))
        qpos_hint[:, 0:7] = retargeted.root_poses
        qpos_hint[:, 7:] = retargeted.joint_positions  # joint_names are in model order
        build = partial(
            build_model, self.calibration, neck_above_shoulders=self.neck_lift, joint_set=self.options["joint_set"],
            body_mass_kg=self.options["body_mass_kg"],
        )  # fmt: skip
        timestamps = np.asarray(retargeted.state["timestamps"], dtype=float)
        fps = float(retargeted.state.get("fps", 30.0))
        if len(timestamps) > 1:
            fps = 1.0 / float(np.median(np.diff(timestamps)))
        still = still_frames(retargeted.keypoints, BODY_25, fps)
        replayer = Replayer(self.body, build, self.options, qpos_hint, fps, still)
        try:
            return replayer.run(retargeted, modalities, sink, progress)
        finally:
            replayer.close()  # a cancelled job (an exception from `progress`) must not keep its GL context
