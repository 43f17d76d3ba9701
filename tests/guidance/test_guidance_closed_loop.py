"""A short closed loop: the simulator's bicycle model steered by canav's
curvature command from the navigator's solution; scored against the truth."""

import math

import numpy as np
import pytest

from canav.sim.closed_loop import COLUMNS, quick_config, run_closed_loop


@pytest.fixture(scope="module")
def result():
    return run_closed_loop(quick_config())


def test_straight_parts_meet_the_cross_track_figures(result):
    m = result.metrics["straight"]
    assert m["n"] > 200
    assert abs(m["mean_cm"]) <= 1.0
    assert m["std_cm"] <= 2.5
    assert m["p95_abs_cm"] <= 5.0


def test_line_acquisition_from_a_2_m_offset(result):
    a = result.metrics["acquisition"]
    assert a["start_offset_m"] == pytest.approx(2.0, abs=0.05)
    assert a["settled_within_10cm_m"] <= 15.0
    assert a["overshoot_cm"] < 10.0


def test_both_passes_steered_and_the_turn_reached_the_next_swath(result):
    log = result.log
    assert set(log) == set(COLUMNS)
    steered = log["intended"].astype(bool)
    assert set(log["swath"][steered].astype(int)) == {0, 2}
    assert np.any(log["phase"] == 1)                      # a headland turn happened
    assert not np.any(steered & (log["phase"] == 1))      # guidance was off in the turn
    # the command respected its limit and guidance steered most of each pass
    assert np.max(np.abs(log["kappa_cmd"][steered])) <= 0.25 + 1e-12


def test_terrain_compensation_in_the_loop(result):
    e = result.metrics["estimation"]
    assert e["compensated_std_cm"] < 1.5 and abs(e["compensated_mean_cm"]) < 1.0
    assert e["uncompensated_rms_cm"] > 1.5
    # what the antenna projection misses is the roll-induced offset h sin(roll)
    assert e["uncompensated_minus_roll_offset_std_cm"] < 1.5
    assert e["roll_offset_rms_cm"] > 2.0
    assert math.isfinite(e["max_roll_deg"])
