"""`run_invariance` on hand-made result folders: identical streams, shuffled windows, time alignment, the reader's
modalities (a third-party embodiment's topics included) and the bad inputs that must be an `InputError`."""

from __future__ import annotations

import base64
import json

import numpy as np
import pytest
from egosim.analysis.features import aggregate, window_grid
from egosim.analysis.invariance import run_invariance
from egosim.analysis.options import InvarianceOptions
from egosim.analysis.reader import decode_image, grid_mean, read_result
from egosim.errors import InputError

FAST = {"permutations": 99, "curve_shuffles": 2, "index_permutations": 20}


def touches(n: int, seed: int) -> list[dict]:
    """Per-frame contact states: the left hand on the belly (5L) or the right on the face (13R) in bouts."""
    rng = np.random.default_rng(seed)
    states: list[dict] = [{} for _ in range(n)]
    t = 0
    while t < n:
        length = int(rng.integers(5, 40))
        if rng.random() < 0.5:
            hand, loc = ("LH", "5L") if rng.random() < 0.5 else ("RH", "13R")
            for f in range(t, min(n, t + length)):
                states[f] = {hand: {loc: {"force": 0.1, "taxels": 2, "distance": -0.001}}}
        t += length
    return states


def images(joints: np.ndarray) -> np.ndarray:
    """16×16 RGB frames whose brightness pattern follows the first joints."""
    n = len(joints)
    yy, xx = np.mgrid[0:16, 0:16] / 15.0
    grey = 0.5 + 0.25 * np.sin(3 * xx[None] * joints[:, :1, None] + 2 * yy[None] * joints[:, 1:2, None])
    return np.repeat((np.clip(grey, 0, 1) * 255).astype(np.uint8)[..., None], 3, axis=-1).reshape(n, 16, 16, 3)


def test_identical_streams_give_rho_one_and_a_full_index(tmp_path, make_result, motion):
    joints = motion(900, 6, seed=0)
    kwargs = {"touch": touches(900, 1), "images": images(joints)}
    a = make_result(tmp_path / "a", "alpha", joints, **kwargs)
    b = make_result(tmp_path / "b", "beta", joints, **kwargs)
    result = run_invariance([a, b], tmp_path / "out", options={"k_max": 12, "k_headline": 10, **FAST})
    assert result["embodiments"] == ["alpha", "beta"] and result["modalities"] == ["touch", "proprioception", "vision"]
    assert result["windows"] == 59  # 30 s, 1 s windows every 0.5 s
    assert result["spearman"]["alpha|beta"] == pytest.approx(1.0)
    assert result["p_values"]["alpha|beta"] == pytest.approx(1 / 100)
    assert abs(result["spearman_shuffled"]["alpha|beta"]) < 0.1
    assert result["invariance_index"]["index"] == [1.0] * 12
    assert result["invariance_index"]["at"] == {**result["invariance_index"]["at"], "K": 10, "index": 1.0}
    assert result["knn"]["accuracy"] == {"alpha->beta": 1.0, "beta->alpha": 1.0}
    assert result["invariance_index"]["chance"] == pytest.approx(1 / 59)
    written = json.loads((tmp_path / "out" / "analysis.json").read_text())
    for key in ("embodiments", "windows", "spearman", "spearman_shuffled", "p_values", "invariance_index"):
        assert written[key] == result[key]
    assert set(written["invariance_index"]) >= {"K", "index", "chance"}
    for stem in ("similarity_triangle", "invariance_index"):
        for suffix in (".png", ".svg"):
            assert (tmp_path / "out" / f"{stem}{suffix}").stat().st_size > 1000
    # every block informative: touch dwell/entries, joints, both eyes
    blocks = result["features"]["alpha"]["blocks"]
    assert blocks["touch"]["informative"] and set(blocks["vision"]["series"]) == {"vision/left", "vision/right"}


def test_shuffled_windows_give_rho_near_zero_and_no_significance(tmp_path, make_result, motion):
    joints = motion(1800, 8, seed=2)  # 60 windows of 1 s, no overlap
    order = np.random.default_rng(3).permutation(60)
    shuffled = joints.reshape(60, 30, 8)[order].reshape(1800, 8)
    a = make_result(tmp_path / "a", "alpha", joints)
    b = make_result(tmp_path / "b", "beta", shuffled)
    options = {"overlap": 0.0, "k_max": 10, "k_headline": 8, "permutations": 999, "curve_shuffles": 0,
               "index_permutations": 100}  # fmt: skip
    result = run_invariance([a, b], tmp_path / "out", options=options)
    assert result["windows"] == 60
    assert abs(result["spearman"]["alpha|beta"]) < 0.15
    assert result["p_values"]["alpha|beta"] > 0.05
    assert result["invariance_index"]["at"]["p_value"] > 0.05
    # the same folders unshuffled: strongly significant
    same = run_invariance([a, make_result(tmp_path / "c", "gamma", joints)], tmp_path / "out2", options=options)
    assert same["spearman"]["alpha|gamma"] == pytest.approx(1.0)
    assert same["p_values"]["alpha|gamma"] == pytest.approx(1 / 1000)


def test_three_embodiments_make_a_triangle_and_are_reproducible(tmp_path, make_result, motion):
    joints = motion(900, 6, seed=4)
    rng = np.random.default_rng(5)
    folders = [make_result(tmp_path / name, name, joints @ rng.normal(size=(6, dims)) + 0.05 * rng.normal(size=(900, dims)))
               for name, dims in (("mimo", 6), ("emfant", 9), ("pycub", 4))]  # fmt: skip
    options = {"k_max": 8, **FAST}
    first = run_invariance(folders, tmp_path / "one", options=options)
    assert set(first["spearman"]) == {"mimo|emfant", "mimo|pycub", "emfant|pycub"}
    assert set(first["knn"]["accuracy"]) == {f"{a}->{b}" for a in ("mimo", "emfant", "pycub")
                                             for b in ("mimo", "emfant", "pycub") if a != b}  # fmt: skip
    # different linear views of one motion (z-scoring per column makes them not exactly similar)
    assert all(v > 0.5 for v in first["spearman"].values())
    assert all(p == pytest.approx(1 / 100) for p in first["p_values"].values())
    index = first["invariance_index"]
    assert index["index"][7] == pytest.approx(min(v[7] for v in index["by_pair"].values()))
    again = run_invariance(folders, tmp_path / "two", options=options)
    drop = ("seconds", "figures")
    assert {k: v for k, v in first.items() if k not in drop} == {k: v for k, v in again.items() if k not in drop}
    other = run_invariance(folders, tmp_path / "three", options={**options, "seed": 1})
    assert other["spearman"] == first["spearman"] and other["spearman_shuffled"] != first["spearman_shuffled"]


def test_windows_are_matched_by_time_when_frame_counts_differ(tmp_path, make_result, motion):
    joints = motion(660, 5, seed=6)
    a = make_result(tmp_path / "a", "alpha", joints[:600])
    b = make_result(tmp_path / "b", "beta", joints)  # 2 s more of the same session
    result = run_invariance([a, b], tmp_path / "out", options={"k_max": 5, **FAST})
    assert result["windows"] == 39 and result["windowing"]["end_s"] == pytest.approx(20.0)
    assert result["spearman"]["alpha|beta"] == pytest.approx(1.0)
    assert any("frame counts differ" in w for w in result["warnings"])


def test_reader_finds_a_third_party_embodiments_streams(tmp_path, make_result, motion):
    joints = motion(120, 3, seed=7)

    def extra(sink, t, t_ns):
        sink.write_joint_states("/proprioception/arm", t_ns, ["shoulder", "elbow"], joints[t, :2])
        sink.write_json("/proprioception/limit_margin", t_ns, {"name": ["a"], "margin_rad": [0.1]})
        sink.write_json("/vestibular/imu", t_ns, {"frame_id": "head", "linear_acceleration": {"x": t, "y": 0.0, "z": 9.8},
                                                   "angular_velocity": [0.0, 0.1, float(t)]})  # fmt: skip
        sink.write_json("/touch/custom", t_ns, {"anything": 1})

    folder = make_result(tmp_path / "x", "octopus", joints, muscles=joints[:, :2] + 1.0, extra=extra)
    streams = read_result(folder, modalities=None)
    names = {s.name: s for s in streams.series}
    assert set(names) == {"proprioception/arm:position", "proprioception/joints:position",
                          "proprioception/muscles:length_m", "vestibular/imu"}  # fmt: skip
    assert names["proprioception/arm:position"].columns == ["shoulder", "elbow"]
    assert np.allclose(names["proprioception/muscles:length_m"].values, joints[:, :2] + 1.0, atol=1e-6)
    assert names["vestibular/imu"].values.shape == (120, 6)
    assert streams.modalities == ["proprioception", "vestibular"] and streams.embodiment == "octopus"
    assert streams.frame_s == pytest.approx(1 / 30)


def test_touch_window_features_are_dwell_fractions_and_entries(tmp_path, make_result):
    n = 60
    states = [{} for _ in range(n)]
    for f in [*range(0, 10), *range(20, 25)]:  # two visits to the left belly in the first second
        states[f] = {"LH": {"5L": {"force": None, "taxels": None, "distance": 0.0}}}
    states[40] = {"RH": {"13BR": {"force": None, "taxels": None, "distance": 0.0}},  # back of head → 13R
                  "LH": {"6L": {"force": None, "taxels": None, "distance": 0.009}}}  # near, not touching  # fmt: skip
    folder = make_result(tmp_path / "t", "alpha", np.zeros((n, 1)), touch=states)
    streams = read_result(folder, modalities=["touch"])
    (touch,) = streams.series
    assert len(touch.columns) == 2 * 28
    grid = window_grid([streams], 1.0, 1.0)
    values, frames, columns = aggregate(touch, grid)
    assert list(frames) == [30, 30]
    col = {c: i for i, c in enumerate(columns)}
    assert values[0, col["dwell:LH:5L"]] == pytest.approx(15 / 30) and values[0, col["entries:LH:5L"]] == 2
    assert values[1, col["dwell:RH:13R"]] == pytest.approx(1 / 30) and values[1, col["entries:RH:13R"]] == 1
    assert values[:, col["dwell:LH:6L"]].sum() == 0
    regions = read_result(folder, modalities=["touch"], touch_locations="regions").series[0]
    assert len(regions.columns) == 12 and "RH:head" in regions.columns


def test_images_become_grey_grids_whatever_the_encoding():
    rgb = np.zeros((16, 24, 3), dtype=np.uint8)
    rgb[:8, :, 0] = 255  # top half red
    message = {"encoding": "rgb8", "width": 24, "height": 16, "step": 72, "data": base64.b64encode(rgb.tobytes()).decode()}
    grey = decode_image(message)
    assert grey.shape == (16, 24) and grey[0, 0] == pytest.approx(0.299) and grey[-1, -1] == 0.0
    bgr = dict(message, encoding="bgr8", data=base64.b64encode(rgb[..., ::-1].tobytes()).decode())
    assert np.allclose(decode_image(bgr), grey)
    mono = dict(message, encoding="mono8", step=24, data=base64.b64encode((grey * 255).round().astype(np.uint8).tobytes()).decode())
    assert np.allclose(decode_image(mono), grey, atol=1 / 255)
    assert decode_image(dict(message, encoding="yuv422")) is None
    cells = grid_mean(grey, 8)
    assert cells.shape == (8, 8) and np.allclose(cells[:4], 0.299) and np.allclose(cells[4:], 0.0)
    assert grid_mean(np.arange(4.0).reshape(2, 2), 4).shape == (4, 4)


def test_bad_inputs_name_the_problem_and_the_fix(tmp_path, make_result, motion):
    joints = motion(300, 4, seed=8)
    a = make_result(tmp_path / "a", "alpha", joints)
    b = make_result(tmp_path / "b", "beta", joints)
    with pytest.raises(InputError, match="2 or more result folders"):
        run_invariance([a], tmp_path / "out")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="not a retarget output folder"):
        run_invariance([a, tmp_path / "empty"], tmp_path / "out")
    with pytest.raises(InputError, match="more than once"):
        run_invariance([a, a], tmp_path / "out")
    with pytest.raises(InputError, match="--k-max 18"):  # 10 s: 19 windows
        run_invariance([a, b], tmp_path / "out")
    eyes_only = make_result(tmp_path / "c", "gamma", joints, images=images(joints), proprioception=False)
    with pytest.raises(InputError, match="share none of"):
        run_invariance([b, eyes_only], tmp_path / "out", options={"k_max": 5})
    with pytest.raises(InputError, match="beta lacks vision"):
        run_invariance([b, eyes_only], tmp_path / "out", options={"k_max": 5, "modalities": ["vision"]})
    late = make_result(tmp_path / "d", "delta", joints, start_s=20.0)
    with pytest.raises(InputError, match="same session"):
        run_invariance([a, late], tmp_path / "out", options={"k_max": 5})
    still = make_result(tmp_path / "e", "epsilon", np.zeros_like(joints))
    with pytest.raises(InputError, match="do not vary"):
        run_invariance([a, still], tmp_path / "out", options={"k_max": 5})
    (tmp_path / "f").mkdir()
    (tmp_path / "f" / "report.json").write_text("{}")
    (tmp_path / "f" / "streams.mcap").write_bytes(b"not an mcap")
    with pytest.raises(InputError, match="could not be read as MCAP"):
        run_invariance([a, tmp_path / "f"], tmp_path / "out")


def test_options_are_validated_with_the_known_names():
    assert InvarianceOptions.from_dict({"k_max": "12", "modalities": "touch,vision", "reflection": "false"}) == \
        InvarianceOptions(k_max=12, modalities=("touch", "vision"), reflection=False)  # fmt: skip
    with pytest.raises(InputError, match="unknown invariance option.*known: window_s"):
        InvarianceOptions.from_dict({"windw_s": 2})
    with pytest.raises(InputError, match="overlap"):
        InvarianceOptions.from_dict({"overlap": 1.0})
    with pytest.raises(InputError, match="wrong type"):
        InvarianceOptions.from_dict({"k_max": 2.5})
    with pytest.raises(InputError, match="choose from"):
        InvarianceOptions.from_dict({"modalities": ["smell"]})
    assert InvarianceOptions().to_dict()["permutations"] == 1000
