"""The `emfant` runtime: IK with couplings and ROM, 1 kHz PD-tracked forward dynamics, then sensory streams."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import mujoco
import numpy as np
from egosim.calibration import BodyCalibration
from egosim.errors import InputError
from egosim.keypoints import BODY_25
from egosim.plausibility import still_frames
from egosim.plugin import BodyMap, Embodiment, Motion, Progress, Retargeted, StreamSink, no_progress
from egosim.spectrum import AUTO, noise_cutoff_hz
from egosim.support import CRIB_MATTRESS
from egosim.world import World, body_yaw, mjcf_fragments, place_world

from egosim_emfant.annotation import body_map as emfant_body_map
from egosim_emfant.demo_motion import lowest_point
from egosim_emfant.ik import MIN_KEYPOINTS, KeypointIK
from egosim_emfant.manifest import MANIFEST
from egosim_emfant.mattress import HALF_SIZE_M, RestedReference, contact_parameters, max_tilt_deg, rest_reference
from egosim_emfant.mjcf import HIDDEN_GROUP, WORLD_GROUP, MattressGeom
from egosim_emfant.model import InfantModel, build_model
from egosim_emfant.registration import apply_offsets, capped_sum, shoulder_drop, site_offsets
from egosim_emfant.separation import separate_body_parts
from egosim_emfant.streams import write_streams
from egosim_emfant.tracking import ROOT_ASSIST, PDTracker, Recording, smooth_reference
from egosim_emfant.tracking_engine import ENGINE_ROOT_ASSIST, EngineTracker

TRACKERS = ("engine", "python")
#: The back of a supine infant: what rests on the mattress in root_assist "floor".
BACK_BODIES = ("pelvis", "abdomen", "thorax", "head")
#: The mattress surface sits this far above the back's lowest reference point, so that the soft contact carries
#: the weight near the reference pose instead of only after the body has sunk (measured: 2 mm took the synthetic
#: session's floor-mode MAE from 7.4 to 6.6 mm over 10 s at a 0.5 body-weight bound).
MATTRESS_PRELOAD_M = 0.002

#: The bound on the root's helping hand per axis (body weights) where `root_limit_body_weights` is null: with
#: "contact" the mattress carries the body and the hand only steers (mean ≤ 0.1 body weight, #22); "floor"
#: keeps its earlier bound.
ROOT_LIMIT_BW = {"contact": 0.05, "floor": 0.5}

#: Landmark registration passes (`_register`): the first finds 11 of bvh-freebvh's 17 mm Neck offset.
REGISTRATION_ROUNDS = 2

#: A hinge within this margin of a limit counts as a limit hit (quality flag), as in MIMo's proprioception.
LIMIT_MARGIN_RAD = np.radians(2.0)


class EmfantEmbodiment(Embodiment):
    manifest = MANIFEST

    def __init__(self, calibration: BodyCalibration, options: Mapping[str, Any] | None = None) -> None:
        super().__init__(calibration, options)  # each option checked against the manifest's declarations
        o = self.options
        allowed = (*(ENGINE_ROOT_ASSIST if o["tracker"] == "engine" else ROOT_ASSIST), AUTO)
        if o["root_assist"] not in allowed:  # the one combination the declarations cannot say
            raise InputError(
                f"option root_assist must be one of {list(allowed)} with tracker {o['tracker']!r}, got {o['root_assist']!r}"
            )
        self.rhythms = o["rhythms"]
        self.kinematic: InfantModel = build_model(calibration, muscles=False, rhythms=self.rhythms)
        self._base_ranges = self.kinematic.lengthranges

    # -- retargeting ---------------------------------------------------------------------------------------
    def retarget(self, motion: Motion, progress: Progress = no_progress) -> Retargeted:
        o = self.options
        pos = np.asarray(motion.positions, dtype=np.float64)
        conf = np.asarray(motion.confidence, dtype=np.float64)
        weights = np.where(np.isfinite(pos).all(axis=-1) & (conf > motion.min_confidence), np.maximum(conf, 1e-3), 0.0)
        if not ((weights > 0).sum(axis=1) >= MIN_KEYPOINTS).any():
            raise InputError(
                f"no frame has {MIN_KEYPOINTS} or more usable keypoints; check the input or lower --min-confidence"
            )
        t0 = time.perf_counter()
        drop, offsets = 0.0, {}
        if o["register_landmarks"]:
            drop, offsets = self._register(pos, weights)
        ik = KeypointIK(self.kinematic).solve(pos, weights, iterations=int(o["max_iterations"]),
                                              progress=lambda f, msg="": progress(0.3 * f, msg))  # fmt: skip
        ik_seconds = time.perf_counter() - t0
        engine = o["tracker"] == "engine"
        cutoff = o["smoothing_hz"]
        if cutoff == AUTO:
            cutoff = noise_cutoff_hz(pos, weights > 0, float(motion.fps)).cutoff_hz
        reference = smooth_reference(ik.qpos, motion.fps, cutoff)
        km = self.kinematic
        reference[:, km.qpos_adr] = km.coupled_hinges(np.clip(reference[:, km.qpos_adr], *km.hinge_ranges().T))
        assist = o["root_assist"]
        if assist == AUTO:  # a lying body rests on its mattress; a standing or held one keeps the hand
            assist = "contact" if engine and lying_fraction(reference) >= 0.5 else "residual"
        t_sep = time.perf_counter()
        separation = (separate_body_parts(km, reference, float(motion.fps), keypoints=(weights > 0).any(axis=0))
                      if o["separate_body_parts"] else None)  # fmt: skip
        if separation is not None:
            reference = separation.qpos
        t_rest = time.perf_counter()
        floor = o["floor_height_m"]
        mattress, rested = None, None
        if engine and assist == "contact" and floor is None:
            # the mattress from the data and a reference that rests on it (mattress.py); the floor under it.
            # A given floor_height_m is a rigid floor there instead (a standing body, a table top)
            rested = rest_reference(km, reference, float(motion.fps))
            reference = rested.qpos
            centre = tuple(float(v) for v in np.median(reference[:, :2], axis=0))
            contact = contact_parameters(rested.depth_m)
            mattress = MattressGeom(rested.top, CRIB_MATTRESS.thickness_m, centre, HALF_SIZE_M, contact)
            floor = rested.top - CRIB_MATTRESS.thickness_m
        elif floor is None:
            floor = self._auto_floor(ik.qpos)
        t_built = time.perf_counter()
        world = self._world(reference, mattress.top_z if mattress is not None else float(floor))
        sim = build_model(self.calibration, muscles=bool(o["muscles"]), floor_z=float(floor),
                          lengthranges=self.kinematic.lengthranges, shoulder_drop=drop, pd_actuators=engine,
                          rhythms=self.rhythms, mattress=mattress,
                          world=mjcf_fragments(world, group=WORLD_GROUP))  # fmt: skip
        apply_offsets(sim, offsets)
        rate = float(o["output_rate_hz"] or motion.fps)
        rate = min(rate, 1000.0)
        gains = (float(o["pd_frequency_hz"]), float(o["pd_damping_ratio"]), assist)
        log_contacts = int(o["skin_sensors"]) > 0
        limit = o["root_limit_body_weights"]
        limit = float(ROOT_LIMIT_BW.get(assist, 0.5) if limit is None else limit)
        if engine:
            steps = max(1, int(round(1.0 / (float(o["control_rate_hz"]) * sim.model.opt.timestep))))
            tracker = EngineTracker(sim, *gains, log_contacts=log_contacts, control_steps=steps,
                                    root_limit_body_weights=limit,
                                    root_lever_m=float(self.calibration.trunk_length))  # fmt: skip
        else:
            tracker = PDTracker(sim, *gains, log_contacts=log_contacts)
        t1 = time.perf_counter()
        support = self._back_heights(reference) if engine and assist == "floor" else None
        run_progress = lambda f, msg="": progress(0.3 + 0.7 * f, msg)  # noqa: E731
        if engine:
            rec = tracker.run(np.asarray(motion.timestamps), reference, rate, run_progress, support_z=support)
        else:
            rec = tracker.run(np.asarray(motion.timestamps), reference, rate, run_progress)
        dyn_seconds = time.perf_counter() - t1
        hinges = rec.frame_qpos[:, sim.qpos_adr]
        ranges = sim.hinge_ranges()
        limit_hits = ((hinges - ranges[:, 0] < LIMIT_MARGIN_RAD) | (ranges[:, 1] - hinges < LIMIT_MARGIN_RAD)).sum(1)
        ik_err = _keypoint_mae_mm(self.kinematic, ik.qpos, pos, weights)
        details = {
            "segments": len(sim.segment_names),
            "dof": len(sim.joint_names),
            "muscle_tendon_units": int(sim.model.ntendon),
            "muscle_actuators": sim.n_muscles,
            "couplings": int(sim.model.neq),
            "body_mass_kg": round(float(sim.model.body_mass.sum()), 4),
            "ik_seconds": round(ik_seconds, 3),
            "ik_residual_mm": _round(np.nanmean(ik.residual_mm)),
            "ik_keypoint_mae_mm": _round(ik_err),
            "dynamics_seconds": round(dyn_seconds, 3),
            # parts of the report's "retarget" step
            "timings": {
                "ik": round(ik_seconds, 4),
                "reference": round(t_sep - t0 - ik_seconds, 4),  # low-pass, limits, couplings
                "body_part_separation": round(t_rest - t_sep, 4),
                "mattress": round(t_built - t_rest, 4),  # placement and rest (root_assist "contact")
                "sim_build": round(t1 - t_built, 4),
                "dynamics": round(dyn_seconds, 4),
            },
            "sim_steps": rec.steps,
            "sim_timestep_s": float(sim.model.opt.timestep),
            "sim_x_real_time": _round(rec.sim_seconds / max(dyn_seconds, 1e-9)),
            "tracking_rms_deg": _round(rec.tracking_rms_deg),
            "tracking_max_deg": _round(rec.tracking_max_deg),
            "root_tracking_error_mm": _round(rec.root_error_mm),
            "root_assist": assist,
            "root_residual_body_weights": _round(rec.root_residual_body_weights),
            "tracker": o["tracker"],
            "pd_gains": {"kp_per_s2": round(tracker.kp, 1), "kd_per_s": round(tracker.kd, 2)},
            "floor_height_m": round(float(floor), 5),
            "world": world.summary(),
            "shoulder_drop_m": round(drop, 4),
            "registered_sites_mm": {k: round(float(np.linalg.norm(v)) * 1000, 2) for k, v in offsets.items()},
            "output_rate_hz": rate,
            "stable": rec.stable,
        }
        if engine:
            details["control_rate_hz"] = round(1.0 / (tracker.control_steps * sim.model.opt.timestep), 2)
            details.update({k: _round(v) for k, v in tracker.root_stats.items()})
            if assist in ("contact", "floor"):
                details["root_limit_body_weights"] = limit
            if assist == "floor":
                details["mattress_travel_mm"] = _round(1000.0 * float(np.ptp(np.percentile(support, [5, 95]))))
            if rested is not None:
                details["mattress"] = _mattress_details(rested, mattress)
        if separation is not None:
            details["body_part_separation"] = {
                "frames": separation.frames,
                "deepest_overlap_mm": {"before": _round(separation.deepest_before_m * 1000, 2),
                                       "after": _round(separation.deepest_after_m * 1000, 2)},
                "max_hinge_change_deg": _round(float(np.degrees(separation.max_change_rad)), 2),
            }  # fmt: skip
        if not rec.stable:
            details["unstable_after_s"] = round(rec.sim_seconds, 3)
        joint_positions = hinges
        return Retargeted(
            keypoints=rec.frame_keypoints.copy(),
            joint_names=list(sim.joint_names),
            joint_positions=joint_positions,
            root_poses=rec.frame_qpos[:, :7].copy(),
            limit_hits=limit_hits,
            details=details,
            state={
                "sim": sim,
                "recording": rec,
                "timestamps": np.asarray(motion.timestamps, dtype=np.float64),
                "fps": float(motion.fps),
                "ik_qpos": ik.qpos,
                "reference": reference,  # what the dynamics tracked (smoothed, rested on the mattress)
                "shoulder_drop": drop,
                "site_offsets": offsets,
            },
        )

    def _register(self, pos: np.ndarray, weights: np.ndarray) -> tuple[float, dict[str, np.ndarray]]:
        """Shoulder height from the data, then face/foot sites from a first IK pass over ≤ 300 frames."""
        drop = shoulder_drop(pos, weights, self.calibration.trunk_length)
        if abs(drop) <= 0.002:
            drop = 0.0
        # a fresh body every time, so a second retarget does not stack offsets (length ranges change with the drop)
        self.kinematic = build_model(self.calibration, muscles=False, shoulder_drop=drop, rhythms=self.rhythms,
                                     lengthranges=self._base_ranges if drop == 0.0 else None)  # fmt: skip
        stride = max(1, len(pos) // 300)
        offsets: dict[str, np.ndarray] = {}
        for _ in range(REGISTRATION_ROUNDS):  # each pass's compromise hides part of an offset: refit, add what is left
            first = KeypointIK(self.kinematic).solve(pos[::stride], weights[::stride], iterations=8)
            more = site_offsets(self.kinematic, first.qpos, pos[::stride], weights[::stride],
                                size_factor=self.calibration.size_factor)  # fmt: skip
            total = capped_sum(offsets, more, self.calibration.size_factor)
            apply_offsets(self.kinematic, {k: v - offsets.get(k, 0.0) for k, v in total.items()})
            offsets = total
        return drop, offsets

    def _back_heights(self, qpos: np.ndarray) -> np.ndarray:
        """Per frame, the lowest point of the back (trunk and head) in the reference: where the mattress goes."""
        m = self.kinematic.model
        d = mujoco.MjData(m)
        back = {m.body(b).id for b in BACK_BODIES}
        out = np.empty(len(qpos))
        for i, q in enumerate(qpos):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            out[i] = lowest_point(m, d, back)
        return out + MATTRESS_PRELOAD_M

    def _world(self, qpos: np.ndarray, top: float) -> World:
        """The world the eyes see (egosim.world, option `world`), on the support's top around the root's path,
        the mobile above the highest the head gets (every 10th frame of the reference)."""
        km = self.kinematic
        m, d = km.model, mujoco.MjData(km.model)
        pelvis, head = m.body("pelvis").id, m.body("head").id
        frames = range(0, len(qpos), 10)
        hips, heads = np.zeros((len(frames), 3)), np.zeros((len(frames), 3))
        for i, t in enumerate(frames):
            d.qpos[:] = qpos[t]
            mujoco.mj_kinematics(m, d)
            hips[i], heads[i] = d.xpos[pelvis], d.xpos[head]
        head_top = float(heads[:, 2].max()) + 0.1 if len(heads) else None  # the head's centre + ~its radius
        return place_world(str(self.options["world"]), top, qpos[:, :2], head_top_z=head_top,
                           yaw_rad=body_yaw(hips, heads))  # fmt: skip

    def _auto_floor(self, qpos: np.ndarray) -> float:
        """1 mm below the lowest body point over the IK trajectory: the body may rest on it but never starts in it."""
        m = self.kinematic.model
        d = mujoco.MjData(m)
        low = np.inf
        for q in qpos:
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            low = min(low, lowest_point(m, d))
        return float(low - 0.001)

    # -- annotation ---------------------------------------------------------------------------------------------
    def body_map(self) -> BodyMap:
        """The 17 segments cut into TinyTouch's locations at this infant's own lengths (`annotation.body_map`)."""
        return emfant_body_map(self.kinematic.layout)

    # -- replay -----------------------------------------------------------------------------------------------
    def replay(
        self, retargeted: Retargeted, modalities: Sequence[str], sink: StreamSink, progress: Progress = no_progress
    ) -> dict[str, Any]:
        state = retargeted.state
        details = write_streams(state["sim"], state["recording"], float(state["timestamps"][0]), modalities, sink,
                                self.options, progress)  # fmt: skip
        details["plausibility"] = _plausibility(state["sim"], state["recording"], float(state["fps"]))
        return details

    def scene(self, retargeted: Retargeted) -> list[dict[str, Any]]:
        """The 17 segments' geometry (and the mattress) in their /tf frames (``/scene/body``)."""
        from egosim.scene import mujoco_entities

        sim = retargeted.state["sim"]
        return mujoco_entities(sim.model, set(sim.segment_names), groups=(0, 1, HIDDEN_GROUP))  # not the world


#: The trunk lies where its long axis is within this angle of the horizontal.
LYING_WITHIN_DEG = 45.0


def lying_fraction(qpos: np.ndarray) -> float:
    """Fraction of frames whose pelvis long axis (body z, up the spine) is within LYING_WITHIN_DEG of the
    horizontal: supine, prone or on the side, not standing, sitting up or held upright."""
    w, x, y, z = np.asarray(qpos)[:, 3:7].T
    up = 1.0 - 2.0 * (x * x + y * y)  # world z component of the body z axis
    return float(np.mean(np.abs(up) < np.sin(np.radians(LYING_WITHIN_DEG))))


def _mattress_details(rested: RestedReference, geom: MattressGeom) -> dict[str, Any]:
    """Where the mattress went and how much the reference had to move to rest on it."""
    dz = np.abs(rested.corrections[:, 0]) * 1000
    return {
        "top_m": round(rested.top, 5),
        "placement": rested.method,
        "solref": geom.contact["solref"],
        "rest_height_change_mm": {"median": _round(float(np.median(dz)), 2), "max": _round(float(dz.max()), 2)},
        "rest_max_tilt_deg": _round(max_tilt_deg(rested), 2),
        "frames_on_mattress": int(rested.on_mattress.sum()),
        "rest_depth_mm": _round(rested.depth_m * 1000, 2),
    }


def _plausibility(sim: InfantModel, rec: Recording, fps: float) -> dict[str, float | None]:
    """CONTRACT §13's quantities the simulation has: the helper force on the root, the largest frame-to-frame
    muscle-length change, and from the logged solver contacts the support and self-contact forces."""
    m = sim.model
    weight = float(m.body_subtreemass[0]) * -float(m.opt.gravity[2])
    out: dict[str, float | None] = {"helper_force_bw": _round(rec.root_residual_body_weights)}
    if len(rec.tendon_length) > 1:
        out["muscle_length_jump_mm"] = _round(float(np.abs(np.diff(rec.tendon_length, axis=0)).max()) * 1000)
    if rec.contacts:
        support, touch = np.zeros(len(rec.contacts)), np.zeros(len(rec.contacts))
        for i, c in enumerate(rec.contacts):
            if not len(c):
                continue
            b1, b2 = m.geom_bodyid[c[:, 0].astype(int)], m.geom_bodyid[c[:, 1].astype(int)]
            # the surroundings: the floor, the static mattress (world body) and the mocap mattress of "floor"
            env1, env2 = (b1 == 0) | (m.body_mocapid[b1] >= 0), (b2 == 0) | (m.body_mocapid[b2] >= 0)
            ground = env1 | env2
            up = np.where(env1, c[:, 7], -c[:, 7])  # the normal (geom1 → geom2) z: force on the body
            support[i] = float(np.sum(c[ground, 9] * up[ground]))
            touch[i] = float(np.sum(c[~ground, 9]))
        frame = np.clip(np.round(rec.out_times * fps).astype(int), 0, len(rec.frame_keypoints) - 1)
        still = still_frames(rec.frame_keypoints, BODY_25, fps)[frame]
        out["support_fraction"] = _round(float(np.median(support[still])) / weight) if still.any() else None
        out["max_self_touch_force_bw"] = _round(float(touch.max()) / weight)
    return out


def _round(value: float, digits: int = 4) -> float | None:
    value = float(value)
    return round(value, digits) if np.isfinite(value) else None


def _keypoint_mae_mm(im: InfantModel, qpos: np.ndarray, targets: np.ndarray, weights: np.ndarray) -> float:
    m = im.model
    d = mujoco.MjData(m)
    errs = []
    for q, p, w in zip(qpos, targets, weights):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        ok = w > 0
        errs.append(np.linalg.norm(d.site_xpos[im.keypoint_site][ok] - p[ok], axis=1))
    flat = np.concatenate(errs) if errs else np.zeros(0)
    return float(flat.mean() * 1000.0) if flat.size else float("nan")
