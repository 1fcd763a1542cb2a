"""The job view's cache (egosim.dashboard.views.ViewCache): built once, kept on disk, read back the same, and
rebuilt when the stored file is of another format or broken."""

from __future__ import annotations

import json

import numpy as np


def test_a_view_is_kept_on_disk_and_read_back_the_same(mimo_job, tmp_path):
    from egosim.dashboard import views

    _, files = mimo_job
    report = json.loads((files / "report.json").read_text())
    mcap = files / "streams.mcap"
    built = views.ViewCache().get(("job", "0" * 64), mcap, report, tmp_path)
    # the first answer holds the first paint's series; the others, and the file, follow in the background
    assert {"position_error", "keypoint_error", "joint_limits"} <= built.series.keys()
    assert {s["name"] for s in views.series_meta(built)} >= {"joint_angles", "vestibular_acc", "touch_locations",
                                                             "hand_regard", "position_error"}
    assert built.complete.wait(120) and built.error is None
    assert {"joint_angles", "vestibular_acc", "touch_locations", "hand_regard"} <= built.series.keys()
    stored = list(tmp_path.glob("*.view.npz"))
    assert [p.name for p in stored] == [f"job-{'0' * 16}.view.npz"]

    again = views.ViewCache().get(("job", "0" * 64), mcap, report, tmp_path)  # a new process, say
    assert again is not built
    assert again.series.keys() == built.series.keys()
    for name, series in built.series.items():
        assert np.array_equal(again.series[name].values, series.values, equal_nan=True), name
        assert again.series[name].meta() == series.meta()
    assert np.array_equal(again.embodiment_points, built.embodiment_points, equal_nan=True)
    assert again.episodes == built.episodes and again.topics == built.topics
    assert np.array_equal(again.flagged, built.flagged)
    # eye images and body frames still come from the MCAP
    assert views.eye_image(again, 10, "left")[0] == views.eye_image(built, 10, "left")[0]

    stored[0].write_bytes(b"not a view")  # broken: rebuilt from the streams, and stored again
    rebuilt = views.ViewCache().get(("job", "0" * 64), mcap, report, tmp_path)
    assert rebuilt.complete.wait(120)
    assert np.array_equal(rebuilt.series["position_error"].values, built.series["position_error"].values, equal_nan=True)
    assert views.load_view(stored[0], mcap) is not None


def test_old_formats_are_not_read(mimo_job, tmp_path, monkeypatch):
    from egosim.dashboard import views

    _, files = mimo_job
    report = json.loads((files / "report.json").read_text())
    assert views.ViewCache().get(("job", "1" * 64), files / "streams.mcap", report, tmp_path).complete.wait(120)
    stored = next(tmp_path.glob("*.view.npz"))
    assert views.load_view(stored, files / "streams.mcap") is not None
    monkeypatch.setattr(views, "VIEW_FORMAT", views.VIEW_FORMAT + 1)
    assert views.load_view(stored, files / "streams.mcap") is None


def test_kept_views_of_deleted_jobs_are_removed(served, mimo_job):
    from pathlib import Path

    from egosim.api.routes.views import prune_cache
    from sqlalchemy import create_engine
    from sqlalchemy.orm import Session

    job_id, _ = mimo_job
    with served.client() as api:
        assert api.get(f"/api/v1/jobs/{job_id}/view").status_code == 200
        # a series decoded after the first paint: answered once the view is complete (and kept on disk)
        assert api.get(f"/api/v1/jobs/{job_id}/view/series/vestibular_acc").status_code == 200
    data_dir = Path(served.env["EGOSIM_DATA_DIR"])
    folder = data_dir / "cache" / "views"
    ours = list(folder.glob(f"{job_id}-*.view.npz"))
    assert len(ours) == 1
    orphan = folder / f"{'f' * 32}-{'0' * 16}.view.npz"  # a job that is gone
    orphan.write_bytes(b"x")
    other = folder / "notes.txt"  # not ours to judge
    other.write_text("x")
    engine = create_engine(f"sqlite:///{data_dir / 'egosim.sqlite3'}")
    try:
        with Session(engine) as db:
            assert prune_cache(db, folder) >= 1  # (other tests' deleted sessions may have left views too)
    finally:
        engine.dispose()
    assert not orphan.exists() and ours[0].exists() and other.exists()


def test_eye_images_decode_from_every_encoding_the_writer_uses():
    """foxglove.RawImage from JSON (base64) and protobuf (bytes), rgb8 and bgr8 with row padding, and
    foxglove.CompressedImage (PNG)."""
    import base64
    import io

    from egosim.dashboard.views import decode_rgb, png
    from PIL import Image

    rng = np.random.default_rng(4)
    rgb = rng.integers(0, 255, size=(5, 7, 3), dtype=np.uint8)
    padded = np.zeros((5, 7 * 3 + 3), np.uint8)
    padded[:, :21] = rgb.reshape(5, 21)
    raw = {"width": 7, "height": 5, "encoding": "rgb8", "step": 24, "data": padded.tobytes()}
    assert np.array_equal(decode_rgb(raw), rgb)  # protobuf: bytes
    assert np.array_equal(decode_rgb({**raw, "data": base64.b64encode(padded.tobytes()).decode()}), rgb)  # JSON
    bgr = np.ascontiguousarray(rgb[..., ::-1])
    assert np.array_equal(decode_rgb({"width": 7, "height": 5, "encoding": "bgr8", "step": 21, "data": bgr.tobytes()}), rgb)
    compressed = {"format": "png", "data": png(rgb)}
    assert np.array_equal(decode_rgb(compressed), rgb)
    assert np.array_equal(np.asarray(Image.open(io.BytesIO(png(rgb)))), rgb)
