"""Malformed inputs: every importer answers with an InputError (one line), never another exception.

Hand-picked cases (empty, binary junk, truncated JSON, wrong shapes, NaN-only, huge frame counts) plus
hypothesis property tests over random bytes, mutated real files, random arrays and write -> read round trips.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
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


# ---------------------------------------------------------------- validation at the door (issue #19)


def _canonical(path: Path, *, pos=None, conf=None, ts=None, meta=None, frames: int = 12) -> Path:
    """A canonical session file with one field replaced (written raw, so nothing is cleaned on the way)."""
    from egosim.session import FORMAT_TAG, write_npz

    rng = np.random.default_rng(1)
    base = {"format": FORMAT_TAG, "fps": 30.0, "source_format": "test", "subject": {}, "provenance": {}, "notes": []}
    write_npz(
        path,
        base | (meta or {}),
        positions=rng.uniform(-0.3, 0.3, (frames, 25, 3)) if pos is None else pos,
        confidence=np.ones((frames, 25), np.float32) if conf is None else conf,
        timestamps=np.arange(frames) / 30.0 if ts is None else ts,
        names=np.array(BODY_25),
    )
    return path


def _with(values: np.ndarray, index, value) -> np.ndarray:
    values = values.copy()
    values[index] = value
    return values


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("pos", np.inf, r"positions hold ±inf"),
        ("pos", -np.inf, r"positions hold ±inf"),
        ("pos", 1e300, r"positions reach .* beyond 10000 m"),
        ("ts", np.nan, r"timestamps must be finite, frame 5"),
        ("ts", np.inf, r"timestamps must be finite"),
        ("ts", 0.0, r"timestamps must increase strictly, but frame 5"),
        ("conf", np.inf, r"confidence values hold ±inf"),
    ],
)
def test_canonical_files_with_bad_values_are_refused(field, value, match, tmp_path):
    rng = np.random.default_rng(1)
    arrays = {"pos": rng.uniform(-0.3, 0.3, (12, 25, 3)), "ts": np.arange(12) / 30.0, "conf": np.ones((12, 25), np.float32)}
    index = {"pos": (5, 3, 0), "ts": 5, "conf": (5, 3)}[field]
    arrays[field] = _with(arrays[field], index, value)
    path = _canonical(tmp_path / "bad.npz", **arrays)
    with pytest.raises(InputError, match=match) as info:
        read_input(path)
    message = str(info.value)
    assert message.startswith("bad.npz: ") and "\n" not in message and str(tmp_path) not in message


def test_missing_keypoints_stay_nan_and_confidence_is_brought_into_range(tmp_path):
    rng = np.random.default_rng(2)
    pos = _with(rng.uniform(-0.3, 0.3, (12, 25, 3)), (4, 2), np.nan)  # a missing keypoint: the convention
    conf = _with(_with(np.ones((12, 25), np.float32), (3, 3), np.nan), (6, 6), 7.0)
    s = read_input(_canonical(tmp_path / "ok.npz", pos=pos, conf=conf))
    assert np.isnan(s.positions[4, 2]).all() and s.confidence[4, 2] == 0
    assert s.confidence[3, 3] == 0 and s.confidence[6, 6] == 1  # NaN = missing; above 1 clipped, with a note
    assert any("clipped" in n for n in s.notes)


@pytest.mark.parametrize(
    ("meta", "match"),
    [
        ({"subject": {"age_months": float("nan")}}, "age_months"),
        ({"subject": {"age_months": "nine"}}, "age_months"),
        ({"fps": float("inf")}, "frame rate"),
        ({"fps": "abc"}, "cannot read"),
        ({"notes": "not a list"}, "notes"),
        ({"provenance": {"x": float("nan")}}, "plain JSON"),
        ({"subject": {"shoe_size": 3}}, "cannot read"),
    ],
)
def test_canonical_meta_is_checked(meta, match, tmp_path):
    with pytest.raises(InputError, match=match):
        read_input(_canonical(tmp_path / "m.npz", meta=meta))


def test_generic_arrays_with_bad_values(tmp_path):
    rng = np.random.default_rng(3)
    arr = rng.uniform(-0.3, 0.3, (10, 25, 3))
    np.save(tmp_path / "inf.npy", _with(arr, (2, 2, 2), np.inf))
    with pytest.raises(InputError, match="±inf"):
        read_input(tmp_path / "inf.npy", fps=30, units="m")
    np.save(tmp_path / "big.npy", _with(arr, (2, 2, 2), 1e12))
    with pytest.raises(InputError, match="beyond"):
        read_input(tmp_path / "big.npy", fps=30, units="m")
    csv = tmp_path / "inf.csv"
    csv.write_text("time,RKnee_x,RKnee_y,RKnee_z\n0,0.1,0.2,0.3\n0.1,inf,0.2,0.3\n")
    with pytest.raises(InputError, match="±inf"):
        read_input(csv, units="m")
    # a broken time column is rebuilt from the rate (the importers' convention), never passed on
    np.savez(tmp_path / "t.npz", positions=arr, fps=30.0, timestamps=_with(np.arange(10) / 30, 4, np.nan))
    s = read_input(tmp_path / "t.npz", units="m")
    assert np.isfinite(s.timestamps).all() and (np.diff(s.timestamps) > 0).all()


def _npz_bomb(path: Path, frames: int, key: str = "positions") -> Path:
    """A small archive whose members inflate to `frames` x 25 x 3 float64 (zeros compress ~1000:1)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        with zf.open(f"{key}.npy", "w", force_zip64=True) as member:
            np.lib.format.write_array_header_1_0(member, {"descr": "<f8", "fortran_order": False, "shape": (frames, 25, 3)})
            chunk = b"\0" * (1 << 20)
            for _ in range(frames * 600 // len(chunk)):
                member.write(chunk)
    return path


def test_npz_members_are_size_checked_before_decompressing(tmp_path, monkeypatch):
    bomb = _npz_bomb(tmp_path / "bomb.npz", 600_000)  # ~360 MB inflated, well under 1 MB on disk
    assert bomb.stat().st_size < 1_000_000
    with pytest.raises(InputError, match="MiB egosim accepts"):
        read_input(bomb, fps=30)
    monkeypatch.setenv("EGOSIM_MAX_ARRAY_BYTES", str(1 << 20))  # the limit is configurable
    small = tmp_path / "small.npz"
    np.savez_compressed(small, positions=np.zeros((10_000, 25, 3)))
    with pytest.raises(InputError, match="MiB egosim accepts"):
        read_input(small, fps=30)
    with pytest.raises(InputError, match="MiB egosim accepts"):
        read_input(_canonical(tmp_path / "c.npz", frames=10_000))


def test_the_cli_says_the_same_in_one_line(tmp_path):
    import subprocess

    from egosim.testing.services import egosim_command

    path = _canonical(tmp_path / "back.npz", ts=_with(np.arange(12) / 30.0, 5, 0.0))
    out = subprocess.run([*egosim_command(), "import", str(path), "-o", str(tmp_path / "o.npz")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "timestamps must increase strictly" in lines[0], out.stderr
