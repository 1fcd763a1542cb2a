"""End to end through the command line: the bundled sample retargeted onto `mimo` and the third-party `stick`
(first 300 frames, cheap modalities) by `egosim retarget`, then `egosim compare` on the two folders."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib import resources

import pytest


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "egosim.cli", *args], capture_output=True, text=True, timeout=180)


@pytest.fixture(scope="module")
def results(tmp_path_factory, request):
    request.getfixturevalue("stick_plugin")
    sample = str(resources.files("egosim.samples") / "synthetic_infant.npz")
    root = tmp_path_factory.mktemp("compare")
    folders = []
    for name, modalities in (("mimo", "proprioception,touch"), ("stick", "proprioception")):
        out = root / name
        done = run_cli("retarget", sample, "--embodiment", name, "--out", str(out), "--frames", "0:300",
                       "--modalities", modalities, "--json")  # fmt: skip
        assert done.returncode == 0, done.stderr
        folders.append(out)
    return root, folders


def test_compare_mimo_and_the_stick_plugin_through_the_cli(results):
    root, (mimo, stick) = results
    out = root / "analysis"
    done = run_cli("compare", str(mimo), str(stick), "--out", str(out), "--k-max", "12", "--permutations", "300",
                   "--seed", "3", "--window-s", "0.5")  # fmt: skip
    assert done.returncode == 0, done.stderr
    line = json.loads(done.stdout.strip().splitlines()[-1])
    assert line["embodiments"] == ["mimo", "stick"] and line["windows"] == 39  # 10 s, 0.5 s windows every 0.25 s
    assert set(line["spearman"]) == {"mimo|stick"} and set(line["p_values"]) == {"mimo|stick"}
    assert line["invariance_index"]["K"] == 12  # k_max below the headline K = 20: the headline is at k_max
    # the same motion seen through two bodies' joints: clearly related, clearly better than shuffled
    assert line["spearman"]["mimo|stick"] > 0.3 and line["p_values"]["mimo|stick"] == pytest.approx(1 / 301)
    analysis = json.loads((out / "analysis.json").read_text())
    assert analysis["modalities"] == ["proprioception"]  # the stick has no touch: only the common modality
    assert analysis["spearman"] == line["spearman"] and analysis["permutations"] == 300
    assert len(analysis["invariance_index"]["K"]) == len(analysis["invariance_index"]["index"]) == 12
    assert 0 <= analysis["invariance_index"]["chance"] < 0.05
    assert analysis["features"]["mimo"]["blocks"]["proprioception"]["informative"]
    assert sorted(analysis["figures"]) == ["invariance_index.png", "invariance_index.svg",
                                           "similarity_triangle.png", "similarity_triangle.svg"]  # fmt: skip
    assert not analysis["warnings"]  # same session, same frames

    touch = run_cli("compare", str(mimo), str(stick), "--out", str(root / "x"), "--modalities", "touch", "--k-max", "5")
    assert touch.returncode == 2 and "stick lacks touch" in touch.stderr and len(touch.stderr.strip().splitlines()) == 1


def test_compare_bad_input_is_exit_2_with_one_line(results, tmp_path):
    _, (mimo, _) = results
    for args, words in (([str(mimo)], "2 or more result folders"), ([str(mimo), str(tmp_path)], "not a retarget output"),
                        ([str(mimo), str(mimo)], "more than once")):  # fmt: skip
        done = run_cli("compare", *args, "--out", str(tmp_path / "out"))
        assert done.returncode == 2, done.stderr
        assert words in done.stderr and len(done.stderr.strip().splitlines()) == 1 and not done.stdout
    done = run_cli("compare", str(mimo), "--out", str(tmp_path / "out"), "--option", "nonsense=1")
    assert done.returncode == 2 and "unknown invariance option" in done.stderr
