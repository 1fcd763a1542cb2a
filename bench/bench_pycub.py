"""Benchmark of the pycub plugin: accuracy and speed of geometric retargeting vs PyBullet's own IK, replay speed.

    .venv/bin/python bench/bench_pycub.py [--frames N] [--replay-frames N] [--json OUT]

Datasets: the bundled synthetic infant session (service/egosim/samples/synthetic_infant.npz, noisy input) and the
Pose2Sim demo TRC (../shared/data/pose2sim_demo, real adult, read with egosim.io.read_input). Accuracy is
CONTRACT §4 (`egosim.metrics.evaluate(..., scale_to_reference=True)`). The baseline is PyBullet's
`calculateInverseKinematics2` on the same robot, same root pose (the analytic pelvis frame) and the same
hip-to-neck-scaled targets (wrists, elbows, knees, ankles, eyes), warm-started from the previous frame, in the same
process. Results: docs/benchmarks/pycub.md.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from egosim.calibration import calibrate
from egosim.keypoints import INDEX
from egosim.metrics import evaluate
from egosim.plugin import Motion
from egosim.session import Session, load_session
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("EGOSIM_SHARED", ROOT.parent / "shared"))
SYNTHETIC = ROOT / "service" / "egosim" / "samples" / "synthetic_infant.npz"
POSE2SIM = (
    SHARED / "data/pose2sim_demo/S00_Demo_Session/S00_P00_SingleParticipant/S00_P00_T01_BalancingTrial/pose-3d"
    / "S00_P00_T01_BalancingTrial_0-100_filt_butterworth.trc"
)  # fmt: skip
#: BODY_25 keypoint -> PyBullet link whose origin sits on (or next to) the same joint centre
IK_LINKS = {
    "LWrist": "l_wrist_1", "RWrist": "r_wrist_1", "LElbow": "l_elbow_1", "RElbow": "r_elbow_1",
    "LKnee": "l_lower_leg", "RKnee": "r_lower_leg", "LAnkle": "l_ankle_1", "RAnkle": "r_ankle_1",
    "LEye": "l_eye", "REye": "r_eye",
}  # fmt: skip


def load_datasets(max_frames: int | None) -> dict[str, Session]:
    from egosim.io import read_input

    out: dict[str, Session] = {}
    if SYNTHETIC.exists():
        out["synthetic_infant"] = load_session(SYNTHETIC).slice(0, max_frames)
    else:
        print(f"skip synthetic infant: {SYNTHETIC} not found")
    if POSE2SIM.exists():
        demo = read_input(POSE2SIM)
        out["pose2sim_demo"] = demo  # read_input derives BODY_25's Neck from the shoulders (CONTRACT §2)
    else:
        print(f"skip pose2sim demo: {POSE2SIM} not found")
    return out


def accuracy(session: Session, keypoints: np.ndarray, joints: np.ndarray, kin) -> dict:
    acc = evaluate(session.positions, keypoints, reference_confidence=session.confidence, scale_to_reference=True)
    lo, hi = kin.joints.lower, kin.joints.upper
    return {
        "mae_position_mm": round(acc.mae_position_mm, 2),
        "mae_orientation_deg": round(acc.mae_orientation_deg, 3),
        "mae_velocity_deg_per_step": round(acc.mae_velocity_deg_per_step, 3),
        "position_scale": round(acc.position_scale, 4),
        "joint_values_outside_limits": int(np.sum((joints < lo - 1e-9) | (joints > hi + 1e-9))),
        "per_keypoint_mae_mm": {k: round(v, 1) for k, v in acc.per_keypoint_mae_mm.items()},
    }


def run_ours(session: Session, options: dict | None = None) -> tuple[dict, object, object]:
    from egosim_pycub.runtime import PyCubEmbodiment

    body = PyCubEmbodiment(calibrate(session), options or {})
    motion = Motion(session.positions, session.confidence, session.timestamps, session.fps, session.names)
    t0 = time.perf_counter()
    r = body.retarget(motion)
    seconds = time.perf_counter() - t0
    result = accuracy(session, r.keypoints, r.joint_positions, body.kin)
    result.update({
        "frames": session.n_frames, "retarget_seconds": round(seconds, 2),
        "frames_per_second": round(session.n_frames / seconds, 1),
        "frames_with_limit_hits": r.details["frames_with_limit_hits"],
    })  # fmt: skip
    return result, r, body


#: segments whose length ratio (input / hip-to-neck-scaled robot) shows where proportions differ
SEGMENTS = {
    "hip width": ("LHip", "RHip"), "shoulder width": ("LShoulder", "RShoulder"),
    "MidHip-Neck (trunk)": ("MidHip", "Neck"), "upper arm": ("RShoulder", "RElbow"),
    "forearm": ("RElbow", "RWrist"), "thigh": ("RHip", "RKnee"), "shank": ("RKnee", "RAnkle"),
    "heel-big toe": ("RHeel", "RBigToe"), "Neck-Nose": ("Neck", "Nose"), "ear width": ("LEar", "REar"),
}  # fmt: skip


def proportions(session: Session, kin, scale: float) -> dict[str, float]:
    """Median input segment length over s × the robot's (1 = same proportions as the iCub)."""
    out = {}
    for label, (a, b) in SEGMENTS.items():
        seg = session.positions[:, INDEX[b]] - session.positions[:, INDEX[a]]
        ok = (session.confidence[:, INDEX[a]] > 0) & (session.confidence[:, INDEX[b]] > 0)
        robot = float(np.linalg.norm(kin.zero_keypoints[b] - kin.zero_keypoints[a]))
        if not ok.any():
            continue
        out[label] = round(float(np.nanmedian(np.linalg.norm(seg[ok], axis=1))) / (scale * robot), 3)
    return out


def run_position_floor(
    session: Session, retargeted, body, limits: bool, restarts: int = 0, every: int = 1, iterations: int = 3000
) -> dict:
    """The best scaled MAE the robot's proportions allow (egosim_pycub.floor): the metric itself minimised per
    frame over root rotation, free root position and joints, inside the URDF limits or with them removed.

    Frames are fitted independently, so `every` > 1 estimates it on every n-th frame (ours is then scored on the
    same frames, as `ours_same_frames_mm`); the velocity MAE of such a subsample means nothing."""
    from egosim_pycub.floor import proportion_floor

    frames = np.arange(0, session.n_frames, every)
    sub = Session(
        positions=session.positions[frames], confidence=session.confidence[frames], fps=session.fps / every,
        names=session.names,
    )  # fmt: skip
    valid = np.isfinite(sub.positions).all(-1) & (sub.confidence > 0)
    rots = Rotation.from_quat(retargeted.root_poses[frames][:, [4, 5, 6, 3]]).as_matrix()
    t0 = time.perf_counter()
    floor = proportion_floor(
        body.kin,
        sub.positions,
        valid,
        retargeted.joint_positions[frames],
        rots,
        limits=limits,
        restarts=restarts,
        max_iterations=iterations,
    )
    seconds = time.perf_counter() - t0
    result = accuracy(sub, floor.keypoints, floor.joints, body.kin)
    if not limits:
        result.pop("joint_values_outside_limits")
    result["frames"] = len(frames)
    result["joint_refinement_iterations"] = floor.iterations
    result["ours_same_frames_mm"] = accuracy(
        sub, retargeted.keypoints[frames], retargeted.joint_positions[frames], body.kin
    )["mae_position_mm"]
    result["frames_per_second"] = round(len(frames) / seconds, 1)
    if floor.restart_gain_mm is not None:
        result["restarts"] = restarts
        result["restart_gain_mm_per_keypoint"] = round(floor.restart_gain_mm, 3)
    return result


def run_pybullet_ik(session: Session, body, null_space: bool) -> dict:
    """PyBullet calculateInverseKinematics2 towards the hip-to-neck-scaled targets, same root as our initialiser.

    With `null_space`, PyBullet gets the joint limits, ranges and rest pose (its null-space IK); without, plain
    damped least squares that ignores limits (then also scored after clipping to the limits)."""
    import pybullet as pb
    from egosim_pycub import data
    from egosim_pycub.analytic import AnalyticSolver
    from egosim_pycub.retarget import hip_neck_scale

    kin = body.kin
    client = pb.connect(pb.DIRECT)
    urdf = data.write_pybullet_urdf(body.files)
    robot = pb.loadURDF(str(urdf), useFixedBase=True, physicsClientId=client)
    link, movable, lower, upper = {}, [], [], []
    for i in range(pb.getNumJoints(robot, physicsClientId=client)):
        info = pb.getJointInfo(robot, i, physicsClientId=client)
        link[info[12].decode()] = i
        if info[2] != pb.JOINT_FIXED:
            movable.append((info[1].decode(), i))
            lower.append(info[8])
            upper.append(info[9])
    order = [name for name, _ in movable]
    body_cols = [order.index(j) for j in kin.joints.names]
    valid = np.isfinite(session.positions).all(-1) & (session.confidence > 0)
    scale, _ = hip_neck_scale(kin, session.positions, valid)
    solver = AnalyticSolver(kin)
    effectors = [link[IK_LINKS[k]] for k in IK_LINKS]
    rest = [0.0] * len(order)
    ranges = [u - lo for lo, u in zip(lower, upper)]
    n = session.n_frames
    joints = np.zeros((n, len(kin.joints.names)))
    rots, poss = np.zeros((n, 3, 3)), np.zeros((n, 3))
    rot_prev, q_prev = np.eye(3), np.zeros(len(order))
    mid_prev = np.zeros(3)
    t_ik = 0.0
    midhip_local = kin.zero_keypoints["MidHip"]
    for t in range(n):
        kp = np.where(valid[t][:, None], session.positions[t], np.nan)
        rot = solver.root_rotation(kp)
        rot = rot_prev if rot is None else rot
        mid = kp[INDEX["MidHip"]]
        if not np.isfinite(mid).all():  # same fallbacks as the plugin: hip midpoint, else the previous frame's
            mid = 0.5 * (kp[INDEX["LHip"]] + kp[INDEX["RHip"]])
        if not np.isfinite(mid).all():
            mid = mid_prev
        mid_prev = mid
        root_pos = mid - rot @ midhip_local
        pb.resetBasePositionAndOrientation(
            robot, root_pos.tolist(), Rotation.from_matrix(rot).as_quat().tolist(), physicsClientId=client
        )
        for (_, jid), value in zip(movable, q_prev):
            pb.resetJointState(robot, jid, float(value), physicsClientId=client)
        ids, targets = [], []
        for name, eff in zip(IK_LINKS, effectors):
            if np.isfinite(kp[INDEX[name]]).all():
                ids.append(eff)
                targets.append((mid + (kp[INDEX[name]] - mid) / scale).tolist())
        t0 = time.perf_counter()
        limits = (
            {"lowerLimits": lower, "upperLimits": upper, "jointRanges": ranges, "restPoses": rest} if null_space else {}
        )
        sol = pb.calculateInverseKinematics2(
            robot, ids, targets, maxNumIterations=50, residualThreshold=1e-4, physicsClientId=client, **limits
        )
        t_ik += time.perf_counter() - t0
        q_prev = np.array(sol)
        joints[t] = q_prev[body_cols]
        rots[t], poss[t], rot_prev = rot, root_pos, rot
    pb.disconnect(client)
    urdf.unlink()
    urdf.parent.rmdir()
    keypoints = kin.trajectory_keypoints(joints, rots, poss)
    result = accuracy(session, keypoints, joints, kin)
    result.update({"frames": n, "ik_seconds": round(t_ik, 2), "frames_per_second": round(n / t_ik, 1)})
    clipped = np.clip(joints, kin.joints.lower, kin.joints.upper)
    result["clipped_to_limits"] = {
        k: v for k, v in accuracy(session, kin.trajectory_keypoints(clipped, rots, poss), clipped, kin).items()
        if k in ("mae_position_mm", "mae_orientation_deg")
    }  # fmt: skip
    return result


#: replay variants timed in one process: "before" = the first version (full visual meshes, every ray of a
#: probed skin part), then what each speed-up brings
REPLAY_VARIANTS = {
    "before": ({"vision_mesh_mm": 0.0}, False),
    "after": ({}, True),
    "after, EGL renderer": ({"vision_renderer": "egl"}, True),
    "after, 10 solver iterations": ({"solver_iterations": 10}, True),
}


def run_replay(body, retargeted, frames: int, modalities: list[str], options: dict, taxel_filter: bool) -> dict:
    from egosim.plugin import Retargeted
    from egosim.streams import McapSink
    from egosim_pycub import skin
    from egosim_pycub.replay import Replayer

    cut = Retargeted(
        keypoints=retargeted.keypoints[:frames], joint_names=retargeted.joint_names,
        joint_positions=retargeted.joint_positions[:frames], root_poses=retargeted.root_poses[:frames],
        limit_hits=retargeted.limit_hits[:frames],
        state={**retargeted.state, "timestamps": retargeted.state["timestamps"][:frames]},
    )  # fmt: skip
    skin.Skin.compute.__defaults__ = (taxel_filter,)  # bench only: the "before" rows cast every ray of a part
    replayer = Replayer(body.files, body.kin, {**body.options, **options})  # loading is not timed
    try:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            with McapSink(Path(tmp) / "streams.mcap") as sink:
                details = replayer.run(cut, modalities, sink, lambda *_: None)
            seconds = time.perf_counter() - t0
    finally:
        replayer.close()
        skin.Skin.compute.__defaults__ = (True,)
    keep = (
        "tracking_error_deg_mean", "touch_frames", "active_taxels_max", "simulation_seconds", "skin_seconds",
        "vision_seconds", "vision_renderer", "vision_renderer_warning", "hand_visible_frames",
    )  # fmt: skip
    return {"frames": frames, "modalities": modalities, "options": options, "taxel_filter": taxel_filter,
            "seconds": round(seconds, 2), "frames_per_second": round(frames / seconds, 1),
            **{k: details[k] for k in keep if k in details}}  # fmt: skip


def replay_suite(body, retargeted, frames: int) -> list[dict]:
    """Each modality set runs "before" and "after" back to back, so load changes hit both alike."""
    frames = min(frames, len(retargeted.joint_positions))
    everything = ["proprioception", "touch", "vision", "vestibular"]
    rows = []
    for modalities in (["proprioception"], ["proprioception", "touch"], everything):
        for label, (options, taxel_filter) in REPLAY_VARIANTS.items():
            if label not in ("before", "after") and modalities != everything:
                continue
            row = {"variant": label, **run_replay(body, retargeted, frames, modalities, options, taxel_filter)}
            print("replay", json.dumps(row), flush=True)
            rows.append(row)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=None, help="limit the synthetic session to its first N frames")
    parser.add_argument("--replay-frames", type=int, default=150)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--datasets", default=None, help="comma-separated dataset names (default: all)")
    parser.add_argument("--restarts", type=int, default=0, help="random restarts of the floor on every 10th frame")
    parser.add_argument("--floor-iterations", type=int, default=3000, help="joint refinement iterations of the floor")
    parser.add_argument("--floor-every", type=int, default=1, help="fit the floor on every n-th frame only")
    parser.add_argument("--replay-only", action="store_true", help="only the replay speed (retargets those frames)")
    args = parser.parse_args()
    results: dict = {"load_average": os.getloadavg(), "cpu_count": os.cpu_count()}
    if args.replay_only:
        session = load_datasets(args.replay_frames)["synthetic_infant"]
        _, retargeted, body = run_ours(session)
        results["replay"] = replay_suite(body, retargeted, args.replay_frames)
        body.close()
        results["load_average_end"] = os.getloadavg()
        if args.json:
            args.json.write_text(json.dumps(results, indent=1))
        return
    replay_source = None
    wanted = set(args.datasets.split(",")) if args.datasets else None
    for name, session in load_datasets(args.frames).items():
        if wanted is not None and name not in wanted:
            continue
        ours, retargeted, body = run_ours(session)
        directions_only, _, _ = run_ours(session, {"position_weight": 0.0})
        results[name] = {
            "ours": ours,
            "ours_directions_only": directions_only,
            **{
                f"floor_{label}": run_position_floor(
                    session, retargeted, body, limits, args.restarts, args.floor_every, args.floor_iterations
                )
                for label, limits in (("within_limits", True), ("without_limits", False))
            },
            "pybullet_ik_null_space": run_pybullet_ik(session, body, null_space=True),
            "pybullet_ik_plain": run_pybullet_ik(session, body, null_space=False),
        }
        results[name]["proportions"] = proportions(session, body.kin, ours["position_scale"])
        print(name, "proportions", json.dumps(results[name]["proportions"]))
        print(name, json.dumps({k: {m: v.get(m) for m in ("mae_position_mm", "mae_orientation_deg", "frames_per_second", "joint_values_outside_limits")}
                                for k, v in results[name].items() if k != "proportions"}))  # fmt: skip
        if replay_source is None or name == "synthetic_infant":
            if replay_source is not None:
                replay_source[0].close()
            replay_source = (body, retargeted)
        else:
            body.close()
    if replay_source is not None and (wanted is None or "synthetic_infant" in wanted):
        body, retargeted = replay_source
        results["replay"] = replay_suite(body, retargeted, args.replay_frames)
    if replay_source is not None:
        replay_source[0].close()
    results["load_average_end"] = os.getloadavg()
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
