"""The filter is wrong, the fixes are good (issue 10 item 3, the real drive's
lock-out: 8-9 deg of heading error while the filter reported 0.001 rad and
rejected good RTK fixes for tens of seconds). The heading of a navigating
Navigator is turned by 8 deg without telling its covariance; the fixes it then
rejects agree with each other, so it must open its navigation covariance,
take them, and be back on the truth within about 1 s, with no good fix
rejected for more than 1 s. Scored against the simulator's truth."""

import functools
import itertools
import math

import numpy as np
import pytest
from robust_helpers import base_run, imu_times, nav_config, truth_errors

from canav.nav import attitude
from canav.nav.navigator import Navigator
from canav.nav.solution import NavFlag
from canav.samples import ImuSample
from canav.sim.scenario import simulate


def knocked(t_k, deg):
    run = base_run()
    nav = Navigator(nav_config(run))
    sols, done = [], False
    for s in run.samples:
        if isinstance(s, ImuSample) and not done and s.t >= t_k and nav.ins is not None:
            r, p, y = nav.ins.euler()
            nav.ins.set_state(q_bn=attitude.euler_to_quat(r, p, y + math.radians(deg)))
            done = True
        sol = nav.feed(s)
        if sol is not None:
            sols.append(sol)
    tt = imu_times(run.samples)
    err, _ = truth_errors(run, sols, tt)
    T = run.truth.at(tt)
    yerr = np.array([abs(math.remainder(s.yaw - y, 2 * math.pi)) for s, y in zip(sols, T.yaw)])
    return nav, sols, tt, err, yerr


def longest_rejection(sols, tt, t0):
    """Longest span [s] of consecutive solutions flagged GNSS_OUTLIER after t0
    (every fix at 10 Hz: a gap of more than 0.15 s between flags ends a run)."""
    ft = [t for s, t in zip(sols, tt) if t >= t0 and s.flags & NavFlag.GNSS_OUTLIER]
    longest = cur = 0.0
    for a, b in itertools.pairwise(ft):
        cur = cur + (b - a) if b - a < 0.15 else 0.0
        longest = max(longest, cur)
    return longest


@pytest.mark.parametrize("t_k,t_heading", [
    (60.0, 1.5),     # the straight of pass 0 at 3 m/s: GNSS course and position drift show the heading
    (72.0, 5.0),     # the headland turn at 0.7 m/s: no GNSS course below 1 m/s, the turn alone shows it
])
def test_wrong_heading_is_found_from_consistent_rejections(t_k, t_heading):
    nav, sols, tt, err, yerr = knocked(t_k, 8.0)
    assert nav.stats["shifts"] >= 1
    taken = (tt >= t_k + 1.0) & (tt <= t_k + 20.0)
    # the fixes are taken: the IMU point at RTK accuracy (but for the remaining
    # heading error times the lever arm to the antenna)
    assert np.nanmax(err[(tt >= t_k + 1.5) & (tt <= t_k + 20.0)]) < 0.05
    assert np.max(yerr[(tt >= t_k + t_heading) & (tt <= t_k + 20.0)]) < math.radians(1.0)
    # 8 s on, no worse than the same run without the knock (0.27 deg on the
    # straight, 0.47 deg in the turn) by more than 0.1 deg
    late = (tt >= t_k + 8.0) & (tt <= t_k + 20.0)
    clean = knocked(t_k, 0.0)[4]
    assert np.max(yerr[late]) < np.max(clean[late]) + math.radians(0.1)
    # the reported heading sigma covers the error once the fixes are taken
    ystd = np.array([s.euler_std[2] for s in sols])
    assert np.all(yerr[taken] <= 3.0 * ystd[taken])
    assert longest_rejection(sols, tt, t_k) <= 1.0


# ----------------------------------------------------------------------------- a wrong speed
# The road vehicle of the mismatched world (canav.sim.world: vibration, mount, latency, 4 Hz
# RTK; the operator's configuration), its INS velocity knocked along the track without
# telling its covariance, as a 15 s gap of this world leaves it (10-15 m/s off on road
# seed 10). On a slope the vertical NHC ties the forward speed to the vertical velocity:
# with only the horizontal velocity opened by the drift of 3 rejections, or not at all,
# each shift was followed by rejections again (9 m off for 10 s, the heading 22 deg off).
ROAD_KNOCK_T = 60.0          # s: on the first road section at ~11 m/s, before the first gap


@functools.lru_cache(maxsize=1)
def _road_run():
    from canav.eval.realworld import _scenario
    return simulate(_scenario("road", 1, True).replace(duration=ROAD_KNOCK_T + 22.0))


def speed_knocked(dv_forward):
    from canav.eval.realworld import operator_config
    run = _road_run()
    nav = Navigator(operator_config(run, None).nav_config)
    sols, done, held = [], False, []
    for s in run.samples:
        if isinstance(s, ImuSample) and not done and s.t >= ROAD_KNOCK_T and nav.ins is not None:
            v = np.array(nav.ins.vel, dtype=float)
            u = np.array([v[0], v[1], 0.0]) / math.hypot(v[0], v[1])
            nav.ins.set_state(vel_ned=v + dv_forward * u)
            done = True
        sol = nav.feed(s)
        if sol is not None:
            sols.append(sol)
            held.append((sol.t, nav.aiding.hold_until, np.array(nav.corrections.accel_bias),
                         np.array(nav.corrections.gyro_bias)))
    tt = np.array([s.t for s in sols])
    err, nees = truth_errors(run, sols, tt)
    T = run.truth.at(tt)
    yerr = np.array([abs(math.remainder(s.yaw - y, 2 * math.pi)) for s, y in zip(sols, T.yaw)])
    return nav, tt, err, nees, yerr, held


@pytest.mark.parametrize("dv", [-12.0, 8.0])
def test_wrong_speed_is_found_from_consistent_rejections(dv):
    nav, tt, err, nees, yerr, _ = speed_knocked(dv)
    _, _, err0, _, yerr0, _ = speed_knocked(0.0)
    assert nav.stats["shifts"] >= 1
    # no more than 1 s of 4 Hz fixes rejected after the knock (a lock-out rejected 52)
    assert nav.stats["gnss_rejected"] <= 4
    late = (tt >= ROAD_KNOCK_T + 5.0) & (tt <= ROAD_KNOCK_T + 20.0)
    # 5 s on, as good as the same run without the knock (this world's own error: ~0.2 m)
    assert np.nanmax(err[late]) < np.nanmax(err0[late]) + 0.1
    assert np.max(yerr[late]) < np.max(yerr0[late]) + math.radians(0.5)
    # once the fixes are taken again the reported covariance covers the error
    taken = (tt >= ROAD_KNOCK_T + 3.0) & (tt <= ROAD_KNOCK_T + 20.0)
    assert np.mean(nees[taken] <= 13.8) >= 0.95           # chi2(2) 99.9 %


def test_sensor_states_are_held_while_the_reacquisition_settles():
    """For reacquire_hold after the shift the updates estimate attitude, velocity and
    position only: the accelerometer and gyro bias estimates do not move; after it
    they are estimated again."""
    nav, *_, held = speed_knocked(-12.0)
    hold = nav.cfg.reacquire_hold
    first = next(i for i, h in enumerate(held) if math.isfinite(h[1]))
    t_shift = held[first][1] - hold
    inside = [h for h in held if t_shift + 0.05 <= h[0] < t_shift + hold]
    after = [h for h in held if h[0] >= t_shift + hold + 3.0]
    assert len(inside) > 50 and after
    for a, b in itertools.pairwise(inside):
        if b[1] != a[1]:          # a second shift restarts the hold
            continue
        np.testing.assert_array_equal(a[2], b[2])
        np.testing.assert_array_equal(a[3], b[3])
    assert not np.array_equal(inside[-1][2], after[-1][2])
