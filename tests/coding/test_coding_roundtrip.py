"""Writers: a coding written by each writer and read back gives the same episodes (limbs, paths, onset and
offset at frame precision); a file an expert reviewed imports as source="reviewed"."""

from __future__ import annotations

import csv
import json
import tempfile
from pathlib import Path

import pytest
from egosim.annotation.episodes import REGARD, Coding, Episode
from egosim.bodymap import LIMBS, LOCATIONS
from egosim.coding import read_coding, write_datavyu, write_plain_csv, write_tinytouch
from egosim.coding.tinytouch import parse_version
from egosim.coding.zones import clicks_in_default_template
from egosim.errors import InputError
from hypothesis import given, settings
from hypothesis import strategies as st

NO_EAR = [x for x in LOCATIONS if not x.startswith("16")]  # since v6.2 the ear shares W/X with the face


def key(coding: Coding, fps: float) -> list[tuple]:
    return sorted((e.kind, e.limb, round(e.onset_s * fps), round(e.offset_s * fps), e.locations) for e in coding.episodes)


def _path(draw, locations: list[str]) -> tuple[str, ...]:
    items = draw(st.lists(st.sampled_from(locations), min_size=1, max_size=5))
    return tuple(x for i, x in enumerate(items) if i == 0 or items[i - 1] != x)


@st.composite
def codings(draw, locations: list[str], regard: bool = False) -> tuple[Coding, int]:
    """Episodes of all four limbs at whole frames; per limb they neither overlap nor touch."""
    fps = draw(st.sampled_from([25.0, 30.0, 29.97, 50.0]))
    n_frames = draw(st.integers(2, 240))
    episodes = []
    for limb in LIMBS:
        k = draw(st.integers(0, min(4, n_frames // 2)))
        bounds = sorted(draw(st.sets(st.integers(0, n_frames - 1), min_size=2 * k, max_size=2 * k)))
        for on, off in zip(bounds[::2], bounds[1::2]):
            episodes.append(Episode(limb, on / fps, off / fps, _path(draw, locations)))
    if regard:
        for hand in ("LH", "RH"):
            if draw(st.booleans()):
                on = draw(st.integers(0, n_frames - 2))
                episodes.append(Episode(hand, on / fps, draw(st.integers(on, n_frames - 1)) / fps, (), kind=REGARD))
    return Coding(episodes, fps=fps), n_frames


@settings(max_examples=60, deadline=None)
@given(codings(NO_EAR))
def test_tinytouch_round_trip(drawn) -> None:
    coding, n_frames = drawn
    with tempfile.TemporaryDirectory() as tmp:
        report = write_tinytouch(coding, Path(tmp) / "review_export.csv", fps=coding.fps, n_frames=n_frames)
        back = read_coding([Path(tmp) / "review_export.csv"], source="reviewed")
    assert key(back, coding.fps) == key(coding, coding.fps)
    assert back.fps == coding.fps and back.source == "reviewed"
    assert back.meta["convention"] == "letters" and back.meta["template"] == "letters"
    assert report["episodes"] == len(coding.episodes) and report["stretched_to_one_frame"] == 0


@settings(max_examples=60, deadline=None)
@given(codings(list(LOCATIONS)))
def test_datavyu_round_trip(drawn) -> None:
    coding, _ = drawn
    with tempfile.TemporaryDirectory() as tmp:
        files = write_datavyu(coding, tmp, "session.csv_locations")
        back = read_coding(files, fps=coding.fps, source="reviewed")
    assert [f.name for f in files] == [f"session.csv_locations_{limb}.csv" for limb in LIMBS]
    assert key(back, coding.fps) == key(coding, coding.fps)
    assert back.format == "datavyu"


@settings(max_examples=60, deadline=None)
@given(codings(list(LOCATIONS), regard=True))
def test_plain_csv_round_trip(drawn) -> None:
    coding, _ = drawn
    with tempfile.TemporaryDirectory() as tmp:
        path = write_plain_csv(coding, Path(tmp) / "truth.csv")
        back = read_coding([path])
    assert key(back, coding.fps) == key(coding, coding.fps)
    assert back.fps == coding.fps  # kept in the '# fps:' line


def _hand_made(fps: float = 25.0) -> Coding:
    """Paths, both hands and feet, the back of the head, episodes on the very first and last frame."""
    f = 1 / fps
    return Coding([
        Episode("LH", 0.0, 10 * f, ("5L", "6L", "5L")),
        Episode("RH", 0.0, 2 * f, ("13BR", "17BR", "13BL", "17BL", "6R")),  # 5 points in 2 frames: packed
        Episode("LF", 20 * f, 35 * f, ("1R",)),
        Episode("RF", 20 * f, 35 * f, ("1L",)),
        Episode("RH", 40 * f, 49 * f, ("7L", "8L", "9L", "10L")),  # ends on the last frame
        Episode("LH", 49 * f, 49 * f, ("11L", "13L")),  # starts on the last frame, zero frames
    ], fps=fps)  # fmt: skip


@pytest.mark.parametrize("writer", ["tinytouch", "datavyu", "plain"])
def test_hand_made_round_trip(tmp_path: Path, writer: str) -> None:
    coding = _hand_made()
    if writer == "tinytouch":
        write_tinytouch(coding, tmp_path / "a_export.csv", fps=25.0, n_frames=50)
        back = read_coding([tmp_path / "a_export.csv"])
    elif writer == "datavyu":
        back = read_coding(write_datavyu(coding, tmp_path, "a"), fps=25)
    else:
        back = read_coding([write_plain_csv(coding, tmp_path / "a.csv")])
    assert key(back, 25.0) == key(coding, 25.0)


def test_tinytouch_layout_and_zone_positions(tmp_path: Path) -> None:
    """Letters per touch-coding.md §1.3 and X/Y inside the zone drawn on the ≥ 6.2 side: the left hand (7L)
    is M at image right (x 319), the right hand N at image left (x 45)."""
    path = tmp_path / "z_export.csv"
    coding = Coding([Episode("RH", 0.0, 0.4, ("7L", "7R", "1L", "13BL", "17BR", "16R"))], fps=25.0)
    report = write_tinytouch(coding, path, fps=25.0, n_frames=20)
    rows = list(csv.DictReader(path.open()))
    assert list(rows[0])[:6] == ["Frame", "Time_ms", "LH_X", "LH_Y", "LH_Onset", "LH_Zones"]
    assert len(rows) == 20 and rows[1]["Time_ms"] == "40.0"
    on = rows[0]
    assert (on["RH_Onset"], json.loads(on["RH_Zones"]), on["RH_X"], on["RH_Y"]) == ("ON", [["M"]], "319", "428")
    points = [(r["RH_X"], r["RH_Y"], json.loads(r["RH_Zones"])[0][0]) for r in rows[1:10] if r["RH_Onset"]]
    assert points == [("45", "428", "N"), ("232", "639", "A"), ("387", "155", "WB"), ("323", "78", "ZB")]
    off = rows[10]  # the ear 16R: X (face incl. ear, image left), at the ear's own centroid
    assert (off["RH_Onset"], json.loads(off["RH_Zones"]), off["RH_X"], off["RH_Y"]) == ("OFF", [["X"]], "103", "139")
    assert report["ear_written_as_face"] == 1
    sidecar = json.loads((tmp_path / "z_metadata.json").read_text())
    assert parse_version(sidecar["Program Version"]) >= (6, 2) and sidecar["Frame Rate"] == 25.0
    assert read_coding([path]).episodes[0].locations == ("7L", "7R", "1L", "13BL", "17BR", "13R")


def test_written_clicks_lie_in_their_zones(tmp_path: Path) -> None:
    """Every front location's written X/Y falls inside its letter's default-template mask box."""
    front = [x for x in LOCATIONS if "B" not in x]
    coding = Coding([Episode("LH", 0.0, 2.0, tuple(front))], fps=25.0)
    write_tinytouch(coding, tmp_path / "f_export.csv", fps=25.0, n_frames=60)
    clicks = []
    for row in csv.DictReader((tmp_path / "f_export.csv").open()):
        if row["LH_Onset"]:
            xs, ys, zones = row["LH_X"].split(","), row["LH_Y"].split(","), json.loads(row["LH_Zones"])
            clicks += [(float(x), float(y), z[0]) for x, y, z in zip(xs, ys, zones)]
    assert len(clicks) == len(front)
    assert clicks_in_default_template(clicks, swapped=False) == (len(front), len(front))


def test_tinytouch_writer_refuses_what_tinytouch_cannot_hold(tmp_path: Path) -> None:
    overlapping = Coding([Episode("LH", 0.0, 0.4, ("5L",)), Episode("LH", 0.4, 0.8, ("6L",))], fps=25.0)
    with pytest.raises(InputError, match="LH episodes overlap or touch"):
        write_tinytouch(overlapping, tmp_path / "o_export.csv", fps=25.0, n_frames=100)
    too_long = Coding([Episode("RF", 0.0, 5.0, ("1L",))], fps=25.0)
    with pytest.raises(InputError, match="outside the video's frames 0–99"):
        write_tinytouch(too_long, tmp_path / "t_export.csv", fps=25.0, n_frames=100)
    with pytest.raises(InputError, match="positive fps"):
        write_tinytouch(too_long, tmp_path / "t_export.csv", fps=0, n_frames=100)


def test_tinytouch_writer_reports_what_it_changed(tmp_path: Path) -> None:
    coding = Coding([Episode("LH", 0.4, 0.4, ("5L",)), Episode("RH", 0.0, 1.0, (), kind=REGARD)], fps=25.0)
    report = write_tinytouch(coding, tmp_path / "r_export.csv", fps=25.0, n_frames=100)
    assert (report["stretched_to_one_frame"], report["skipped_hand_regard"]) == (1, 1)
    assert key(read_coding([tmp_path / "r_export.csv"]), 25.0) == [("self_touch", "LH", 10, 11, ("5L",))]


def test_datavyu_writer_layout(tmp_path: Path) -> None:
    coding = Coding([Episode("LF", 90.44, 90.84, ("1R",)), Episode("LF", 91.0, 92.0, ("3R", "2R", "1R")),
                     Episode("RH", 1.0, 2.0, ("13BL",), data={"touch_type": "c"})], fps=25.0)  # fmt: skip
    files = write_datavyu(coding, tmp_path, "AA.csv_locations")
    lf = (tmp_path / "AA.csv_locations_LF.csv").read_text().splitlines()
    assert lf == ["location_LF,touch_type_LF,touch_type_LF_onset,touch_type_LF_offset", "1R,t,90440,90840",
                  '"3R,2R,1R",c,91000,92000']  # fmt: skip
    assert (tmp_path / "AA.csv_locations_RH.csv").read_text().splitlines()[1] == "13LB,c,1000,2000"
    assert len(files) == 4


def test_real_th_coding_round_trips(exports: Path, tmp_path: Path) -> None:
    th = read_coding(sorted((exports / "tinytouch_test_TH_st-1_8w6d").glob("test*.csv")), fps=25)
    assert not any(x.startswith("16") for e in th.episodes for x in e.locations)
    write_tinytouch(th, tmp_path / "th_export.csv", fps=25.0, n_frames=th.meta["frames"])
    assert key(read_coding([tmp_path / "th_export.csv"]), 25.0) == key(th, 25.0)
    assert key(read_coding(write_datavyu(th, tmp_path, "th"), fps=25), 25.0) == key(th, 25.0)
    assert key(read_coding([write_plain_csv(th, tmp_path / "th.csv")]), 25.0) == key(th, 25.0)
