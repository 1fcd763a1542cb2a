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
    assert np.array_equal(rebuilt.series["position_error"].values, built.series["position_error"].values, equal_nan=True)
    assert views.load_view(stored[0], mcap) is not None


def test_old_formats_are_not_read(mimo_job, tmp_path, monkeypatch):
    from egosim.dashboard import views

    _, files = mimo_job
    report = json.loads((files / "report.json").read_text())
    views.ViewCache().get(("job", "1" * 64), files / "streams.mcap", report, tmp_path)
    stored = next(tmp_path.glob("*.view.npz"))
    assert views.load_view(stored, files / "streams.mcap") is not None
    monkeypatch.setattr(views, "VIEW_FORMAT", views.VIEW_FORMAT + 1)
    assert views.load_view(stored, files / "streams.mcap") is None
