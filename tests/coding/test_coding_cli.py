"""`egosim coding import` (CONTRACT §8): OUT.json, the last-line JSON, --min-duration-ms, exit 2 on bad input."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from egosim.cli import main
from egosim.testing.services import egosim_command

TH = "tinytouch_test_TH_st-1_8w6d"
REGIONS = {"head", "torso", "left_arm", "right_arm", "left_leg", "right_leg"}


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*egosim_command(), "coding", "import", *args], capture_output=True, text=True, timeout=120)


def test_import_real_coding_subprocess(exports: Path, tmp_path: Path) -> None:
    files = [str(p) for p in sorted((exports / TH).glob("test*.csv"))]
    out = tmp_path / "th.json"
    done = run(*files, "--fps", "25", "-o", str(out))
    assert done.returncode == 0, done.stderr
    line = json.loads(done.stdout.strip().splitlines()[-1])
    assert set(line) == {"episodes", "distribution", "fps", "source"}
    assert line["episodes"] == {"LH": 87, "RH": 81, "LF": 19, "RF": 20}
    assert set(line["distribution"]) == {"LH", "RH"} and set(line["distribution"]["LH"]) == REGIONS
    assert line["fps"] == 25.0 and line["source"] == "manual"
    document = json.loads(out.read_text())
    assert len(document["episodes"]) == 207 and document["format"] == "tinytouch-per-limb"
    assert document["summary"]["episodes"] == line["episodes"]
    assert document["meta"]["convention"] == "anatomical"
    assert document["min_duration_ms"] == 0.0

    # the ≥ 280 ms rule at import keeps exactly the episodes of at least 7 frames
    longer = sum(e["duration_s"] >= 0.28 - 1e-9 for e in document["episodes"] if e["limb"] == "LH")
    done = run(*files, "--fps", "25", "--min-duration-ms", "280", "-o", str(tmp_path / "th280.json"))
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout.strip().splitlines()[-1])["episodes"]["LH"] == longer < 87


@pytest.mark.parametrize(("args", "text"), [
    (["missing.csv"], "no such file"),
    (["{th}/testLH.csv"], "pass --fps"),
    (["{th}/testLH.csv", "--fps", "25", "--min-duration-ms", "-5"], "--min-duration-ms must be ≥ 0"),
    (["{th}/testLH.csv", "--fps", "25", "--format", "excel"], "formats are"),
])  # fmt: skip
def test_bad_input_exits_2_with_one_line(exports: Path, tmp_path: Path, args: list[str], text: str) -> None:
    args = [a.format(th=exports / TH) for a in args]
    done = run(*args, "-o", str(tmp_path / "x.json"))
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and text in done.stderr
    assert "Traceback" not in done.stderr and done.stderr.startswith("egosim: error:")
    assert not (tmp_path / "x.json").exists()


def test_in_process_reviewed_plain_csv(tmp_path: Path, capsys) -> None:
    path = tmp_path / "reviewed.csv"
    path.write_text("limb,location,onset,offset,behaviour\nLH,5L,0,1,touch\nRH,\"6R;5R\",2,2.2,touch\nLH,,3,4,hand_regard\n")
    out = tmp_path / "r.json"
    assert main(["coding", "import", str(path), "--source", "reviewed", "-o", str(out)]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["source"] == "reviewed" and line["fps"] is None
    assert line["episodes"] == {"LH": 1, "RH": 1, "LF": 0, "RF": 0}
    assert line["distribution"]["RH"]["torso"] == 1.0
    document = json.loads(out.read_text())
    assert document["hand_regard"]["episodes"] == 1 and document["source"] == "reviewed"
    assert main(["coding", "import", str(path), "--min-duration-ms", "280", "-o", str(out)]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["episodes"]["RH"] == 0


def test_in_process_error_is_one_line(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("limb,location,onset,offset\nLH,12L,0,1\n")
    assert main(["coding", "import", str(bad), "-o", str(tmp_path / "o.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown zone '12L'" in err and "bad.csv line 2" in err
