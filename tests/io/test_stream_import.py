"""The chunked canonical import (`egosim.io.stream.import_canonical`, the API's upload path) against the
whole-array path it replaces (`read_input` + `save_session`): the same stored file, the same record, the same
errors, with chunks small enough that every file spans many of them; and reads that stay within the chunk."""

from __future__ import annotations

import json
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.io import read_input
from egosim.io.stream import Imported, import_canonical
from egosim.keypoints import BODY_25, INDEX
from egosim.session import FORMAT_TAG, Session, load_session, save_session

SAMPLE = Path(__file__).resolve().parents[2] / "service" / "egosim" / "samples" / "synthetic_infant.npz"
CHUNK = 4096  # 6 BODY_25 frames per chunk


def _write(path: Path, arrays: dict, meta: dict | None = None) -> Path:
    meta = {"format": FORMAT_TAG, "fps": 30.0, "source_format": "egosim", "subject": {}, "provenance": {},
            "notes": []} | (meta or {})  # fmt: skip
    with open(path, "wb") as fh:
        np.savez_compressed(fh, meta=np.array(json.dumps(meta)), **arrays)
    return path


def _base(frames: int = 40, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    return {"positions": rng.normal(0, 0.2, (frames, 25, 3)), "confidence": rng.uniform(0.2, 1, (frames, 25)).astype(np.float32),
            "timestamps": np.arange(frames) / 30.0, "names": np.array(BODY_25)}  # fmt: skip


def _old(path: Path, out: Path, age_months: float | None = None) -> Imported:
    """What the upload route did before: the whole-array importer, then save_session."""
    session = read_input(path, age_months=age_months)
    assert isinstance(session, Session)
    save_session(session, out)
    return Imported.of(session)


def _route(path: Path, out: Path) -> Imported:
    """What the upload route does now: the chunked import, or the whole-array importer for other layouts."""
    return import_canonical(path, out, chunk_bytes=CHUNK) or _old(path, out)


def _same(path: Path, tmp_path: Path, age_months: float | None = None) -> Imported:
    old, new = tmp_path / "old.npz", tmp_path / "new.npz"
    expected = _old(path, old, age_months)
    got = import_canonical(path, new, age_months=age_months, chunk_bytes=CHUNK)
    assert got == expected
    a, b = load_session(old), load_session(new)
    np.testing.assert_array_equal(a.positions, b.positions)  # NaN where NaN, bit for bit elsewhere
    np.testing.assert_array_equal(a.confidence, b.confidence)
    assert a.confidence.dtype == b.confidence.dtype == np.float32
    np.testing.assert_array_equal(a.timestamps, b.timestamps)
    assert (a.names, a.fps, a.source_format, a.subject, a.provenance, a.notes) == (
        b.names, b.fps, b.source_format, b.subject, b.provenance, b.notes)  # fmt: skip
    with zipfile.ZipFile(new) as zf:
        assert sorted(zf.namelist()) == sorted(["meta.npy", "positions.npy", "confidence.npy", "timestamps.npy", "names.npy"])
    assert not list(tmp_path.glob("new.npz.*")), "scratch files left behind"
    return got


def test_bundled_sample_matches_the_whole_array_import(tmp_path):
    got = _same(SAMPLE, tmp_path)
    assert got.frames == load_session(SAMPLE).n_frames > 100 * CHUNK // 600
    _same(SAMPLE, tmp_path, age_months=7.5)


def test_normalisation_across_chunks_matches(tmp_path):
    """Gaps, half-missing points, confidence on missing points, NaN and out-of-range confidence, missing Neck
    and MidHip (derived), other dtypes — scattered over many chunks."""
    arrays = _base(61)
    p, c = arrays["positions"], arrays["confidence"]
    p[7, 3, 1] = np.nan  # one coordinate missing: the whole point is
    p[13:20, 5] = np.nan  # a gap that crosses a chunk boundary, confidence still set
    c[22, 4] = np.nan
    c[30, 6] = 0.0  # zero confidence: the point is missing
    c[33, 8] = 1.7  # clipped, with a note
    c[45, 9] = -0.3  # negative: missing
    p[:, INDEX["Neck"]] = np.nan  # derived as the shoulders' midpoint everywhere
    p[50:, INDEX["MidHip"]] = np.nan
    p[52, INDEX["RHip"]] = np.nan  # ... except where a hip is missing too
    path = _write(tmp_path / "in.npz", arrays, {"provenance": {"tool": "x"}, "source_format": "unknown"})
    got = _same(path, tmp_path)
    assert any("Neck derived" in n for n in got.notes) and any("clipped" in n for n in got.notes)
    assert got.source_format == "egosim"
    arrays["positions"] = p.astype(">f4")  # big-endian float32
    arrays["confidence"] = (np.nan_to_num(c) * 100).astype(np.int16) / 100
    _same(_write(tmp_path / "in2.npz", arrays, {"subject": {"age_months": 5, "height_m": 0.6}}), tmp_path)


def test_keypoints_in_another_order_or_missing_are_reordered(tmp_path):
    """Also Fortran-order members: fancy indexing gives a column-contiguous confidence, which numpy stores so."""
    arrays = _base(25)
    order = [BODY_25.index(n) for n in reversed(BODY_25) if n not in ("LEye", "MidHip")]
    arrays["positions"] = arrays["positions"][:, order]
    arrays["confidence"] = arrays["confidence"][:, order]
    arrays["names"] = np.array([BODY_25[i] for i in order])
    assert arrays["confidence"].flags.f_contiguous and not arrays["confidence"].flags.c_contiguous
    got = _same(_write(tmp_path / "in.npz", arrays), tmp_path)
    assert got.keypoints == 24  # LEye absent; MidHip derived from the hips
    arrays["positions"] = np.asfortranarray(arrays["positions"])
    _same(_write(tmp_path / "in2.npz", arrays), tmp_path)


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda a: a["positions"].__setitem__((20, 3, 2), np.inf), "positions hold ±inf (first at index [20, 3, 2])"),
        (lambda a: a["confidence"].__setitem__((31, 2), -np.inf), "confidence values hold ±inf (first at index [31, 2])"),
        (lambda a: a["positions"].__setitem__((27, 4, 0), 3e4), "positions reach 3e+04 (first at frame 27)"),
        (lambda a: a["positions"].__setitem__(slice(None), np.nan), "every keypoint is missing"),
        (lambda a: a["confidence"].__setitem__(slice(None), 0.0), "no keypoint has a position and a confidence"),
        (lambda a: a["confidence"].__setitem__(slice(None), np.nan), "no keypoint has a position and a confidence"),
        (lambda a: a["timestamps"].__setitem__(33, np.nan), "timestamps must be finite, frame 33 is nan"),
        (lambda a: a["timestamps"].__setitem__(12, 0.0), "frame 12 (0 s) does not come after frame 11"),
        (lambda a: a["timestamps"].__setitem__(slice(6, None), a["timestamps"][6:] - 0.2), "frame 6 (0"),
        (lambda a: a["timestamps"].__setitem__(-1, 2e7), "timestamps span 2e+07 s"),
    ],
)
def test_bad_values_are_refused_with_the_same_message(tmp_path, change, message):
    arrays = _base(40)
    change(arrays)
    path = _write(tmp_path / "bad.npz", arrays)
    with pytest.raises(InputError) as old:
        read_input(path)
    with pytest.raises(InputError) as new:
        import_canonical(path, tmp_path / "out.npz", chunk_bytes=CHUNK)  # these are all the chunked path's
    assert message in str(new.value)
    assert str(new.value) == str(old.value)
    assert not list(tmp_path.glob("out.npz*")), "nothing is left of a refused file"


@pytest.mark.parametrize(
    "meta, message",
    [({"fps": 5e6}, "frame rate must be a positive number up to 1e6"),
     ({"subject": {"age_months": 900}}, "subject age_months must be a number in [0, 600]"),
     ({"subject": {"height_m": "tall"}}, "subject height_m must be a number"),
     ({"provenance": {"big": "x" * (1 << 20)}}, "more than 1048576")],
)  # fmt: skip
def test_bad_metadata_is_refused_with_the_same_message(tmp_path, meta, message):
    path = _write(tmp_path / "bad.npz", _base(20), meta)
    with pytest.raises(InputError) as old:
        read_input(path)
    with pytest.raises(InputError) as new:
        _route(path, tmp_path / "out.npz")
    assert message in str(new.value)
    assert str(new.value) == str(old.value)


def test_other_layouts_are_left_to_the_whole_array_importers(tmp_path):
    arrays = _base(10)
    cases = {
        "no timestamps": _write(tmp_path / "t.npz", {k: v for k, v in arrays.items() if k != "timestamps"}),
        "names outside BODY_25": _write(tmp_path / "n.npz", dict(arrays, names=np.array(["Foo", *BODY_25[1:]]))),
        "meta not a dict": _write(tmp_path / "m.npz", arrays, {"notes": "not a list"}),
        "fps missing": _write(tmp_path / "fps.npz", arrays, {"fps": None}),
        "2D": tmp_path / "2d.npz",
    }
    with open(cases["2D"], "wb") as fh:
        np.savez(fh, meta=np.array("{}"), pixels=np.zeros((1, 3, 25, 2)), positions=np.zeros((3, 25, 3)))
    np.save(tmp_path / "plain.npy", arrays["positions"])
    cases["not a zip"] = tmp_path / "plain.npy"
    for what, path in cases.items():
        assert import_canonical(path, tmp_path / "out.npz", chunk_bytes=CHUNK) is None, what
        assert not (tmp_path / "out.npz").exists()


def test_the_archive_limit_applies_before_anything_is_inflated(tmp_path, monkeypatch):
    monkeypatch.setenv("EGOSIM_MAX_ARRAY_BYTES", str(50_000))
    path = _write(tmp_path / "big.npz", _base(100))  # ~70 KB inflated
    reads = []
    original = zipfile.ZipExtFile.read
    monkeypatch.setattr(zipfile.ZipExtFile, "read", lambda self, n=-1: reads.append(n) or original(self, n))
    with pytest.raises(InputError, match="more than the 0 MiB egosim accepts"):
        import_canonical(path, tmp_path / "out.npz")
    assert reads == [], "members were read before the declared sizes were checked"


def test_members_are_read_in_bounded_pieces(tmp_path, monkeypatch):
    """Never one read of a whole array: every read of a member is at most one chunk, whatever the session's size."""
    frames = 3000  # 1.8 MB of positions, 300 KB of confidence
    arrays = _base(frames)
    path = _write(tmp_path / "in.npz", arrays)
    reads: list[int] = []
    original = zipfile.ZipExtFile.read

    def counted(self, n=-1):
        data = original(self, n)
        reads.append(len(data))
        return data

    monkeypatch.setattr(zipfile.ZipExtFile, "read", counted)
    chunk = 64 * 1024
    got = import_canonical(path, tmp_path / "out.npz", chunk_bytes=chunk)
    assert got is not None and got.frames == frames
    assert max(reads) <= chunk, f"a read of {max(reads)} bytes (chunk {chunk})"
    assert sum(reads) >= frames * 25 * 3 * 8, "the positions were not all read"
    monkeypatch.setattr(zipfile.ZipExtFile, "read", original)
    np.testing.assert_array_equal(load_session(tmp_path / "out.npz").positions, replace(load_session(path)).positions)
