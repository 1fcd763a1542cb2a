"""The scripted self-touch sample: its truth holds in the clean motion, it is reproducible, it is as documented."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import egosim
import numpy as np
import pytest
from egosim.bodymap import region_of
from egosim.session import load_session
from egosim.testing.services import unavailable
from egosim_mimo import scripted as S

SAMPLES = Path(egosim.__file__).parent / "samples"
FILES = {kind: SAMPLES / name for kind, name in S.FILES.items()}
TINYTOUCH_METADATA = SAMPLES / f"{S.STEM}_truth_tinytouch_metadata.json"


def _bundled() -> None:
    if not all(path.exists() for path in FILES.values()):
        unavailable("scripted sample not generated yet (python -m egosim_mimo.scripted service/egosim/samples)")


def _key(e) -> tuple:
    return (e.limb, e.kind, round(e.onset_s * S.FPS), round(e.offset_s * S.FPS), e.locations)


def test_script_asks_for_what_the_issue_lists():
    touches = [b for b in S.SCRIPT if b.path]
    for hand in ("LH", "RH"):
        mine = [b for b in touches if b.limb == hand]
        side = hand[0]
        numbers = {loc[:-1] for b in mine for loc in b.path}
        assert {"1", "3", "4", "5", "6", "7", "13"} <= numbers  # foot, knee, thigh, belly, chest, other hand, face
        assert len({loc for b in mine for loc in b.path}) >= 6
        assert any(b.duration_s < 0.28 for b in mine) and any(0.5 <= b.duration_s <= 3.0 for b in mine)
        regards = [b for b in S.SCRIPT if b.limb == hand and not b.path]
        assert regards and all(1.0 <= b.duration_s <= 3.0 for b in regards)
        # the other hand is coded on both hands, with the same times
        for b in (b for b in mine if b.path[0][:-1] == "7"):
            assert S.Bout("LH" if hand == "RH" else "RH", b.onset_s, b.offset_s, (f"7{side}",)) in S.SCRIPT
        # a held foot touches the hand back
        for b in (b for b in mine if b.path[0][:-1] == "1"):
            assert S.Bout(f"{side}F", b.onset_s, b.offset_s, (f"7{side}",)) in S.SCRIPT
    assert any(b.limb == "RH" and b.path[0] in ("5L", "6L") for b in touches)  # across the midline
    assert any(len(b.path) == 2 for b in touches)  # a slide
    assert any(b.limb == "LF" and b.path[0][-1] == "R" for b in touches)  # a foot on the other leg
    for limb in ("LH", "RH", "LF", "RF"):
        mine = sorted((b for b in S.SCRIPT if b.limb == limb), key=lambda b: b.onset_s)
        for a, b in zip(mine, mine[1:], strict=False):
            assert b.onset_s - a.offset_s >= 0.6, (a, b)
    for b in S.SCRIPT:  # on the frame grid
        assert abs(b.onset_s * S.FPS - round(b.onset_s * S.FPS)) < 1e-9
        assert abs(b.offset_s * S.FPS - round(b.offset_s * S.FPS)) < 1e-9


def test_bundled_sessions_load_are_labelled_synthetic_and_match_their_pose():
    _bundled()
    noisy, clean = load_session(FILES["noisy"]), load_session(FILES["clean"])
    for session in (noisy, clean):
        assert session.n_frames == S.N_FRAMES and session.fps == S.FPS
        assert session.source_format == "synthetic" and session.subject.age_months == S.AGE_MONTHS
        assert session.notes[0].startswith("SYNTHETIC")
        assert session.provenance["script"] == json.loads(json.dumps(S.script_json(S.SCRIPT)))
    err = np.linalg.norm(noisy.positions - clean.positions, axis=-1) * 1000
    assert 3.0 < np.nanmean(err) < 5.0 and 0.01 < np.isnan(err).mean() < 0.1
    assert np.isfinite(clean.positions).all() and (clean.confidence == 1).all()
    # the pose file is the motion behind the clean keypoints
    q, roots = S.load_pose(FILES["pose"])
    scene = S.Scene()
    np.testing.assert_allclose(S.keypoints_of(scene, q, roots), clean.positions, atol=1e-9)
    readme = (SAMPLES / "README.md").read_text()
    section = readme[readme.index("## `scripted_touch*`") :]
    assert "SYNTHETIC" in section.splitlines()[0]
    assert all(name in section for name in S.FILES.values())


def test_truth_csv_has_the_intended_kinds_and_reads_back_in_both_formats():
    _bundled()
    from egosim.coding import read_coding

    truth = read_coding([FILES["truth"]])
    assert truth.fps == S.FPS and truth.duration_s == S.N_FRAMES / S.FPS
    for hand in ("LH", "RH"):
        mine = truth.touches(hand)
        assert len({loc for e in mine for loc in e.locations}) >= 6
        assert len({e.region for e in mine}) >= 4
        assert any(e.duration_s < 0.28 for e in mine)
        assert truth.regards(hand)
    assert {region_of(e.location) for e in truth.touches()} == {
        "head",
        "torso",
        "left_arm",
        "right_arm",
        "left_leg",
        "right_leg",
    }
    # the truth is the script: touches to the frame, hand regard within a frame
    coded = {_key(e) for e in truth.episodes}
    assert len(coded) == len(S.SCRIPT)
    for b in S.SCRIPT:
        on, off = b.frames()
        near = [k for k in coded if k[0] == b.limb and k[4] == b.path and abs(k[2] - on) <= 1 and abs(k[3] - off) <= 1]
        assert len(near) == 1, b
        assert not b.path or near[0][2:4] == (on, off), (b, near)
    # the TinyTouch export says the same about the touches
    export = read_coding([FILES["tinytouch"], TINYTOUCH_METADATA])
    assert export.fps == S.FPS
    assert sorted(map(_key, export.touches())) == sorted(map(_key, truth.touches()))


def test_verification_passes_on_the_bundled_clean_motion():
    """Every scripted touch is in MuJoCo's contacts for exactly its frames and locations, nothing else touches,
    and the bundled truth is what the clean motion measures."""
    _bundled()
    from egosim.coding import read_coding

    q, roots = S.load_pose(FILES["pose"])
    measured = S.measure(S.Scene(), q, roots)
    report = S.verify(measured)
    assert report["ok"], json.dumps(report)
    assert all(r["measured"] == r["scripted"] for r in report["bouts"] if r["kind"] == "touch")
    assert report["worst_overlap_mm"] < 0.5 and report["other_contacts"] == 0
    truth = read_coding([FILES["truth"]])
    assert sorted(map(_key, S.truth_coding(S.episodes(measured)).episodes)) == sorted(map(_key, truth.episodes))


def test_egosim_annotation_of_the_clean_motion_finds_exactly_the_truth():
    """The replay's /touch/contacts and /vision/hands messages, labelled and cut into episodes by
    egosim.annotation (no minimum duration, no gap bridging), on the clean motion: event F1 1, distance 0."""
    _bundled()
    import mujoco
    from egosim.annotation.compare import compare
    from egosim.annotation.contacts import label_contacts
    from egosim.annotation.episodes import Coding
    from egosim.annotation.events import EventOptions, touch_episodes
    from egosim.annotation.regard import RegardOptions, regard_episodes, regard_frames
    from egosim.calibration import BodyCalibration
    from egosim.coding import read_coding
    from egosim_mimo.bodymap import mimo_body_map
    from egosim_mimo.model import build_model
    from egosim_mimo.replay import HandViews, contacts_message
    from egosim_mimo.touch import TouchSensors

    q, roots = S.load_pose(FILES["pose"])
    scene = S.Scene()
    body = build_model(BodyCalibration.for_age(S.AGE_MONTHS), floor_height=0.0, joint_set="mimo", offscreen=(64, 64))
    m = body.compile()  # the replay's own model: MuJoCo's default collision tolerances
    d = mujoco.MjData(m)
    touch, views, body_map = TouchSensors(m, body.touch_spacing), HandViews(m, 64, 64, 60.0), mimo_body_map(m)
    states, messages = [], []
    for t in range(len(q)):
        scene.ik.set_state(roots[t, :3], roots[t, 3:], scene.ik.coupling @ q[t])
        d.qpos[:] = scene.ik.qpos()
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        mujoco.mj_collision(m, d)
        states.append(label_contacts(contacts_message(m, d, touch), body_map))
        messages.append(views.message(d))
    times = np.arange(len(q)) / S.FPS
    found = touch_episodes(states, times, EventOptions(min_duration_s=0.0, merge_gap_s=0.0, path_min_frames=1))
    found += regard_episodes(regard_frames(messages), times, RegardOptions(min_duration_s=0.0, merge_gap_s=0.0))
    truth = read_coding([FILES["truth"]])
    assert sorted(map(_key, found)) == sorted(map(_key, truth.episodes))
    result = compare(Coding(found, fps=S.FPS, duration_s=60.0, source="detected"), truth, min_duration_s=0.28)
    assert result["event_f1"]["all"] == 1.0
    assert result["total_variation"] == {"LH": 0.0, "RH": 0.0}


@pytest.mark.slow
def test_bundled_sample_is_reproducible_from_its_seed():
    """Same seed: the same noise and dropout bit for bit, the same motion within REPRODUCIBLE_M, the same truth."""
    _bundled()
    from egosim.coding import read_coding

    noisy, clean = load_session(FILES["noisy"]), load_session(FILES["clean"])
    sample = S.scripted_sample(seed=noisy.provenance["seed"])
    np.testing.assert_array_equal(sample.noisy.confidence, noisy.confidence)
    np.testing.assert_array_equal(np.isnan(sample.noisy.positions), np.isnan(noisy.positions))
    np.testing.assert_allclose(
        sample.noisy.positions - sample.clean.positions, noisy.positions - clean.positions, atol=1e-12
    )
    worst = np.linalg.norm(sample.clean.positions - clean.positions, axis=-1).max(axis=1)
    assert (worst < S.REPRODUCIBLE_M).all(), f"worst {worst.max() * 1e6:.3f} µm at frame {worst.argmax()}"
    assert sample.report["ok"]
    assert sorted(map(_key, sample.truth.episodes)) == sorted(map(_key, read_coding([FILES["truth"]]).episodes))


#: Frames regenerated in the subprocesses: through the feet held by both hands (27–29.4 s), where the motion is
#: stiffest (the hands follow the lifted feet); every frame depends only on those before it.
PREFIX = 760
_PREFIX_SCRIPT = """
import sys, numpy as np
from egosim_mimo import scripted as S
noise = float(sys.argv[2])
background = S.background_motion
def perturbed(scene, n, fps, rng):
    q, roots = background(scene, n, fps, rng)
    return q + noise * np.random.default_rng(7).standard_normal(q.shape), roots
S.background_motion = perturbed
scene, q, roots, _ = S.scripted_motion(stop=int(sys.argv[3]))
np.save(sys.argv[1], S.keypoints_of(scene, q, roots))
"""


@pytest.mark.slow
def test_motion_is_continuous_and_does_not_depend_on_the_floating_point_path(tmp_path):
    """1e-10 rad of noise on every background angle, numpy's SIMD kernels and OpenBLAS's kernels switched to
    older ones (another CPU in miniature, as in test_synthetic.py): every keypoint within REPRODUCIBLE_M."""
    _bundled()
    cases = {"perturbed": ({}, 1e-10), "numpy-without-avx2": ({"NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4"}, 0.0),
             "openblas-sse3-kernels": ({"OPENBLAS_CORETYPE": "Prescott"}, 0.0)}  # fmt: skip
    runs = {}
    for name, (env, noise) in cases.items():
        out = tmp_path / f"{name}.npy"
        command = [sys.executable, "-c", _PREFIX_SCRIPT, str(out), repr(noise), str(PREFIX)]
        runs[name] = (out, subprocess.Popen(command, env={**os.environ, **env}))
    reference = load_session(FILES["clean"]).positions[:PREFIX]
    for name, (out, process) in runs.items():
        assert process.wait(timeout=240) == 0, name
        worst = np.linalg.norm(np.load(out) - reference, axis=-1).max()
        assert worst < S.REPRODUCIBLE_M, f"{name}: {worst * 1e6:.3f} µm"
