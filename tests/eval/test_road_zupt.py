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


@pytest.fixture(scope="module")
def pull_away():
    """The full road of seed 7 to 200 s: a stop, pulling away at 163.5 s
    (0.1-0.9 m/s^2), 14 s after the end of a GNSS gap; fixes at 4 Hz throughout."""
    return simulate(_scenario("road", 7, False, duration=200.0))


def _good_rejected_after(pr, t0: float, t1: float) -> int:
    g = pr.run.gnss_truth
    w = pr.run.world
    sig = np.sqrt(2.0 * (w.gnss_white_std ** 2 + w.gnss_correlated_std ** 2))
    bad = 0
    for r in pr.track.innovations:
        if r[1] == "position" and not r[4] and t0 <= r[0] <= t1:
            i = int(np.argmin(np.abs(g["t_meas"] - r[0])))
            bad += bool(np.hypot(*g["error"][i, :2]) <= 3.0 * sig)
    return bad


def test_pulling_away_from_a_stop_keeps_the_fixes(pull_away):
    # the stationary detector of a vibrating IMU sees the pull-away late; its ZUPTs hold
    # the INS while the fixes move on. A fix beyond the gate soon after a ZUPT is read as
    # the pull-away (its displacement over the time since the last fix taken, a speed):
    # rest vetoed, the velocity and position the ZUPTs shrank opened, the fix taken
    run = pull_away
    sp = np.abs(run.truth.speed)
    t = run.truth.t
    stand = float(t[np.flatnonzero((t > 140.0) & (sp < 0.005))[0]])
    start = float(t[np.flatnonzero((t > stand) & (sp > 0.02))[0]])
    assert 160.0 < start < 166.0
    pr = pipeline_run(run)
    assert _good_rejected_after(pr, start - 1.0, start + 4.0) == 0
    assert pr.nav_stats["pull_away"] >= 1
    # without it (window 0: the detector's own verdict only) the same fixes are rejected
    # until the innovation monitor reacquires
    pr0 = pipeline_run(run, navigation={"pull_away_window": 0.0})
    assert pr0.nav_stats["pull_away"] == 0
    assert _good_rejected_after(pr0, start - 1.0, start + 4.0) >= 3


def test_an_outlier_at_rest_is_not_a_pull_away(pull_away):
    # standing at 158-160 s: a fix 40 m off (a foreign frame's position) and one 0.6 m
    # across the vehicle's axis are outliers, not a pull-away: rejected, and the rest
    # goes on (the real pull-away at 163.5 s is still read as one)
    import dataclasses
    import math

    from canav.samples import GnssFix
    run = pull_away
    yaw = float(run.truth.at(np.array([158.5])).yaw[0])
    r_e = 6378137.0

    def moved(s, dn, de):
        return dataclasses.replace(s, lat=s.lat + dn / r_e, lon=s.lon + de / (r_e * math.cos(s.lat)))

    hits = {}
    samples = []
    for s in run.samples:
        if isinstance(s, GnssFix) and "far" not in hits and s.t >= 158.0:
            s = moved(s, 40.0, 0.0)
            hits["far"] = s.t
        elif isinstance(s, GnssFix) and "across" not in hits and s.t >= 159.0:
            s = moved(s, -0.6 * math.sin(yaw), 0.6 * math.cos(yaw))
            hits["across"] = s.t
        samples.append(s)
    assert float(np.max(np.abs(run.truth.at(np.array(list(hits.values()))).speed))) < 0.01
    pr = pipeline_run(dataclasses.replace(run, samples=samples))
    for h, off in ((hits["far"], 40.0), (hits["across"], 0.6)):
        # the moved fix: the record near its receive time with the largest innovation
        near = [r for r in pr.track.innovations if r[1] == "position" and abs(r[0] - h) < 0.3]
        r = max(near, key=lambda r: float(np.hypot(r[5][0], r[5][1])))
        assert float(np.hypot(r[5][0], r[5][1])) == pytest.approx(off, rel=0.3)
        assert not r[4]
    assert pr.nav_stats["pull_away"] >= 1                       # the pull-away at 163.5 s
    assert _good_rejected_after(pr, 162.5, 167.5) == 0
