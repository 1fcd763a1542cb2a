"""Benchmark of the `emfant` embodiment: speed of the 1 kHz simulation, accuracy, stability.

    .venv/bin/python bench/bench_emfant.py [--speed-seconds 10] [--frames N] [--json out.json]

1. Speed (same process, same IK trajectory, variants interleaved, best of `--repeats`): the 1 kHz PD-tracked
   simulation, per-step Python computed-torque loop (`tracking.PDTracker`) against the engine PD
   (`tracking_engine.EngineTracker`: MuJoCo actuators, Python at 200 Hz), each with 162 muscles and the skin
   (contacts logged every step and spread onto ~5,000 receptors at 1 kHz), with 162 muscles and streams at the
   session rate (the default), and for the same body without muscles/tendons. Native `mj_step` rates of each
   model show how much is physics and how much is our control loop.
2. Accuracy on the bundled synthetic infant session (keypoint MAE through the dynamics, against the noisy input
   the pipeline compares with and against the clean ground truth) for the default (engine, residual root), the
   floor-carried root (`root_assist: floor`) and the Python loop.
3. Stability through the pose2sim demo TRC (an adult balancing; Y-up mm, read with `egosim.io.read_input`).
Results go to stdout (and `--json`); docs/benchmarks/emfant.md records a run.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
from egosim.calibration import calibrate
from egosim.metrics import evaluate
from egosim.plugin import Motion
from egosim.session import Session, load_session
from egosim_emfant.embodiment import EmfantEmbodiment
from egosim_emfant.model import build_model
from egosim_emfant.registration import apply_offsets
from egosim_emfant.skin import build_skin
from egosim_emfant.tracking import PDTracker
from egosim_emfant.tracking_engine import EngineTracker

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "service" / "egosim" / "samples"
SHARED = Path(os.environ.get("EGOSIM_SHARED", ROOT.parent / "shared"))
POSE2SIM_TRC = (
    SHARED
    / "data"
    / "pose2sim_demo"
    / "S00_Demo_Session"
    / "S00_P00_SingleParticipant"
    / "S00_P00_T01_BalancingTrial"
    / "pose-3d"
    / "S00_P00_T01_BalancingTrial_0-100_filt_butterworth.trc"
)


def _motion(s: Session) -> Motion:
    return Motion(s.positions, s.confidence, s.timestamps, s.fps, s.names)


def load_average() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


def native_rate(m: mujoco.MjModel, qpos: np.ndarray, steps: int = 2000) -> float:
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    t = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return steps / (time.perf_counter() - t)


def _skin_cost(im, rec, skin) -> tuple[float, int]:
    """Seconds to spread every logged contact set onto the receptors, and the active receptors in total."""
    d = mujoco.MjData(im.model)
    active = 0
    t = time.perf_counter()
    for q, contacts in zip(rec.qpos, rec.contacts):
        if len(contacts) == 0:
            continue  # nothing touches: no receptor fires
        d.qpos[:] = q
        mujoco.mj_kinematics(im.model, d)
        ids, _values, _totals = skin.touch(im.model, d, contacts)
        active += len(ids)
    return time.perf_counter() - t, active


#: (name, model, tracker, output rate, skin): the same 1 kHz physics, Python loop vs engine PD, streams at the
#: session rate (the default) or at every step with the skin expanded at 1 kHz.
VARIANTS = (
    ("python_full_1khz_skin", "full", "python", 1000.0, True),
    ("engine_full_1khz_skin", "full", "engine", 1000.0, True),
    ("python_full", "full", "python", None, False),
    ("engine_full", "full", "engine", None, False),
    ("python_bare", "bare", "python", None, False),
    ("engine_bare", "bare", "engine", None, False),
)


def speed(session: Session, seconds: float, repeats: int) -> dict:
    frames = min(session.n_frames, int(seconds * session.fps) + 1)
    s = session.slice(0, frames)
    body = EmfantEmbodiment(calibrate(s), {"skin_sensors": 0})
    r = body.retarget(_motion(s))  # IK trajectory, floor and registered sites of a real job
    cal, kin = body.calibration, body.kinematic
    floor, drop = r.details["floor_height_m"], r.state["shoulder_drop"]
    models = {}
    for name, tendons in (("full", True), ("bare", False)):
        for engine in (False, True):
            im = build_model(cal, muscles=tendons, tendons=tendons, floor_z=floor, shoulder_drop=drop,
                             lengthranges=kin.lengthranges, pd_actuators=engine)  # fmt: skip
            apply_offsets(im, r.state["site_offsets"])
            models[(name, engine)] = im
    skin = build_skin(models[("full", False)].model, 5000)
    qpos, times = r.state["ik_qpos"], s.timestamps
    sim_seconds = float(times[-1] - times[0])
    best: dict[str, dict] = {}
    for _ in range(repeats):
        for name, kind, tracker_name, rate, with_skin in VARIANTS:
            im = models[(kind, tracker_name == "engine")]
            if tracker_name == "engine":
                tracker = EngineTracker(im, root_assist="residual", log_contacts=with_skin or kind == "full")
            else:
                tracker = PDTracker(im, root_assist="residual", log_contacts=with_skin or kind == "full")
            t0 = time.perf_counter()
            rec = tracker.run(times, qpos, rate or session.fps)
            t_sim = time.perf_counter() - t0
            t_touch, active = _skin_cost(im, rec, skin) if with_skin else (0.0, 0)
            total = t_sim + t_touch
            result = {
                "sim_seconds_simulated": round(sim_seconds, 3),
                "steps": rec.steps,
                "output_rate_hz": rate or session.fps,
                "wall_sim_s": round(t_sim, 3),
                "wall_touch_s": round(t_touch, 3),
                "x_real_time_sim": round(sim_seconds / t_sim, 2),
                "x_real_time_total": round(sim_seconds / total, 2),
                "steps_per_s_tracked": round(rec.steps / t_sim),
                "tracking_rms_deg": round(rec.tracking_rms_deg, 3),
                "keypoint_mae_mm_vs_input": round(
                    evaluate(s.positions, rec.frame_keypoints, reference_confidence=s.confidence).mae_position_mm, 2
                ),
                "stable": rec.stable,
                "nu": int(im.model.nu),
                "ntendon": int(im.model.ntendon),
            }
            if tracker_name == "engine":  # time inside mj_step, measured in the same run
                result["wall_physics_s"] = round(tracker.physics_seconds, 3)
                result["physics_share"] = round(tracker.physics_seconds / t_sim, 3)
                result["x_real_time_physics_only"] = round(sim_seconds / tracker.physics_seconds, 2)
            if with_skin:
                result["skin_sensors"] = skin.count
                result["touch_active_per_sample"] = round(active / max(len(rec.contacts), 1), 1)
                result["contacts_per_step"] = round(float(np.mean([len(c) for c in rec.contacts])), 2)
            if name not in best or result["x_real_time_total"] > best[name]["x_real_time_total"]:
                best[name] = result
    for (kind, engine), im in models.items():
        rates = [native_rate(im.model, qpos[0]) for _ in range(repeats)]
        best[f"native_mj_step_per_s_{kind}_{'engine' if engine else 'python'}_model"] = round(max(rates))
    return best


#: Whole-session runs: the default (engine PD, residual root), the floor-carried mode, and the Python loop.
ACCURACY_RUNS = (
    ("engine_residual", {}),
    ("engine_floor", {"root_assist": "floor"}),
    ("python_residual", {"tracker": "python"}),
)


def accuracy(noisy: Session, clean: Session | None, options: dict) -> dict:
    body = EmfantEmbodiment(calibrate(noisy), options)
    t = time.perf_counter()
    r = body.retarget(_motion(noisy))
    seconds = time.perf_counter() - t
    acc = evaluate(noisy.positions, r.keypoints, reference_confidence=noisy.confidence)
    out = {
        "frames": noisy.n_frames,
        "retarget_seconds": round(seconds, 1),
        "mae_position_mm_vs_input": round(acc.mae_position_mm, 2),
        "mae_orientation_deg": round(acc.mae_orientation_deg, 2),
        "mae_velocity_deg_per_step": round(acc.mae_velocity_deg_per_step, 3),
        "per_keypoint_mae_mm": {k: round(v, 1) for k, v in acc.per_keypoint_mae_mm.items()},
        "details": {k: v for k, v in r.details.items() if not isinstance(v, dict)},
    }
    if clean is not None:
        out["mae_position_mm_vs_clean"] = round(evaluate(clean.positions, r.keypoints).mae_position_mm, 2)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--speed-seconds", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--frames", type=int, default=None, help="frames of the synthetic session (default: all)")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--speed-only", action="store_true", help="skip the accuracy and pose2sim runs")
    args = ap.parse_args()
    results: dict = {"load_average_start": load_average(), "mujoco": mujoco.__version__}
    noisy_path, clean_path = SAMPLES / "synthetic_infant.npz", SAMPLES / "synthetic_infant_clean.npz"
    if not noisy_path.exists():
        raise SystemExit(f"{noisy_path} is missing: the bundled synthetic session is needed for this benchmark")
    noisy = load_session(noisy_path).slice(0, args.frames)
    clean = load_session(clean_path).slice(0, args.frames) if clean_path.exists() else None
    print("speed ...", flush=True)
    results["speed"] = speed(noisy, args.speed_seconds, args.repeats)
    print(json.dumps(results["speed"], indent=1), flush=True)
    for label, options in () if args.speed_only else ACCURACY_RUNS:
        print(f"accuracy on the synthetic infant, {label} ...", flush=True)
        results[f"synthetic_infant_{label}"] = accuracy(noisy, clean, options)
        shown = {k: v for k, v in results[f"synthetic_infant_{label}"].items() if k != "per_keypoint_mae_mm"}
        print(json.dumps(shown, indent=1), flush=True)
    if args.speed_only:
        pass
    elif POSE2SIM_TRC.exists():
        from egosim.io import read_input

        print("pose2sim demo ...", flush=True)
        trc = read_input(POSE2SIM_TRC, age_months=24)
        results["pose2sim_demo"] = {"file": POSE2SIM_TRC.name, **accuracy(trc, None, {})}
        print(json.dumps({k: v for k, v in results["pose2sim_demo"].items() if k != "per_keypoint_mae_mm"}, indent=1))
    else:
        results["pose2sim_demo"] = f"skipped: {POSE2SIM_TRC} not found (set EGOSIM_SHARED)"
    results["load_average_end"] = load_average()
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    print("load average:", results["load_average_start"], "->", results["load_average_end"])


if __name__ == "__main__":
    main()
