"""A quieter IMU in the same engine vibration (issue 10: "other noise levels"). The
road of the mismatched world, seed 10, with the IMU's white noise at its datasheet
value (instead of 6.9 / 7.0 x): its engine works at 50.1 Hz, whose second harmonic
aliases to 0.2 Hz at the 100 Hz output, and the heading drifts by 13 deg in the
15 s gap that ends at 285 s. The fading at the gap's end used to open the heading
to a sigma of 105 deg; a small-angle error state then turned the heading by -79,
+66, -17 and +19 deg at the next four fixes, good fixes were rejected and taken as
shifts, and the heading error reached 41 deg in 300 s (adaptive_noise.coast_fading now
fades the attitude at most to NavConfig.coast_fade_attitude_max). The navigator
never sees the truth; the truth here is the simulator's."""

import math

import numpy as np
import pytest

from canav.eval.realworld import _scenario, coast_windows, pipeline_run
from canav.sim.scenario import SCENARIOS, simulate

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def quiet():
    world = dict(SCENARIOS["road"]["world_fixed"], gyro_noise_factor=1.0, accel_noise_factor=1.0)
    return pipeline_run(simulate(_scenario("road", 10, False, world_fixed=world, duration=300.0)))


def test_the_heading_stays_in_the_linear_range_after_a_long_coast(quiet):
    e, run = quiet.errs, quiet.run
    after = e.valid & (e.t >= run.pass_times[0][0] + 30.0)
    # 14.7 deg measured (the gap's own drift); 41 deg with the attitude faded as the rest
    assert math.degrees(float(np.nanmax(np.abs(e.heading[after])))) < 20.0


def test_the_fixes_after_the_coast_bring_it_back(quiet):
    e, run = quiet.errs, quiet.run
    gap = np.zeros(len(e.t), dtype=bool)
    for a, back in coast_windows(run):
        gap |= (e.t >= a) & (e.t < back)
    rtk = e.valid & (e.t >= run.pass_times[0][0] + 30.0) & ~gap
    # p99 0.59 m measured; 6.8 m with the attitude faded as the rest (13 shifts taken)
    assert float(np.nanpercentile(e.horizontal[rtk], 99)) < 1.5
    assert quiet.nav_stats["shifts"] <= 5
