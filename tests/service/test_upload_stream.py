"""Canonical uploads through the chunked import (`egosim.io.stream`): stored normalised, bad values a 422 that
names the client's file and the field, and a refused upload leaves nothing behind and takes nothing away."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from egosim.keypoints import BODY_25, INDEX
from egosim.session import FORMAT_TAG, load_session

FRAMES = 40_000  # ~6 chunks of positions: the bad values below sit past the first one


def _canonical(path: Path, change=None, meta: dict | None = None) -> Path:
    positions = np.tile(np.linspace(0.0, 0.5, 75).reshape(1, 25, 3), (FRAMES, 1, 1))
    positions[:, :, 0] += (np.arange(FRAMES) % 7)[:, None] * 1e-3  # moves a little, compresses well
    arrays = {"positions": positions, "confidence": np.full((FRAMES, 25), 0.9, np.float32),
              "timestamps": np.arange(FRAMES) / 30.0, "names": np.array(BODY_25)}  # fmt: skip
    if change:
        change(arrays)
    record = {"format": FORMAT_TAG, "fps": 30.0, "source_format": "egosim", "subject": {}, "provenance": {},
              "notes": []} | (meta or {})  # fmt: skip
    with open(path, "wb") as fh:
        np.savez_compressed(fh, meta=np.array(json.dumps(record)), **arrays)
    return path


def _root(embedded) -> Path:
    return next(p for p in Path(embedded.settings.data_dir).rglob("sessions") if (p.parent / "uploads").is_dir()).parent


def _stored(embedded) -> list[Path]:
    return sorted((_root(embedded) / "sessions").glob("*"))


def _leftovers(embedded) -> list[Path]:
    return list((_root(embedded) / "uploads").rglob("*"))


def test_canonical_upload_is_checked_and_stored_normalised(embedded, upload_file, tmp_path):
    def gaps(a):
        a["positions"][:, INDEX["Neck"]] = np.nan  # derived from the shoulders
        a["positions"][30_000:30_010, INDEX["LWrist"], 1] = np.nan  # half a point: missing, its confidence 0

    path = _canonical(tmp_path / "gaps.npz", gaps)
    with embedded.client() as client:
        answer = upload_file(client, path, age_months=7)
        assert answer.status_code == 201, answer.text
        body = answer.json()
        record = client.get(f"/api/v1/sessions/{body['id']}").json()
    assert body["frames"] == FRAMES and body["keypoints"] == 25 and record["age_months"] == 7
    stored = load_session(_root(embedded) / "sessions" / f"{body['id']}.npz")
    assert np.isfinite(stored.positions[:, INDEX["Neck"]]).all()
    assert np.isnan(stored.positions[30_000:30_010, INDEX["LWrist"]]).all()
    assert (stored.confidence[30_000:30_010, INDEX["LWrist"]] == 0).all()
    assert stored.subject.age_months == 7 and any("Neck derived" in n for n in stored.notes)
    assert _leftovers(embedded) == []


@pytest.mark.parametrize(
    "change, field",
    [
        (lambda a: a["positions"].__setitem__((25_000, 3, 1), np.inf), "positions hold ±inf (first at index [25000, 3, 1])"),
        (lambda a: a["confidence"].__setitem__((39_999, 0), np.inf), "confidence values hold ±inf"),
        (lambda a: a["positions"].__setitem__((31_000, 2, 2), 5e5), "positions reach 5e+05 (first at frame 31000)"),
        (lambda a: a["timestamps"].__setitem__(36_000, 1.0), "timestamps must increase strictly, but frame 36000"),
        (lambda a: a["timestamps"].__setitem__(20_000, np.nan), "timestamps must be finite, frame 20000 is nan"),
    ],
)
def test_bad_values_are_a_422_naming_the_field_and_nothing_is_lost(embedded, upload_file, tmp_path, change, field):
    with embedded.client() as client:
        kept = upload_file(client, _canonical(tmp_path / "good.npz", meta={"notes": [str(tmp_path)]}))
        assert kept.status_code in (200, 201), kept.text
        before, files = client.get("/api/v1/sessions").json()["count"], _stored(embedded)
        answer = upload_file(client, _canonical(tmp_path / "bad.npz", change))
        assert answer.status_code == 422, answer.text
        detail = answer.json()["detail"]
        assert detail.startswith("bad.npz: ") and field in detail, detail
        assert "/" not in detail.split(": ", 1)[1].replace("mm|cm|m", ""), f"a server path in {detail!r}"
        assert client.get("/api/v1/sessions").json()["count"] == before
        assert client.get(f"/api/v1/sessions/{kept.json()['id']}").status_code == 200
    assert _stored(embedded) == files, "a refused upload stored or removed a file"
    assert _leftovers(embedded) == []
