"""Hand-made files for each format and version quirk, and the error cases."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from egosim.coding import check_duration, detect_format, read_coding
from egosim.errors import InputError

LIMBS4 = ("LH", "LL", "RH", "RL")


def _csv(path: Path, preamble: list[str], rows: list[list]) -> Path:
    with path.open("w", newline="") as fh:
        fh.write("".join(line + "\n" for line in preamble))
        csv.writer(fh, lineterminator="\n").writerows(rows)
    return path


def per_limb(path: Path, clicks: dict[int, tuple[str, str, str, str]], n_frames: int, limb_part: str = "") -> Path:
    """A TinyTouch per-limb CSV: every frame a row, `clicks[frame] = (x, y, onset, zones cell text)`."""
    rows: list[list] = [["Frame", "X", "Y", "Onset", "Bodypart", "Look", "Zones", "Touch"]]
    for f in range(n_frames):
        x, y, onset, zones = clicks.get(f, ("", "", "", "[]"))
        rows.append([f, x, y, onset, limb_part if f in clicks else "", "No" if f in clicks else "", zones, ""])
    return _csv(path, [], rows)


def export_6x(path: Path, clicks: dict[tuple[int, str], tuple[str, str, str, str]], n_frames: int, *,
              version: str | None = "6.0", fps: float = 25.0, bodypart: dict[str, str] | None = None) -> Path:  # fmt: skip
    """A 6.x-layout export (Bodypart/Look per limb, Time_ms last), with a 5-line preamble when `version`."""
    header = ["Frame"]
    for limb in LIMBS4:
        header += [f"{limb}_X", f"{limb}_Y", f"{limb}_Onset", f"{limb}_Bodypart", f"{limb}_Look", f"{limb}_Zones"]
    header += ["Note", "Time_ms"]
    preamble = []
    if version:
        preamble = [f"Program Version: {version}", "Video Name: vid", "Labeling Mode: Normal", f"Frame Rate: {fps}",
                    "Zones Covered With Clothes: None", ""]  # fmt: skip
    rows: list[list] = [header]
    parts = {limb: limb for limb in LIMBS4} | (bodypart or {})
    for f in range(n_frames):
        row: list = [f]
        for limb in LIMBS4:
            x, y, onset, zones = clicks.get((f, limb), ("", "", "", []))
            row += [x, y, onset, parts[limb], "No" if onset else "", json.dumps(zones)]
        rows.append(row + ["", repr(f * 1000 / fps)])
    return _csv(path, preamble, rows)


def export_7(path: Path, clicks: dict[tuple[int, str], tuple[str, str, str, str]], n_frames: int, fps: float = 25.0,
             version: str | None = "7.5.7 (Windows)", rate: float | None = None) -> Path:  # fmt: skip
    """A v7 export (+ sidecar when `version`); zones are per-click lists."""
    header = ["Frame", "Time_ms", *(f"{limb}_{k}" for limb in LIMBS4 for k in ("X", "Y", "Onset", "Zones")), "Note"]
    rows: list[list] = [header]
    for f in range(n_frames):
        row: list = [f, repr(round(f * 1000 / fps, 3))]
        for limb in LIMBS4:
            x, y, onset, zones = clicks.get((f, limb), ("", "", "", []))
            row += [x, y, onset, json.dumps(zones)]
        rows.append(row + [""])
    _csv(path, [], rows)
    if version:
        stem = path.name.removesuffix("_export.csv")
        (path.parent / f"{stem}_metadata.json").write_text(json.dumps({"Program Version": version, "Video Name": stem,
                                                                       "Frame Rate": rate or fps}))  # fmt: skip
    return path


def frames(coding, fps=25.0):
    return [(e.limb, round(e.onset_s * fps), round(e.offset_s * fps), e.locations) for e in coding.episodes]


# --- TinyTouch pairing -----------------------------------------------------------------------------------


def test_pairing_rules(tmp_path: Path) -> None:
    """ON opens, ONs add path points, OFF closes (its zones end the path), OFF without an open episode is
    ignored, zones on a row without Onset are ignored, an open episode runs to the last frame."""
    clicks = {
        2: ("140", "384", "Off", "['5L']"),  # no open episode: ignored
        4: ("140,142", "384,390", "On", "['5L', '5L']"),
        6: ("150", "280", "On", "['6L']"),
        7: ("150", "280", "", "['6L']"),  # zones without Onset
        9: ("150", "280", "Off", "['6L']"),
        12: ("140", "384", "on", "['5L']"),  # lower case as ≤ 6.1 wrote it
        14: ("140", "384", "OFF", "['5L']"),
        17: ("140", "384", "On", "['4L']"),
    }
    coding = read_coding([per_limb(tmp_path / "vidLH.csv", clicks, 20, "LH")], fps=25)
    assert frames(coding) == [("LH", 4, 9, ("5L", "6L")), ("LH", 12, 14, ("5L",)), ("LH", 17, 19, ("4L",))]
    assert coding.episodes[0].data["onset_count"] == 2
    assert coding.episodes[2].data["open_at_end"] is True
    m = coding.meta
    assert (m["unpaired_off_rows"], m["zones_without_onset"], m["open_at_end"]) == (1, 1, 1)
    assert coding.episodes[1].duration_s == pytest.approx(2 / 25)  # OFF − ON frames, no +1


def test_duplicate_rows_are_read_once(tmp_path: Path) -> None:
    path = per_limb(tmp_path / "vidRH.csv", {1: ("222", "402", "On", "['5R']"), 3: ("222", "402", "Off", "['5R']")}, 5)
    text = path.read_text().splitlines()
    path.write_text("\n".join([text[0], text[2], *text[1:]]) + "\n")  # frame 1 twice, out of order
    coding = read_coding([path], fps=25)
    assert frames(coding) == [("RH", 1, 3, ("5R",))]
    assert coding.meta["duplicate_rows"] == 1


def test_non_body_zones_are_not_self_touch(tmp_path: Path) -> None:
    clicks = {
        1: ("330", "540", "On", "['BOX1']"), 3: ("330", "540", "Off", "['BOX2']"),  # only boxes: left out
        5: ("140", "384", "On", "['5L']"), 6: ("1", "1", "On", "['OUTSIDE']"), 8: ("1", "1", "Off", "['LINE']"),
        10: ("1", "1", "On", "['NN']"), 11: ("1", "1", "Off", "['NN']"),
    }  # fmt: skip
    coding = read_coding([per_limb(tmp_path / "vidLH.csv", clicks, 13)], fps=25)
    assert frames(coding) == [("LH", 5, 8, ("5L",))]
    assert coding.episodes[0].data["non_body"] == ["OUTSIDE", "LINE"]
    assert coding.meta["dropped_non_body_episodes"] == 2
    assert coding.meta["non_body_points_removed"] == 2


def test_unknown_zone_names_zone_file_and_line(tmp_path: Path) -> None:
    path = per_limb(tmp_path / "vidLH.csv", {3: ("1", "1", "On", "['12L']")}, 5)
    with pytest.raises(InputError) as err:
        read_coding([path], fps=25)
    message = str(err.value)
    assert "'12L'" in message and "vidLH.csv" in message and "line 5" in message and "\n" not in message


def test_bad_onset_and_bad_zone_list(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="(?i)line 3.*'maybe'"):
        read_coding([per_limb(tmp_path / "aLH.csv", {1: ("1", "1", "Maybe", "['5L']")}, 3)], fps=25)
    with pytest.raises(InputError, match="cannot read the zone list"):
        read_coding([per_limb(tmp_path / "bLH.csv", {1: ("1", "1", "On", "['5L'")}, 3)], fps=25)


def test_bad_frame_number(write) -> None:
    path = write("vidLH.csv", "Frame,X,Y,Onset,Bodypart,Look,Zones,Touch\n0,,,,,,[],\nabc,,,,,,[],")
    with pytest.raises(InputError, match="line 3: frame 'abc'"):
        read_coding([path], fps=25)


def test_limb_from_bodypart_when_the_name_has_none(tmp_path: Path) -> None:
    path = per_limb(tmp_path / "coded.csv", {1: ("232", "639", "On", "['1R']"), 2: ("232", "639", "Off", "['1R']")}, 4, "LL")
    assert frames(read_coding([path], fps=25)) == [("LF", 1, 2, ("1R",))]


# --- versions and left/right conventions -----------------------------------------------------------------


def test_v60_export_is_anatomical_and_its_bodypart_quirk_does_not_matter(tmp_path: Path) -> None:
    """The 6.0–6.1 *_export.csv swapped L/R back: the LL column is the left leg even though its Bodypart
    says LR (TinyTouch's string swap turned the original RL into LR)."""
    # X/Y are not mirrored by that swap: the anatomical 1R was clicked on the image-left foot (x ≈ 130)
    clicks = {(2, "LL"): ("130", "639", "On", ["1R"]), (5, "LL"): ("130", "639", "Off", ["1R"]),
              (3, "RH"): ("319", "428", "On", ["7L"]), (4, "RH"): ("319", "428", "Off", ["7L"])}  # fmt: skip
    path = export_6x(tmp_path / "vid_export.csv", clicks, 8, bodypart={"LL": "LR", "RL": "RR"})
    coding = read_coding([path])
    assert frames(coding) == [("LF", 2, 5, ("1R",)), ("RH", 3, 4, ("7L",))]
    assert coding.meta["convention"] == "anatomical" and coding.meta["bodypart_quirk"]["LL_Bodypart"] == ["LR"]
    assert coding.format == "tinytouch-6" and coding.meta["fps_origin"] == "preamble"


def test_v60_flipped_export_is_mirrored(tmp_path: Path) -> None:
    clicks = {(2, "LL"): ("232", "639", "On", ["1R"]), (5, "LL"): ("387", "155", "Off", ["13RB"])}
    coding = read_coding([export_6x(tmp_path / "vid_export_flipped.csv", clicks, 8)])
    assert frames(coding) == [("RF", 2, 5, ("1L", "13BL"))]
    assert coding.meta["convention"] == "mirrored"


def test_v53_export_with_11_line_preamble(write) -> None:
    """≤ 5.5: names are anatomical; the 11-line preamble is skipped by finding the Frame, line."""
    preamble = ["Program Version: 5.3", "Video Name: old", "Labeling Mode: Normal", "Frame Rate: 30.0",
                "Zones Covered With Clothes: None", "Parameter_1: P1", "Parameter_2: P2", "Parameter_3: P3",
                "LH_Parameter_1: a", "LH_Parameter_2: b", "Total Labeling Time: 0.1", ""]  # fmt: skip
    header = "Frame,LH_X,LH_Y,LH_Onset,LH_Zones,LH_Look,RH_X,RH_Y,RH_Onset,RH_Zones,RH_Look,Time_ms"
    rows = ["0,,,,[],,,,,[],,0.0", '1,,,,[],,45,428,On,"[""7L"", ""8L""]",No,33.3', "2,,,,[],,,,,[],,66.7",
            '3,,,,[],,45,428,Off,"[""7L""]",No,100.0']  # fmt: skip
    coding = read_coding([write("old_export.csv", "\n".join([*preamble, header, *rows]))])
    assert coding.fps == 30.0 and coding.format == "tinytouch-5"
    assert frames(coding, 30) == [("RH", 1, 3, ("7L", "8L", "7L"))]
    assert coding.meta["convention"] == "anatomical" and coding.meta["program_version"] == "5.3"


def _flat_per_limb(path: Path) -> Path:
    return per_limb(path, {1: ("322", "432", "On", '["7R"]'), 4: ("254", "280", "Off", '["10R"]')}, 6)


@pytest.mark.parametrize(("version", "limb", "locations", "convention"), [
    ("5.6", "RH", ("7L", "10L"), "mirrored"), ("6.1", "RH", ("7L", "10L"), "mirrored"),
    ("5.5", "LH", ("7R", "10R"), "anatomical"),
])  # fmt: skip
def test_per_limb_version_from_a_sibling_export(tmp_path: Path, version, limb, locations, convention) -> None:
    """A per-limb CSV states no version; an export of the same video beside it does (5.6 flipped the GUI)."""
    export_6x(tmp_path / "vid_export_flipped.csv", {}, 6, version=version)
    coding = read_coding([_flat_per_limb(tmp_path / "vidLH.csv")])
    assert frames(coding) == [(limb, 1, 4, locations)]
    assert coding.meta["convention"] == convention
    assert coding.meta["version_origin"] == "preamble of vid_export_flipped.csv"


def test_per_limb_in_tinytouch_layout_finds_export_folder(tmp_path: Path) -> None:
    """TinyTouch keeps per-limb data in <video>/data and exports in <video>/export."""
    (tmp_path / "vid" / "data").mkdir(parents=True)
    (tmp_path / "vid" / "export").mkdir()
    export_6x(tmp_path / "vid" / "export" / "vid_export.csv", {}, 6, version="6.0", fps=50.0)
    coding = read_coding([_flat_per_limb(tmp_path / "vid" / "data" / "vidLH.csv")])
    assert coding.meta["convention"] == "mirrored"
    assert coding.fps == 50.0 and coding.meta["fps_origin"] == "preamble of vid_export.csv"


def test_per_limb_without_any_version_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="--convention anatomical.*--convention mirrored"):
        read_coding([_flat_per_limb(tmp_path / "vidLH.csv")], fps=25)


def test_v7_export_without_sidecar_takes_fps_from_time_ms(tmp_path: Path) -> None:
    clicks = {(3, "RH"): ("176", "273", "ON", [["L"]]), (9, "RH"): ("145,170", "383,398", "OFF", [["J"], ["J"]])}
    coding = read_coding([export_7(tmp_path / "v_export.csv", clicks, 12, fps=30.0, version=None)])
    assert coding.fps == 30.0 and coding.meta["fps_origin"] == "Time_ms column"
    assert frames(coding, 30) == [("RH", 3, 9, ("6R", "5R"))]
    assert coding.format == "tinytouch-7" and coding.meta["convention"] == "letters"


def test_letters_follow_the_62_table(tmp_path: Path) -> None:
    """A = left foot … M = left hand, N = right hand, W/X = face (13), WB = left lower back of head."""
    clicks = {(1, "LH"): ("232", "639", "ON", [["A"]]), (2, "LH"): ("", "", "ON", [["B"], ["M"], ["N"]]),
              (3, "LH"): ("", "", "ON", [["W"], ["X"], ["Y"], ["Z"]]), (4, "LH"): ("", "", "OFF", [["WB"], ["ZB"]])}  # fmt: skip
    coding = read_coding([export_7(tmp_path / "l_export.csv", clicks, 6)])
    assert frames(coding)[0][3] == ("1L", "1R", "7L", "7R", "13L", "13R", "17L", "17R", "13BL", "17BR")


def test_new_template_letters(tmp_path: Path) -> None:
    """QB exists only in the new template, whose K/L = its 6 (hand) and QB/RB = back of head."""
    clicks = {(1, "RH"): ("", "", "ON", [["K"]]), (2, "RH"): ("", "", "OFF", [["QB"]])}
    coding = read_coding([export_7(tmp_path / "n_export.csv", clicks, 4)])
    assert frames(coding) == [("RH", 1, 2, ("7L", "13BL"))]
    assert coding.meta["template"] == "new-template" and "QB" in coding.meta["template_evidence"]


def test_letters_of_both_templates_are_refused(tmp_path: Path) -> None:
    clicks = {(1, "RH"): ("", "", "ON", [["W"]]), (2, "RH"): ("", "", "OFF", [["QB"]])}
    with pytest.raises(InputError, match="mixes default-template letters"):
        read_coding([export_7(tmp_path / "m_export.csv", clicks, 4)])


def test_ambiguous_letters_judged_by_clicks(tmp_path: Path) -> None:
    """A–T fit both templates: J at the belly of the default diagram is the default template's 5R; J drawn
    at the chest height is not, and the reader asks which template rather than guessing."""
    belly = {(1, "RH"): ("145", "383", "ON", [["J"]]), (3, "RH"): ("145", "390", "OFF", [["J"]])}
    coding = read_coding([export_7(tmp_path / "a_export.csv", belly, 5)])
    assert frames(coding) == [("RH", 1, 3, ("5R",))] and "2 of 2 clicks" in coding.meta["template_evidence"]
    chest = {(1, "RH"): ("150", "200", "ON", [["J"]]), (3, "RH"): ("150", "190", "OFF", [["J"]])}
    path = export_7(tmp_path / "b_export.csv", chest, 5)
    with pytest.raises(InputError, match="--template new-template"):
        read_coding([path])
    assert frames(read_coding([path], template="new-template")) == [("RH", 1, 3, ("6R",))]  # new 5 = chest


def test_numbered_new_template_needs_saying(tmp_path: Path) -> None:
    """Numbered names 1–10 fit both templates; clicks outside the default template's zones refuse."""
    path = per_limb(tmp_path / "nLH.csv", {1: ("150", "270", "On", "['5L']"), 2: ("150", "270", "Off", "['5L']")}, 4)
    with pytest.raises(InputError, match="only 0 of 2 clicks"):
        read_coding([path], fps=25)
    coding = read_coding([path], fps=25, template="new-template")
    assert frames(coding) == [("LH", 1, 2, ("6L",))]


def test_convention_for_letters_is_refused(tmp_path: Path) -> None:
    clicks = {(1, "RH"): ("", "", "ON", [["J"]]), (2, "RH"): ("", "", "OFF", [["J"]])}
    with pytest.raises(InputError, match="drop --convention"):
        read_coding([export_7(tmp_path / "c_export.csv", clicks, 4)], convention="mirrored")


def test_letters_with_an_old_version_are_refused(tmp_path: Path) -> None:
    clicks = {(1, "RH"): ("", "", "ON", [["W"]]), (2, "RH"): ("", "", "OFF", [["W"]])}
    with pytest.raises(InputError, match="letters exist from 6.2"):
        read_coding([export_7(tmp_path / "o_export.csv", clicks, 4, version="6.0")])


# --- frame rates ----------------------------------------------------------------------------------------


def test_conflicting_frame_rates(tmp_path: Path, write) -> None:
    with pytest.raises(InputError, match="says 25 fps.*--fps 30"):
        read_coding([export_6x(tmp_path / "a_export.csv", {}, 4)], fps=30)
    assert read_coding([export_6x(tmp_path / "b_export.csv", {}, 4)], fps=25.04).fps == 25.0  # TinyTouch's 0.1 rounding
    with pytest.raises(InputError, match="conflicting frame rates.*sidecar"):
        read_coding([export_7(tmp_path / "c_export.csv", {}, 40, fps=25.0, rate=30.0)])
    plain = write("gt.csv", "# fps: 30\nlimb,location,onset,offset\nLF,1R,0.1,0.5")
    lh = per_limb(tmp_path / "dLH.csv", {1: ("140", "384", "On", "['5L']")}, 3)
    (tmp_path / "d_metadata.json").write_text('{"Frame Rate": 25.0}')
    with pytest.raises(InputError, match="conflicting frame rates.*dLH.csv: 25.*gt.csv: 30"):
        read_coding([lh, plain])


# --- files that are not codings -------------------------------------------------------------------------


def test_not_a_coding(write, tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not a coding this reader knows; accepted: TinyTouch exports"):
        read_coding([write("keypoints.csv", "time,x,y\n0,1,2")])
    with pytest.raises(InputError, match="not a coding"):
        read_coding([write("other.json", '{"frames": []}')])
    with pytest.raises(InputError, match="is empty"):
        read_coding([write("empty.csv", " ")])
    with pytest.raises(InputError, match="no such file"):
        read_coding([tmp_path / "missing.csv"])
    (tmp_path / "folder").mkdir()
    with pytest.raises(InputError, match="is a folder"):
        read_coding([tmp_path / "folder"])
    with pytest.raises(InputError, match="no coding files"):
        read_coding([])


def test_bad_options() -> None:
    for kwargs, text in (({"source": "guess"}, "sources are"), ({"template": "x"}, "--template"),
                         ({"convention": "x"}, "--convention"), ({"format": "x"}, "formats are"),
                         ({"fps": -1.0}, "positive")):  # fmt: skip
        with pytest.raises(InputError, match=text):
            read_coding(["unused.csv"], **kwargs)


def test_forced_format_reads_with_that_reader(write) -> None:
    path = write("gt.txt", "limb,location,onset,offset\nLH,5L,0,1")
    assert read_coding([path], format="plain").format == "plain-csv"
    with pytest.raises(InputError, match="Datavyu columns missing|cannot tell the limb"):
        read_coding([path], format="datavyu")
    for forced, text in (("tinytouch-unified", "not a TinyTouch unified CSV"), ("tinytouch-per-limb", "gt.txt: no 'Frame,'"),
                         ("tinytouch-export", "gt.txt: no 'Frame,'"), ("tinytouch-sorted", "not valid JSON")):  # fmt: skip
        with pytest.raises(InputError, match=text):
            read_coding([path], format=forced, fps=25)


# --- Datavyu -------------------------------------------------------------------------------------------


def _datavyu(write, limb: str, rows: str, stem: str = "AA_st-2_s_s02_11w-3d_supine.csv_locations") -> Path:
    header = f"location_{limb},touch_type_{limb},touch_type_{limb}_onset,touch_type_{limb}_offset"
    return write(f"{stem}_{limb}.csv", header + "\n" + rows)


def test_datavyu_lab_layout(write) -> None:
    lh = _datavyu(write, "LH", '6R,t,1000,1480\n"3R,2R,1R",c,2000,2600\nNaN,NaN,NaN,NaN\n13LB,t,3000,3040')
    rh = _datavyu(write, "RH", '"6L,9L,6L",c,1200,2000\n8L,t,5000,5400')
    lf = _datavyu(write, "LF", "1R,t,90440,90840")
    rf = _datavyu(write, "RF", "1L,t,90440,90840")
    coding = read_coding([lh, rh, lf, rf])
    assert coding.format == "datavyu" and coding.fps is None
    eps = [(e.limb, e.onset_s, e.offset_s, e.locations, e.data.get("touch_type")) for e in coding.episodes]
    assert ("LH", 2.0, 2.6, ("3R", "2R", "1R"), "c") in eps
    assert ("RH", 1.2, 2.0, ("6L", "9L", "6L"), "c") in eps
    assert ("LH", 3.0, 3.04, ("13BL",), "t") in eps
    assert ("LF", 90.44, 90.84, ("1R",), "t") in eps and ("RF", 90.44, 90.84, ("1L",), "t") in eps
    assert coding.episode_counts() == {"LH": 3, "RH": 2, "LF": 1, "RF": 1}
    assert coding.meta["empty_cells"] == 1
    assert read_coding([lh], fps=25).fps == 25.0


def test_datavyu_errors(write) -> None:
    with pytest.raises(InputError, match="file name says RH but the columns say LH"):
        read_coding([write("x_RH.csv", "location_LH,touch_type_LH,touch_type_LH_onset,touch_type_LH_offset\n5L,t,0,40")])
    with pytest.raises(InputError, match="line 2: offset 10 ms before onset 40 ms"):
        read_coding([_datavyu(write, "LH", "5L,t,40,10", stem="b")])
    with pytest.raises(InputError, match="line 3: unknown zone 'elbow'"):
        read_coding([_datavyu(write, "RH", "5R,t,0,40\nelbow,t,80,120", stem="c")])
    with pytest.raises(InputError, match="not a time in ms"):
        read_coding([_datavyu(write, "RF", "1L,t,soon,120", stem="d")])


# --- plain CSV ------------------------------------------------------------------------------------------


def test_plain_csv(write) -> None:
    path = write("truth.csv", """# synthetic ground truth
        # fps: 30
        limb,location,onset,offset,behaviour,note
        LH,5L,1.2,1.68,touch,first
        RH,"5R;6R",3.0,4.5,,
        RH,"6R,10R",5.0,5.5,touch,
        LF,1R,0,0.5,touch,
        LH,,10.0,12.0,hand_regard,looked
        RH,13b,7,8,touch,""")
    coding = read_coding([path])
    assert coding.fps == 30.0 and coding.format == "plain-csv"
    touches = [(e.limb, e.onset_s, e.offset_s, e.locations) for e in coding.touches()]
    assert touches == [("LF", 0.0, 0.5, ("1R",)), ("LH", 1.2, 1.68, ("5L",)), ("RH", 3.0, 4.5, ("5R", "6R")),
                       ("RH", 5.0, 5.5, ("6R", "10R")), ("RH", 7.0, 8.0, ("13BL",))]  # fmt: skip
    regard = coding.regards("LH")
    assert len(regard) == 1 and regard[0].duration_s == 2.0 and regard[0].data == {"note": "looked"}
    assert coding.touches("LH")[0].data == {"note": "first"}


@pytest.mark.parametrize(("rows", "text"), [
    ("LH,5L,1,0.5", "before onset"),
    ("LF,,1,2,hand_regard", "hand regard is of a hand"),
    ("LH,5L,1,2,hand_regard", "leave location empty"),
    ("LH,,1,2,touch", "needs a location"),
    ("LH,5L,1,2,kick", "behaviour 'kick'"),
    ("XX,5L,1,2,touch", "unknown touching limb"),
    ("LH,5Q,1,2,touch", "unknown zone '5Q'"),
    ("LH,5L,-1,2,touch", "≥ 0"),
])  # fmt: skip
def test_plain_csv_errors(write, rows: str, text: str) -> None:
    path = write("bad.csv", "limb,location,onset,offset,behaviour\nLH,5L,0,1,touch\n" + rows)
    with pytest.raises(InputError, match=text) as err:
        read_coding([path])
    assert "line 3" in str(err.value)


def test_plain_csv_missing_column(write) -> None:
    with pytest.raises(InputError, match="not a coding"):
        read_coding([write("bad.csv", "limb,location,onset\nLH,5L,0")])
    with pytest.raises(InputError, match="without column.*offset"):
        read_coding([write("bad2.csv", "limb,location,onset\nLH,5L,0")], format="plain-csv")


def test_detect_formats(write, tmp_path: Path) -> None:
    assert detect_format(write("p.csv", "limb,location,onset,offset\n")) == "plain-csv"
    assert detect_format(_datavyu(write, "LH", "", stem="s")) == "datavyu"
    assert detect_format(export_6x(tmp_path / "e_export.csv", {}, 2)) == "tinytouch-export"
    assert detect_format(per_limb(tmp_path / "vLH.csv", {}, 2)) == "tinytouch-per-limb"


# --- reviewed codings and durations ---------------------------------------------------------------------


def test_reviewed_source(write) -> None:
    path = write("rev.csv", "limb,location,onset,offset\nLH,5L,0,1")
    assert read_coding([path], source="reviewed").source == "reviewed"
    assert read_coding(path).source == "manual"  # one path alone is fine too


def test_check_duration(write) -> None:
    coding = read_coding([write("d.csv", "limb,location,onset,offset\nLH,5L,0,10\nRH,5R,20,30.2")])
    check_duration(coding, 30.0)  # within the default 0.5 s
    with pytest.raises(InputError, match=r"runs to 30\.20 s but the session is 20\.00 s long"):
        check_duration(coding, 20.0)
    with pytest.raises(InputError):
        check_duration(coding, 30.0, tolerance_s=0.1)
