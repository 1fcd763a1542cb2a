"""`egosim.timings.Stopwatch`: steps that sum to the wall time, plugin parts folded in without double counting."""

import time

import pytest
from egosim.timings import Stopwatch


def test_steps_and_parts_sum_to_the_total():
    watch = Stopwatch({"import": 0.5})
    with watch.step("cleaning"):
        time.sleep(0.01)
    with watch.step("replay"):
        time.sleep(0.03)
    watch.split("replay", {"vision": 0.02, "touch": 0.001, "bad": "x"})
    report = watch.report()
    assert list(report) == ["import", "cleaning", "replay:vision", "replay:touch", "replay:other", "other", "total"]
    parts = sum(v for k, v in report.items() if k != "total")
    assert parts == pytest.approx(report["total"], abs=1e-3)
    assert report["replay:other"] >= 0.03 - 0.021 - 1e-3  # the replay slept ≥ 30 ms, its parts claim 21
    assert report["total"] >= 0.5 + 0.04


def test_parts_of_an_unknown_step_or_not_a_mapping_are_ignored():
    watch = Stopwatch()
    with watch.step("retarget"):
        pass
    watch.split("replay", {"vision": 1.0})
    watch.split("retarget", None)
    assert set(watch.report()) == {"retarget", "other", "total"}
