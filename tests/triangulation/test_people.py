"""Several people in view (issue #21): cross-view association, tracking, who is retargeted, honest reports.

Synthetic scenes (tests/triangulation/scenes.py): the bundled synthetic infant on the floor and an adult walking
around it, bending over it and hiding it from some cameras, in 2-5 virtual cameras with detector noise, false
detections (random person-shaped ones and a static poster) and the per-view person order shuffled every frame.
Real scenes: the Pose2Sim demo's two-participant trial (4 cameras, a child of 1.21 m and an adult of 1.72 m, plus
a third person some cameras see), and the Lookit webcam arrays (one camera, child and caregiver)."""

import json

import numpy as np
import pytest
from egosim.cli import main
from egosim.errors import InputError
from egosim.keypoints import BODY_25
from egosim.triangulation import triangulate_people
from egosim.triangulation.people import association_summary, person_report
from egosim.triangulation.scenes import ADULT_ID, INFANT, make_scene, score, write_scene
from egosim.triangulation.views import Detections, select_person, triangulate_detections

#: TRC markers that are the same point as a BODY_25 keypoint (as in test_views.py).
SAME_POINT = ("RHip", "RKnee", "RAnkle", "RBigToe", "RSmallToe", "RHeel", "LHip", "LKnee", "LAnkle", "LBigToe",
              "LSmallToe", "LHeel", "Nose", "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow", "LWrist")  # fmt: skip


def read_trc(path):
    """(names, (T, M, 3) metres) of a tab-separated OpenSim TRC file (as in test_views.py)."""
    lines = path.read_text().splitlines()
    names = [n for n in lines[3].split("\t")[2:] if n.strip()]
    rows = [line.split("\t") for line in lines[5:] if line.strip()]
    data = np.array([[float(v) if v.strip() else np.nan for v in row[2 : 2 + 3 * len(names)]] for row in rows])
    return names, data.reshape(len(rows), len(names), 3)


def _people(scene):
    names = tuple(c.name for c in scene.cameras)
    return triangulate_detections(Detections(scene.pixels, scene.confidence, names, scene.fps, "synthetic"),
                                  scene.cameras)  # fmt: skip


def _adds_up(people):
    """Every detection of every camera is either some person's view or counted as discarded, with a reason."""
    summary = association_summary(people)
    for name, cam in summary["cameras"].items():
        assert cam["detections"] == sum(cam["assigned"].values()) + sum(cam["discarded"].values()), name
    return summary


@pytest.mark.parametrize("n_cams", [2, 3, 4, 5])
def test_synthetic_scenes(n_cams):
    results = []
    for seed in range(2):
        scene = make_scene(n_cams, 1000 * n_cams + seed)
        people = _people(scene)
        s = score(scene, people.association.assignment, people.association.status)
        results.append(s)
        assert s["accuracy"] >= 0.99, s  # of person-views seen by >= 2 cameras, right person
        assert s["false_taken"] <= 0.02 * s["false_detections"], s
        assert s["infant"] is not None and s["adult"] is not None and s["infant"] != s["adult"]
        for choice in ("auto", "infant"):
            ids, how, _ = people.choose(choice)
            assert ids == [s["infant"]], (choice, how)
        infant = people.people[s["infant"]]
        assert infant.infant and infant.body_scale < 0.8 * people.people[s["adult"]].body_scale
        _adds_up(people)
        # the infant's 3D track follows the truth
        session, report = select_person(people, s["infant"], "test", [])
        err = np.linalg.norm(session.positions - scene.truth3d[INFANT], axis=-1)
        assert np.nanmedian(err) < 0.02 and np.isfinite(err).any(axis=1).mean() > 0.9
        assert report.cameras == len({c for cams in report.frame_cameras for c in cams})
        adult = people.people[s["adult"]].session.positions
        assert np.nanmedian(np.linalg.norm(adult - scene.truth3d[ADULT_ID], axis=-1)) < 0.02
    total = sum(r["person_views"] for r in results)
    assert sum(r["accuracy"] * r["person_views"] for r in results) / total >= 0.995


def test_camera_that_fits_no_one_is_counted_and_flagged():
    scene = make_scene(4, 7, n_frames=60)
    scene.pixels[2] = scene.pixels[2][:, :, :, ::-1] * [1.3, 0.8]  # camera 2's data belongs to another rig
    people = _people(scene)
    n = people.choose("infant")[0][0]
    session, report = select_person(people, n, "test", [])
    assert report.cameras == 3 and report.summary()["cameras_given"] == 4
    assert "cameras_unused" in report.quality["flags"]
    assert any("cam03" in w and "contributed nothing" in w for w in report.warnings)
    summary = _adds_up(people)
    cam = summary["cameras"]["cam03"]
    assert cam["assigned"][str(n)] == 0 and sum(cam["assigned"].values()) <= 0.05 * cam["detections"]
    assert cam["discarded"]["matched_no_one"] > 0.5 * cam["detections"]


def test_views_that_disagree_about_who_is_who_are_flagged():
    scene = make_scene(4, 8, n_frames=90, false_rate=0.0)
    # camera 3 swaps the two people's keypoints in a third of the frames: it disagrees with the others
    swap = np.arange(90) % 3 == 0
    for t in np.flatnonzero(swap):
        labels = scene.labels[3, t]
        i, a = np.flatnonzero(labels == INFANT), np.flatnonzero(labels == ADULT_ID)
        if len(i) and len(a):
            i, a = i[0], a[0]
            scene.pixels[3, t, [i, a]] = scene.pixels[3, t, [a, i]][:, ::-1]  # and mirrors them
    people = _people(scene)
    s = score(scene, people.association.assignment, people.association.status)
    ids, how, warnings = people.choose("auto")
    report = person_report(people, people.people[ids[0]], warnings, how)
    assert "views_disagree" in report.quality["flags"] and report.quality["identity_conflicts"] > 0
    assert any("views disagree about who is who" in w for w in report.warnings)
    assert ids == [s["infant"]]


def test_single_person_and_no_person(tmp_path):
    scene = make_scene(3, 9, n_frames=30, false_rate=0.0)
    keep = scene.labels == INFANT
    scene.pixels[~keep] = np.nan
    scene.confidence[~keep] = 0.0
    people = _people(scene)
    assert len(people.people) == 1
    assert people.choose("auto")[0] == [0] and people.choose("infant")[0] == [0]
    assert people.choose("auto")[2] == []  # nobody else: no warning
    with pytest.raises(InputError, match="--person 1 but 1 person was found"):
        people.choose(1)
    with pytest.raises(InputError, match="unknown"):
        people.choose("tallest")
    scene.confidence[:] = 0.0
    with pytest.raises(InputError, match="no keypoint"):
        _people(scene)


def test_cli_person_choices(tmp_path, capsys):
    scene = make_scene(3, 11, n_frames=40)
    cal, views = write_scene(scene, tmp_path / "scene")
    truth = score(scene, *_assignment(cal, views))

    def run(*extra):
        capsys.readouterr()
        rc = main(["triangulate", "--calibration", str(cal), *views, *extra])
        out, err = capsys.readouterr()
        return rc, (json.loads(out.strip().splitlines()[-1]) if rc == 0 else None), err

    rc, line, err = run("-o", str(tmp_path / "auto.npz"))
    assert rc == 0 and line["person"] == truth["infant"] and line["cameras"] == 3
    assert {"frames", "cameras", "median_reprojection_px", "people"} <= set(line)
    assert [p["id"] for p in line["people"]] == [0, 1]
    for p in line["people"]:
        assert {"id", "frames", "cameras_used", "median_reprojection_px"} <= set(p) and len(p["cameras_used"]) == 3
    assert "2 people in view" in err and "egosim: warning:" in err

    (tmp_path / "out").mkdir()
    rc, line, _ = run("-o", str(tmp_path / "out" / "x.trc"), "--person", "all")
    assert rc == 0 and line["person"] == "all"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["x_p0.trc", "x_p1.trc"]
    assert line["outputs"] == [str(tmp_path / "out" / f"x_p{n}.trc") for n in (0, 1)]

    rc, _, err = run("-o", str(tmp_path / "x.npz"), "--person", "2")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "--person 2 but 2 people were found" in err
    rc, line, _ = run("-o", str(tmp_path / "a.npz"), "--person", str(truth["adult"]), "--report", str(tmp_path / "r.json"))
    assert rc == 0 and line["person"] == truth["adult"]
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["association"]["cameras"].keys() == {c.name + "_json" for c in scene.cameras}
    assert len(report["frame_cameras"]) == 40 and report["quality"]["views"] > 0


def _assignment(cal, views):
    people = triangulate_people(cal, views)
    return people.association.assignment, people.association.status


def test_real_two_participants_pose2sim(shared_data):
    """Real 4-camera recording, two participants (a 1.21 m child and a 1.72 m adult) plus a bystander some cameras
    see: each of Pose2Sim's two people is one of our people (to a tenth of a millimetre), in all 100 frames, from
    all 4 cameras; the child is the infant."""
    demo = shared_data("pose2sim_demo/S00_Demo_Session")
    trial = demo / "S00_P01_MultiParticipants" / "S00_P01_T02_Participants1-2"
    people = triangulate_people(demo / "S00_Calibration" / "Calib_qualisys.toml", [str(trial / "pose")])
    _adds_up(people)
    matched = []
    for number in (1, 2):
        names, trc = read_trc(trial / "pose-3d" / f"S00_P01_T02_Participants1-2_P{number}_0-100.trc")
        reference = trc[..., [2, 0, 1]]
        errors = []
        for p in people.people:
            err = np.linalg.norm(p.session.positions[:, [BODY_25.index(n) for n in SAME_POINT]]
                                 - reference[:, [names.index(n) for n in SAME_POINT]], axis=-1)  # fmt: skip
            errors.append(np.nanmedian(err) if np.isfinite(err).any() else np.inf)
        best = int(np.nanargmin(errors))
        assert errors[best] < 1e-3, errors  # metres
        summary = people.people[best].summary()
        assert summary["frames"] == 100 and len(summary["cameras_used"]) == 4
        matched.append(best)
    child, adult = matched  # Config.toml: participant_height = [1.21, 1.72]
    assert people.choose("infant")[0] == [child] and people.choose("auto")[0] == [child]
    assert people.people[child].body_scale < 0.8 * people.people[adult].body_scale


@pytest.mark.filterwarnings("ignore:All-NaN slice")
def test_real_lookit_child_and_caregiver_tracks(shared_data):
    """Real webcam videos (one camera) with a child and a caregiver, OpenPose's person order changing per frame:
    the two most-seen people become two different, stable tracks (no identity jumps between frames)."""
    from egosim.io.tracking import select_subject

    path = shared_data("vasc_lookit_openpose/allframedata.npz")
    arrays = np.load(path)["keypoints_array"]
    neck = BODY_25.index("Neck")
    checked = 0
    for clip in arrays.reshape(10, arrays.shape[1], arrays.shape[2], 25, 3):
        xy, conf = clip[..., :2].copy(), clip[..., 2].copy()
        xy[conf <= 0] = np.nan
        first, _, _ = select_subject(xy, conf, 0)
        try:
            second, _, _ = select_subject(xy, conf, 1)
        except InputError:  # one person only in this video
            continue
        both = np.isfinite(first[:, neck]).all(-1) & np.isfinite(second[:, neck]).all(-1)
        if both.sum() < 30:
            continue
        checked += 1
        assert np.median(np.linalg.norm(first[both, neck] - second[both, neck], axis=-1)) > 20  # two people
        for track in (first, second):
            steps = np.linalg.norm(np.diff(track[:, neck], axis=0), axis=-1)
            size = np.nanmedian(np.linalg.norm(np.nanmax(track, 1) - np.nanmin(track, 1), axis=-1))
            assert (steps[np.isfinite(steps)] > 0.5 * size).mean() <= 0.02  # no identity jumps
    assert checked >= 3
