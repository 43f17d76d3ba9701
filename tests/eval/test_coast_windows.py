"""canav.eval.realworld.coast_windows: a GNSS gap lasts, for the evaluation of the
error "with RTK", until the first fix measured after it is received. Checked
against the receive times of the fixes the simulator itself emits."""

import math

import numpy as np

from canav.eval.realworld import coast_windows
from canav.samples import GnssFix
from canav.sim.scenario import scenario, simulate


def test_a_gap_ends_when_the_first_fix_after_it_arrives():
    # 4 Hz, a 30 ms latency plus the world's U(0, 10 ms) jitter, gaps [40, 45) and [60, 62)
    cfg = scenario("road", seed=3, duration=80.0, outages=((40.0, 5.0), (60.0, 2.0)))
    run = simulate(cfg)
    fixes = [s for s in run.samples if isinstance(s, GnssFix)]
    rx = np.array([f.t for f in fixes])             # the frames' receive times
    windows = coast_windows(run)
    assert len(windows) == 2
    for (a, d), (start, back) in zip(run.outages, windows):
        assert start == a
        # no fix is measured in the gap: the first one received after its end is the first after it,
        # and the window closes at its receive time
        first = rx[rx > a + d][0]
        assert back == first
        assert a + d + 0.03 <= back <= a + d + 0.25 + 0.04


def test_a_gap_with_no_fix_after_it_lasts_to_the_end():
    cfg = scenario("road", seed=1, duration=50.0, outages=((45.0, 10.0),))
    run = simulate(cfg)
    ((start, back),) = coast_windows(run)
    assert start == 45.0 and math.isinf(back)
