"""Decoding (PyAV): containers and codecs, presentation times as stored, rotation metadata, bad files."""

from __future__ import annotations

import struct
from fractions import Fraction

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.video.decode import VideoReader, is_video_path, probe

from .conftest import write_video


def pattern(i: int, w: int = 64, h: int = 48) -> np.ndarray:
    """A grey frame with a white block in the top-left corner and a moving bar (so frames differ)."""
    rgb = np.full((h, w, 3), 60, dtype=np.uint8)
    rgb[:16, :16] = 255
    rgb[h - 8 :, (4 * i) % w : (4 * i) % w + 4] = 200
    return rgb


def set_mp4_rotation(path, degrees_clockwise: int) -> None:
    """Write a rotation into the MP4 track header's display matrix (as a phone does for a portrait clip)."""
    data = bytearray(path.read_bytes())
    at = data.find(b"tkhd")
    assert at > 0
    version = data[at + 4]
    matrix_at = at + 4 + 4 + (32 if version == 1 else 20) + 8 + 8
    one, minus, zero = 0x00010000, 0xFFFF0000, 0
    c, s = {90: (0, 1), 180: (-1, 0), 270: (0, -1)}[degrees_clockwise]
    fixed = lambda v: {1: one, -1: minus, 0: zero}[v]  # noqa: E731
    values = [fixed(c), fixed(s), 0, fixed(-s), fixed(c), 0, 0, 0, 0x40000000]
    data[matrix_at : matrix_at + 36] = struct.pack(">9I", *values)
    path.write_bytes(bytes(data))


@pytest.mark.parametrize(("name", "codec", "decoder"), [
    ("a.mp4", "libx264", "h264"), ("b.webm", "libvpx-vp9", "vp9"), ("c.mkv", "libx264", "h264"),
    ("d.avi", "mpeg4", "mpeg4"), ("e.mp4", "libx265", "hevc"), ("f.mkv", "libsvtav1", "av1"),
])  # fmt: skip
def test_containers_and_codecs(tmp_path, name, codec, decoder):
    frames = [pattern(i) for i in range(12)]
    path = write_video(tmp_path / name, frames, codec=codec, fps=25)
    with VideoReader(path) as video:
        got = list(video.frames())
        info = video.info
    assert len(got) == 12
    assert (info.width, info.height, info.rotation) == (64, 48, 0)
    assert decoder in info.codec  # e.g. "libdav1d" or "av1" for AV1
    assert info.fps == pytest.approx(25.0)
    times = np.array([t for _, t in got])
    np.testing.assert_allclose(times - times[0], np.arange(12) / 25.0, atol=1e-3)
    rgb = got[3][0]
    assert rgb.shape == (48, 64, 3) and rgb.dtype == np.uint8
    assert rgb[:12, :12].mean() > 200 and rgb[20:30, 30:60].mean() < 110  # the block stays where it was drawn


def test_presentation_times_are_the_containers(tmp_path):
    """Irregular frame times (a dropped frame, a late start) come back as stored, not as i / fps."""
    tb = Fraction(1, 1000)
    pts = [500, 533, 567, 633, 667, 700]  # starts at 0.5 s, frame at 0.6 s missing
    path = write_video(tmp_path / "vfr.mkv", [pattern(i) for i in range(6)], fps=30, pts=pts, time_base=tb)
    with VideoReader(path) as video:
        times = [t for _, t in video.frames()]
    np.testing.assert_allclose(times, np.array(pts) / 1000.0, atol=1.5e-3)


@pytest.mark.parametrize("degrees", [90, 180, 270])
def test_rotation_metadata_honoured(tmp_path, degrees):
    path = write_video(tmp_path / "phone.mp4", [pattern(i) for i in range(4)], fps=30)
    set_mp4_rotation(path, degrees)
    info = probe(path)
    assert info.rotation == (360 - degrees) % 360  # counter-clockwise quarter turns applied
    with VideoReader(path) as video:
        rgb, _ = next(video.frames())
    expected = np.rot90(pattern(0), k=-degrees // 90)  # the stored picture turned clockwise, as players show it
    assert rgb.shape == expected.shape
    assert (info.width, info.height) == (expected.shape[1], expected.shape[0])
    bright = np.argwhere(rgb.mean(axis=2) > 200)
    want = np.argwhere(expected.mean(axis=2) > 250)
    assert np.abs(bright.mean(axis=0) - want.mean(axis=0)).max() < 3


def test_unreadable_and_missing(tmp_path):
    bad = tmp_path / "notes.mp4"
    bad.write_text("this is not a video\n")
    with pytest.raises(InputError, match="not a readable video"):
        VideoReader(bad)
    with pytest.raises(InputError, match="no such video file"):
        VideoReader(tmp_path / "missing.mp4")
    empty = tmp_path / "empty.mkv"
    empty.write_bytes(b"")
    with pytest.raises(InputError):
        VideoReader(empty)


def test_unsupported_codec(tmp_path):
    """A Matroska video track whose codec no decoder knows (its codec id rewritten)."""
    path = write_video(tmp_path / "odd.mkv", [pattern(i) for i in range(5)])
    data = path.read_bytes()
    assert data.count(b"V_MPEG4/ISO/AVC") == 1
    path.write_bytes(data.replace(b"V_MPEG4/ISO/AVC", b"V_QQQQQ/ISO/ZZZ"))
    with pytest.raises(InputError, match="unsupported codec"):
        VideoReader(path)


def test_audio_only_has_no_video_stream(tmp_path):
    import av

    path = tmp_path / "sound.mka"
    with av.open(str(path), mode="w") as out:
        stream = out.add_stream("pcm_s16le", rate=8000)
        frame = av.AudioFrame.from_ndarray(np.zeros((1, 800), dtype=np.int16), format="s16", layout="mono")
        frame.sample_rate = 8000
        for packet in stream.encode(frame):
            out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
    with pytest.raises(InputError, match="no video stream"):
        VideoReader(path)


def test_video_names():
    assert is_video_path("cam01.MP4") and is_video_path("x/y.webm") and not is_video_path("cam01_json")
