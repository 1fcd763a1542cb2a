import json
import subprocess
import sys

import numpy as np
import pytest
from egosim.calibration import BodyCalibration
from egosim.errors import InputError
from egosim.session import Session, load_session, save_session
from egosim.streams import McapSink, read_topics
from egosim.testing.motions import supine_motion


def test_canonical_file_round_trip(tmp_path):
    s = supine_motion(BodyCalibration.for_age(3), n_frames=10)
    s.positions[2, 3] = np.nan
    path = tmp_path / "s.npz"
    save_session(s, path)
    r = load_session(path)
    np.testing.assert_array_equal(r.positions, s.positions)
    assert r.confidence[2, 3] == 0 and r.fps == s.fps and r.subject.age_months == 3
    assert r.summary()["frames"] == 10


@pytest.mark.parametrize(
    "positions",
    [np.zeros((0, 25, 3)), np.zeros((5, 24, 3)), np.zeros((5, 25, 2)), np.full((5, 25, 3), np.nan)],
)
def test_impossible_sessions_are_input_errors(positions):
    with pytest.raises(InputError):
        Session(positions=positions, confidence=np.ones(positions.shape[:2]), fps=30)


def test_junk_canonical_file_is_an_input_error(tmp_path):
    bad = tmp_path / "junk.npz"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(InputError):
        load_session(bad)


def test_mcap_sink_counts_and_reads_back(tmp_path):
    path = tmp_path / "s.mcap"
    with McapSink(path, {"plugin": "x", "options": {"a": 1}}) as sink:
        sink.write_transforms(0, ["world"], ["torso"], np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]))
        sink.write_image("/vision/left", 10, np.zeros((4, 4, 3), np.uint8), "left_eye")
        sink.write_joint_states("/proprioception/joints", 10, ["a"], np.array([np.nan]))
        with pytest.raises(ValueError):
            sink.write_json("/not-a-modality", 0, {})
    assert read_topics(path) == sink.counts == {"/tf": 1, "/vision/left": 1, "/proprioception/joints": 1}


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "egosim.cli", *args], capture_output=True, text=True, timeout=120)


def test_cli_usage_error_is_one_line_exit_2():
    out = run_cli("retarget")
    assert out.returncode == 2
    assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr


def test_cli_bad_input_is_one_line_exit_2(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"\x00\x01garbage")
    out = run_cli("calibrate", str(junk), "--format", "egosim")
    assert out.returncode == 2, out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr


def test_cli_calibrate_prints_json(tmp_path):
    s = supine_motion(BodyCalibration.for_age(6), n_frames=20)
    save_session(s, tmp_path / "s.npz")
    out = run_cli("calibrate", str(tmp_path / "s.npz"), "--age-months", "6")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout.strip().splitlines()[-1])
    assert data["sources"]["forearm"] == "data"


def test_cli_plugins_json_lists_builtins():
    out = run_cli("plugins", "--json")
    assert out.returncode == 0, out.stderr
    names = {p["name"] for p in json.loads(out.stdout.strip().splitlines()[-1])}
    assert {"mimo", "pycub", "emfant"} <= names
