"""Every real TinyTouch file in ../shared/data/touchcoder_exports imports, with facts read off the files by hand
(frame numbers and zones quoted from their rows)."""

from __future__ import annotations

import csv
import re
import shutil
from pathlib import Path

import pytest
from egosim.annotation.summary import distributions
from egosim.coding import SIDECARS, detect_format, read_coding
from egosim.errors import InputError

TH = "tinytouch_test_TH_st-1_8w6d"
MP4 = "tinytouch_cat3_mp4_demo"
CAT3 = "tinytouch_cat3_demo"

#: file → touch episodes per limb (limbs not named: 0) and non-body episodes left out.
#: cat3*: paired by hand from the rows (see the test below each); test*: see test_counts_follow_on_off_rows.
EXPECTED = {
    f"{CAT3}/cat3_export.csv": ({"RH": 1}, 0),
    f"{CAT3}/cat3_unified.csv": ({"LH": 1}, 1),
    f"{MP4}/cat3_mp4_export.csv": ({"RH": 11, "LF": 3}, 0),
    f"{MP4}/cat3_mp4_export_flipped.csv": ({"RH": 4, "LF": 2}, 1),
    f"{MP4}/cat3_mp4LH.csv": ({"RH": 1}, 0),
    f"{MP4}/cat3_mp4RH.csv": ({"LH": 1}, 0),
    f"{MP4}/sorted_touch_metadata/LH_1.json": ({}, 1),
    f"{MP4}/sorted_touch_metadata/LL_1.json": ({}, 1),
    f"{MP4}/sorted_touch_metadata/RH_1.json": ({}, 1),
    f"{TH}/testLH.csv": ({"LH": 87}, 0),
    f"{TH}/testRH.csv": ({"RH": 81}, 0),
    f"{TH}/testLL.csv": ({"LF": 19}, 0),
    f"{TH}/testRL.csv": ({"RF": 20}, 0),
    f"{TH}/TH_st-1_s_s07_8w-6d_carseatlookingLH.csv": ({}, 0),
    f"{TH}/TH_st-1_s_s07_8w-6d_carseatlookingRH.csv": ({}, 0),
    f"{TH}/TH_st-1_s_s07_8w-6d_carseatlookingLL.csv": ({}, 0),
    f"{TH}/TH_st-1_s_s07_8w-6d_carseatlookingRL.csv": ({}, 0),
    f"{TH}/TH_st-1_s_s07_8w-6d_carseatlooking.csv": ({}, 0),
}
#: sidecars: they import together with the coding next to them.
SIDECAR_OF = {
    f"{CAT3}/cat3_metadata.json": f"{CAT3}/cat3_export.csv",
    f"{MP4}/cat3_mp4_metadata.json": f"{MP4}/cat3_mp4_export.csv",
    f"{MP4}/cat3_mp4_notes.csv": f"{MP4}/cat3_mp4_export.csv",
    f"{MP4}/cat3_mp4_limb_parameters.csv": f"{MP4}/cat3_mp4_export.csv",
}


def _frames(coding, fps=25.0):
    return [(e.limb, round(e.onset_s * fps), round(e.offset_s * fps), e.locations) for e in coding.episodes]


def test_every_shared_file_is_known(exports: Path) -> None:
    """A new file in shared must be added to this table (and so be checked)."""
    found = {str(p.relative_to(exports)) for p in exports.rglob("*") if p.is_file() and p.name != "README.md"}
    assert found == set(EXPECTED) | set(SIDECAR_OF)


@pytest.mark.parametrize("rel", sorted(EXPECTED))
def test_every_real_coding_imports(exports: Path, rel: str) -> None:
    counts, dropped = EXPECTED[rel]
    coding = read_coding([exports / rel], fps=25)
    assert coding.fps == 25.0
    assert coding.episode_counts() == {"LH": 0, "RH": 0, "LF": 0, "RF": 0, **counts}
    assert coding.meta.get("dropped_non_body_episodes", 0) == dropped
    assert coding.source == "manual"
    assert coding.format.startswith("tinytouch-")


@pytest.mark.parametrize("rel", sorted(SIDECAR_OF))
def test_sidecars_import_with_their_coding(exports: Path, rel: str) -> None:
    assert detect_format(exports / rel) in SIDECARS
    coding = read_coding([exports / rel, exports / SIDECAR_OF[rel]])
    assert Path(rel).name in coding.meta["sidecars"]
    with pytest.raises(InputError, match="no coding among the files"):
        read_coding([exports / rel])


def test_notes_and_limb_parameters_are_kept(exports: Path) -> None:
    coding = read_coding([exports / MP4 / "cat3_mp4_export.csv", exports / MP4 / "cat3_mp4_notes.csv",
                          exports / MP4 / "cat3_mp4_limb_parameters.csv"])  # fmt: skip
    assert {"frame": "77", "note": "test77"} in coding.meta["notes"]
    assert {"Limb": "LH", "Frame": "78", "Parameter": "Parameter_2", "State": "ON"} in coding.meta["limb_parameters"]


def _independent_count(path: Path) -> int:
    """Episodes by TinyTouch's rule from the Onset column alone (ON opens, OFF closes, open runs to the end)."""
    n, open_ = 0, False
    for row in csv.DictReader(path.open()):
        onset = (row.get("Onset") or "").upper()
        if onset == "ON" and not open_:
            open_ = True
        elif onset == "OFF" and open_:
            n, open_ = n + 1, False
    return n + open_


@pytest.mark.parametrize("name", ["testLH.csv", "testRH.csv", "testLL.csv", "testRL.csv"])
def test_counts_follow_on_off_rows(exports: Path, name: str) -> None:
    rel = f"{TH}/{name}"
    assert sum(EXPECTED[rel][0].values()) == _independent_count(exports / rel)


def test_th_mutual_foot_contacts(exports: Path) -> None:
    """testLL: 62 On 1R … 77 Off, 88 On 1R … 102 Off; testRL the same frames on 1L: each foot on the other."""
    coding = read_coding([exports / TH / "testLL.csv", exports / TH / "testRL.csv"], fps=25)
    eps = _frames(coding)
    for start, end in ((62, 77), (88, 102)):
        assert ("LF", start, end, ("1R",)) in eps
        assert ("RF", start, end, ("1L",)) in eps
    assert ("LF", 8112, 8119, ("1R",)) in eps  # the last pair in testLL.csv
    assert coding.meta["convention"] == "anatomical"
    assert "Python-repr" in coding.meta["convention_reason"]


def test_th_paths_first_frame_and_open_end(exports: Path) -> None:
    coding = read_coding(sorted((exports / TH).glob("test*.csv")), fps=25)
    eps = _frames(coding)
    # testLH 21 On 5L, 53 On [5L, 6L], 59 On 6L, 68 Off 6L
    assert ("LH", 21, 68, ("5L", "6L")) in eps
    # testRH 0 On 5R (the first frame), 120 On [5R, 4R], 206 Off [4R, 5R]
    assert ("RH", 0, 206, ("5R", "4R", "5R")) in eps
    # testLH ends with 9384 On 6L, 9402 On [6L, 5L], 9457 On 5L and no Off: it runs to the last frame 9587
    last = next(e for e in coding.touches("LH") if round(e.onset_s * 25) == 9384)
    assert round(last.offset_s * 25) == 9587 and last.data["open_at_end"]
    assert coding.duration_s == pytest.approx(9588 / 25)
    assert coding.meta["frames"] == 9588


def test_th_distribution_is_torso_then_own_side_leg(exports: Path) -> None:
    """touch-coding.md §5: the 8w6d coding is dominated by the torso, then the hand's own-side leg."""
    coding = read_coding(sorted((exports / TH).glob("test*.csv")), fps=25)
    for rule in (0.0, 0.28):
        dist = distributions(coding.longer_than(rule))
        for hand, own_leg in (("LH", "left_leg"), ("RH", "right_leg")):
            ranked = sorted(dist[hand], key=dist[hand].get, reverse=True)
            assert ranked[:2] == ["torso", own_leg], (hand, dist[hand])
            assert dist[hand]["torso"] > 0.75
            assert sum(dist[hand].values()) == pytest.approx(1.0)


def test_th_needs_a_frame_rate(exports: Path) -> None:
    with pytest.raises(InputError, match="pass --fps"):
        read_coding([exports / TH / "testLH.csv"])


def test_cat3_export_v7(exports: Path) -> None:
    """177 RH ON [["ZB"]], 178 RH OFF [["WB"]]: ZB = 17LB file = right upper back of head, WB = left lower."""
    coding = read_coding([exports / CAT3 / "cat3_export.csv"])
    assert _frames(coding) == [("RH", 177, 178, ("17BR", "13BL"))]
    assert coding.format == "tinytouch-7"
    assert coding.meta["program_version"] == "7.5.7 (Windows)"
    assert coding.meta["convention"] == "letters" and coding.meta["template"] == "letters"
    assert coding.meta["fps_origin"] == "sidecar cat3_metadata.json"
    assert coding.duration_s == pytest.approx(324 / 25)


def test_cat3_mp4_export_v63(exports: Path) -> None:
    """Rows 6–11 RH: ON L, ON J J, ON L, ON X, OFF W; 14 ON L … 19 ON BOX1, 21 OFF BOX3; LL 15 ON ZB, 16 OFF YB."""
    coding = read_coding([exports / MP4 / "cat3_mp4_export.csv"])
    eps = _frames(coding)
    assert eps[0] == ("RH", 6, 11, ("6R", "5R", "6R", "13R", "13L"))
    assert ("RH", 14, 21, ("6R",)) in eps  # the BOX clicks are not self-touch
    assert ("LF", 15, 16, ("17BR", "17BL")) in eps  # LL is the left foot
    assert coding.meta["non_body_points_removed"] == 2
    assert coding.format == "tinytouch-6"
    assert coding.meta["program_version"] == "6.3 (Linux)"


def test_cat3_mp4_flipped_is_mirrored(exports: Path) -> None:
    """v6.0 flipped: LH 58 On 7R, 63 On 8R, 71 On 9R, 77 Off 10R is the right hand on the left arm; the RL
    rows 109–118 only touch BOX1–4."""
    coding = read_coding([exports / MP4 / "cat3_mp4_export_flipped.csv"])
    eps = _frames(coding)
    assert ("RH", 58, 77, ("7L", "8L", "9L", "10L")) in eps
    assert ("LF", 46, 65, ("17R", "13L", "6L", "5L", "3L")) in eps  # RL 46 On 17L … 65 Off 3R, mirrored
    assert coding.meta["convention"] == "mirrored" and coding.meta["program_version"] == "6.0"
    assert coding.meta["fps_origin"] == "preamble"


def _as_tinytouch_export(flipped: Path, out: Path) -> Path:
    """What TinyTouch 5.6–6.1 writes as *_export.csv from the same data: LH_↔RH_ and LL_↔RL_ columns swapped
    and every L↔R character in the cells swapped (touch-coding.md §1.6)."""
    lines = flipped.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("Frame,"))
    rows = list(csv.reader(lines[start:]))
    header = rows[0]
    swap_col = {"LH": "RH", "RH": "LH", "LL": "RL", "RL": "LL"}
    renamed = [swap_col.get(h[:2], h[:2]) + h[2:] if h[:3] in ("LH_", "RH_", "LL_", "RL_") else h for h in header]
    index = {h: i for i, h in enumerate(header)}
    table = str.maketrans("LR", "RL")
    body = [[row[index[h]].translate(table) if h[:3] in ("LH_", "RH_", "LL_", "RL_") else row[index[h]]
             for h in renamed] for row in rows[1:]]  # fmt: skip
    with out.open("w", newline="") as fh:
        fh.write("\n".join(lines[:start]) + "\n")
        csv.writer(fh, lineterminator="\n").writerows([header, *body])
    return out


def test_flipped_and_unflipped_give_the_same_anatomical_episodes(exports: Path, tmp_path: Path) -> None:
    """The shared 6.0 flipped file and the export TinyTouch 6.0 makes of the same data (built here by its
    swap) read as the same episodes; the swapped export has TinyTouch's LL_Bodypart = LR quirk."""
    flipped = exports / MP4 / "cat3_mp4_export_flipped.csv"
    unflipped = _as_tinytouch_export(flipped, tmp_path / "cat3_mp4_export.csv")
    a, b = read_coding([flipped]), read_coding([unflipped])
    assert _frames(a) == _frames(b)
    assert a.meta["convention"] == "mirrored" and b.meta["convention"] == "anatomical"
    assert b.meta["bodypart_quirk"] == {"LL_Bodypart": ["LR"]}  # the flipped RL column's "RL", moved and swapped


def test_shared_cat3_mp4_files_are_different_sessions(exports: Path) -> None:
    """The shared export (6.3), flipped export (6.0) and per-limb CSVs (5.6) come from different commits: the
    same cat3_mp4 video, different clicks. Their episodes are not expected to match (so the flipped/unflipped
    check above builds its own pair)."""
    export = read_coding([exports / MP4 / "cat3_mp4_export.csv"])
    flipped = read_coding([exports / MP4 / "cat3_mp4_export_flipped.csv"])
    assert _frames(export) != _frames(flipped)


def test_cat3_mp4_per_limb_convention_from_the_flipped_export(exports: Path, tmp_path: Path) -> None:
    """cat3_mp4LH.csv: 51 On 7R, 55 On 8R, 60 On 9R, 67 Off 10R with flat JSON zones (5.x–6.1). The sidecar
    says 6.3 (letters) so it cannot be the per-limb file's version; the 6.0 flipped export beside it is."""
    coding = read_coding([exports / MP4 / "cat3_mp4LH.csv", exports / MP4 / "cat3_mp4RH.csv"])
    assert sorted(_frames(coding)) == [("LH", 40, 47, ("17R", "13L")), ("RH", 51, 67, ("7L", "8L", "9L", "10L"))]
    assert coding.meta["convention"] == "mirrored"
    assert coding.meta["version_origin"] == "preamble of cat3_mp4_export_flipped.csv"
    assert "6.3 (Linux)" in coding.meta["version_evidence_ignored"][0]
    # alone, nothing says which version wrote it: refuse rather than guess, and take the caller's word
    lone = shutil.copy(exports / MP4 / "cat3_mp4LH.csv", tmp_path / "cat3_mp4LH.csv")
    with pytest.raises(InputError, match="--convention"):
        read_coding([lone], fps=25)
    assert _frames(read_coding([lone], fps=25, convention="mirrored")) == [("RH", 51, 67, ("7L", "8L", "9L", "10L"))]
    assert _frames(read_coding([lone], fps=25, convention="anatomical")) == [("LH", 51, 67, ("7R", "8R", "9R", "10R"))]


def test_cat3_unified(exports: Path) -> None:
    """LH 20 ON Z, 22 OFF X; RH 10–17 only BOX1–6 (left out)."""
    coding = read_coding([exports / CAT3 / "cat3_unified.csv"])
    assert _frames(coding) == [("LH", 20, 22, ("17R", "13R"))]
    assert coding.episodes[0].data["parameters"] == {"Par1": "ON"}
    assert coding.format == "tinytouch-unified" and coding.meta["dropped_non_body_episodes"] == 1


def test_sorted_metadata_folder(exports: Path) -> None:
    folder = exports / MP4 / "sorted_touch_metadata"
    coding = read_coding([folder], fps=25)
    assert coding.episodes == [] and coding.meta["dropped_non_body_episodes"] == 3
    assert len(coding.files) == 3
    with pytest.raises(InputError, match="pass --fps"):
        read_coding([folder])


def test_looking_file(exports: Path) -> None:
    coding = read_coding([exports / TH / "TH_st-1_s_s07_8w-6d_carseatlooking.csv"])
    assert coding.format == "tinytouch-looking"
    assert coding.meta["look_counts"] == {"DNK": 13, "L": 3}
    assert {"frame": 7500, "look": "L"} in coding.meta["look_marks"]


def test_one_recording_limb_once(exports: Path) -> None:
    with pytest.raises(InputError, match="both code RH"):
        read_coding([exports / MP4 / "cat3_mp4_export.csv", exports / MP4 / "cat3_mp4LH.csv"])


def test_episode_times_are_frames_over_fps(exports: Path) -> None:
    coding = read_coding([exports / TH / "testRL.csv"], fps=25)
    first = coding.episodes[0]
    assert (first.onset_s, first.offset_s) == (62 / 25, 77 / 25)
    assert all(re.fullmatch(r"\d+[LR]", x) for e in coding.episodes for x in e.locations)
