"""Malformed inputs: every importer answers with an InputError (one line), never another exception.

Hand-picked cases (empty, binary junk, truncated JSON, wrong shapes, NaN-only, huge frame counts) plus
hypothesis property tests over random bytes, mutated real files, random arrays and write -> read round trips.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.io import FORMATS, read_input, write_output
from egosim.io.csv_table import write_csv
from egosim.keypoints import BODY_25
from egosim.session import MAX_FRAMES, Session, Session2D
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

EXTENSIONS = [".trc", ".csv", ".json", ".bvh", ".c3d", ".npy", ".npz", ".nwb", ".mot", ".sto", ".txt", ""]
# formats whose readers are pure text/NumPy: cheap enough for many hypothesis examples
CHEAP_FORMATS = [f for f in FORMATS if f not in ("c3d", "openpose")]


def _read_or_input_error(path: Path, **kwargs) -> None:
    try:
        s = read_input(path, **kwargs)
    except InputError as exc:
        message = str(exc)
        assert message and "\n" not in message and "Traceback" not in message
        return
    assert isinstance(s, Session | Session2D)
    assert s.names == BODY_25


@pytest.mark.parametrize("ext", EXTENSIONS)
def test_empty_files(ext, tmp_path):
    path = tmp_path / f"empty{ext}"
    path.write_bytes(b"")
    with pytest.raises(InputError):
        read_input(path)


@pytest.mark.parametrize("ext", EXTENSIONS)
def test_binary_junk(ext, tmp_path):
    path = tmp_path / f"junk{ext}"
    path.write_bytes(np.random.default_rng(7).bytes(3000))
    with pytest.raises(InputError):
        read_input(path)


def test_missing_path_and_empty_folder(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_input(tmp_path / "nope.trc")
    with pytest.raises(InputError, match="folder"):
        read_input(tmp_path)


def test_truncated_json(tmp_path):
    doc = {"images": [{"id": 1}], "annotations": [{"image_id": 1, "keypoints": [1, 2, 2] * 17}]}
    path = tmp_path / "cut.json"
    path.write_text(json.dumps(doc)[:-20])
    with pytest.raises(InputError, match="not valid JSON"):
        read_input(path)
    with pytest.raises(InputError, match="not valid JSON"):
        read_input(path, format="coco")


@pytest.mark.parametrize(
    ("array", "match"),
    [
        (np.zeros((5, 25)), "cannot split|shape"),
        (np.zeros((5, 25, 7)), "shape"),
        (np.zeros((0, 25, 3)), "shape|frames"),
        (np.full((5, 25, 3), np.nan), "all NaN|missing"),
        (np.array(["a", "b"]), "dtype"),
        (np.zeros((5, 19, 3)) + 1.0, "no known skeleton"),
        (np.ones((2, 2, 2, 2, 2)), "shape"),
    ],
)
def test_wrong_shapes_and_nan_only_arrays(array, match, tmp_path):
    path = tmp_path / "a.npy"
    np.save(path, array)
    with pytest.raises(InputError, match=match):
        read_input(path, fps=30)


def test_huge_frame_counts_are_refused_before_allocating(tmp_path):
    # an .npy header that promises 10^9 frames in a tiny file
    path = tmp_path / "huge.npy"
    with open(path, "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False, "shape": (10**9, 25, 3)})
        fh.write(b"\0" * 64)
    with pytest.raises(InputError, match="more than"):
        read_input(path)
    path2 = tmp_path / "short.npy"
    with open(path2, "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False, "shape": (MAX_FRAMES, 25, 3)})
    with pytest.raises(InputError, match="truncated"):
        read_input(path2)
    bvh = tmp_path / "huge.bvh"
    bvh.write_text(
        "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n}\n"
        f"MOTION\nFrames: {10**12}\nFrame Time: 0.01\n0 0 0\n"
    )
    with pytest.raises(InputError, match="frames"):
        read_input(bvh)


def test_trc_with_only_gaps_and_damaged_header(tmp_path):
    header = "PathFileType\t4\t(X/Y/Z)\tx.trc\nDataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n30\t30\t2\t1\tm\n"
    path = tmp_path / "gaps.trc"
    path.write_text(header + "Frame#\tTime\tRKnee\t\t\n\t\tX1\tY1\tZ1\n\n1\t0\t\t\t\n2\t0.033\t\t\t\n")
    with pytest.raises(InputError, match="missing"):
        read_input(path)
    path.write_text(header + "Nope\n")
    with pytest.raises(InputError, match="TRC"):
        read_input(path)
    path.write_text(header + "Frame#\tTime\tRKnee\t\t\n\t\tX1\tY1\tZ1\n\n1\t0\tabc\t1\t1\n")
    with pytest.raises(InputError, match="non-numeric"):
        read_input(path)


def test_c3d_damage_is_an_input_error(tmp_path, shared):
    src = shared("mocap_formats_c3d_trc_mot/ezc3d/Optotrak.c3d").read_bytes()
    for n, cut in enumerate((100, 600, len(src) // 2)):
        path = tmp_path / f"cut{n}.c3d"
        path.write_bytes(src[:cut])
        _read_or_input_error(path)
    flipped = bytearray(src)
    flipped[512:1024] = bytes(range(256)) * 2  # scramble the parameter section
    path = tmp_path / "scrambled.c3d"
    path.write_bytes(bytes(flipped))
    _read_or_input_error(path)


# ---------------------------------------------------------------- hypothesis property tests

# EGOSIM_FUZZ_EXAMPLES=2000 for a long local fuzzing run; the default keeps CI fast
EXAMPLES = int(os.environ.get("EGOSIM_FUZZ_EXAMPLES", "60"))
_SETTINGS = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@_SETTINGS
@given(data=st.binary(max_size=3000), ext=st.sampled_from(EXTENSIONS), fmt=st.sampled_from([None, *CHEAP_FORMATS]))
def test_random_bytes_never_escape_as_other_errors(data, ext, fmt):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"f{ext}"
        path.write_bytes(data)
        _read_or_input_error(path, format=fmt)


_TEXT_SAMPLES = {
    "trc": "pose2sim_demo/S00_Demo_Session/S00_P00_SingleParticipant/S00_P00_T00_StaticTrial/pose-3d/"
           "S00_P00_T00_StaticTrial_0-12.trc",
    "trc-comma": "mocap_formats_c3d_trc_mot/pyomeca/markers.trc",
    "mot": "mocap_formats_c3d_trc_mot/pyomeca/inverse_kin.mot",
    "bvh": "bvh_samples/test_freebvh.bvh",
    "csv": "mocap_formats_c3d_trc_mot/pyomeca/markers.csv",
}  # fmt: skip


@_SETTINGS
@given(
    kind=st.sampled_from(sorted(_TEXT_SAMPLES)),
    cut=st.floats(0, 1),
    flips=st.lists(st.tuples(st.floats(0, 1), st.sampled_from(list(b"0123456789,\t\n-.eE xyzNaN{}:"))), max_size=8),
)
def test_mutated_real_text_files(kind, cut, flips, data_dir):
    src = bytearray((data_dir / _TEXT_SAMPLES[kind]).read_bytes())
    for where, byte in flips:
        src[int(where * (len(src) - 1))] = byte
    src = src[: max(1, int(cut * len(src)))]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / Path(_TEXT_SAMPLES[kind]).name
        path.write_bytes(bytes(src))
        _read_or_input_error(path)


@settings(max_examples=max(15, EXAMPLES // 4), deadline=None)
@given(cut=st.floats(0, 1), flips=st.lists(st.tuples(st.floats(0, 1), st.integers(0, 255)), max_size=30))
def test_mutated_nwb_files(cut, flips, data_dir):
    src = bytearray((data_dir / "nwb_ndx_pose/ndx_pose_backcompat/0.3.0_poseestimation_one_camera.nwb").read_bytes())
    for where, byte in flips:
        src[int(where * (len(src) - 1))] = byte
    src = src[: max(1, int(cut * len(src)))]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.nwb"
        path.write_bytes(bytes(src))
        _read_or_input_error(path, marker_map={"LWrist": "front_left_paw"})


_arrays = hnp.arrays(
    dtype=np.float64,
    shape=hnp.array_shapes(min_dims=1, max_dims=4, min_side=1, max_side=30),
    elements=st.floats(allow_nan=True, allow_infinity=True) | st.floats(-1e4, 1e4),
)


@_SETTINGS
@given(
    arr=_arrays, dtype=st.sampled_from([np.float64, np.float32, np.int16, np.bool_]), dims=st.sampled_from([None, 2, 3])
)
def test_random_arrays(arr, dtype, dims):
    if dtype is not np.float64:
        arr = np.nan_to_num(arr, nan=0, posinf=1, neginf=-1).clip(-3e4, 3e4).astype(dtype)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "a.npy"
        np.save(path, arr)
        _read_or_input_error(path, fps=30, dims=dims)


_sessions = st.builds(
    lambda frames, fps, seed, holes: _random_session(frames, fps, seed, holes),
    frames=st.integers(1, 12),
    fps=st.floats(1, 500),
    seed=st.integers(0, 2**16),
    holes=st.floats(0, 0.6),
)


def _random_session(frames: int, fps: float, seed: int, holes: float) -> Session:
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-2, 2, (frames, 25, 3))
    pos[rng.uniform(size=(frames, 25)) < holes] = np.nan
    pos[0, 0] = [0.1, 0.2, 0.3]  # at least one point
    conf = rng.uniform(0.1, 1, (frames, 25))
    return Session(positions=pos, confidence=conf, fps=fps)


@_SETTINGS
@given(s=_sessions, ext=st.sampled_from([".trc", ".csv", ".npz"]))
def test_write_read_round_trip(s, ext):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"s{ext}"
        if ext == ".csv":
            write_csv(s, path)
        else:
            write_output(s, path)
        # CSV keeps times, not a rate: one-frame tables need --fps
        extra = {"fps": s.fps} if ext == ".csv" and s.n_frames == 1 else {}
        back = read_input(path, units="m", up_axis="z", **extra) if ext != ".npz" else read_input(path)
    # Neck/MidHip may be derived on read where they were missing: compare the rest exactly
    keep = [i for i, n in enumerate(BODY_25) if n not in ("Neck", "MidHip")]
    np.testing.assert_allclose(back.positions[:, keep], s.positions[:, keep], rtol=0, atol=1e-12)
    assert back.n_frames == s.n_frames and back.fps == pytest.approx(s.fps, rel=1e-5)
    if ext != ".trc":  # TRC holds no confidence
        np.testing.assert_allclose(back.confidence[:, keep], s.confidence[:, keep], atol=1e-6)
