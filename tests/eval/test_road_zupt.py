"""ZUPT on a vibrating IMU (issue 10 item 1): on the road profile of the mismatched
world (1-3 deg/s and 0.2-0.5 m/s^2 RMS of engine vibration at idle, which the
detector's datasheet thresholds never pass), the navigator at its defaults takes
zero-velocity updates at the stops, and only there: every accepted ZUPT is at a
simulated (true) speed below 0.3 m/s, the ZUPT's own speed limit."""

from __future__ import annotations

import numpy as np
import pytest

from canav.eval.realworld import _scenario, pipeline_run
from canav.sim.scenario import simulate

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def road():
    return pipeline_run(simulate(_scenario("road", 1, True)))


def test_vibrating_imu_gets_zupt_at_the_stops(road):
    t = np.array([r[0] for r in road.track.innovations if r[1] == "zupt" and r[4]])
    assert len(t) > 50                              # the stands of the drive, at 10 Hz
    speed = np.abs(road.run.truth.at(t).speed)
    assert float(np.max(speed)) < 0.3
    # some of them inside a GNSS gap (the stop of the third gap): there they are the
    # only velocity information
    in_gap = np.zeros(len(t), bool)
    for a, d in road.run.outages:
        in_gap |= (t >= a) & (t < a + d)
    assert in_gap.sum() > 10
