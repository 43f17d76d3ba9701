"""Timing faults and bad GNSS / speed input at the Navigator (issue 6):
receive clock jumps within the jump limit, sensor silence and return, duplicate,
reordered and late GNSS fixes, gross outliers before the INS runs, and
NaN-producing GNSS and speed fields. Each test asserts flags and states, no
NaN/inf while NAVIGATING/COASTING, the covariance symmetric positive definite,
no silently wrong solution (error beyond 5 cm not covered by the reported
covariance), and the return to the truth.

Not repeated here (tests/nav/test_robust_nav.py has them): clock jumps of
-1000 s and +50 s, duplicate and reordered IMU samples, NaN latitude, NO_FIX
and height-less fixes, the 1 m outlier while navigating, persistent shifts."""

import dataclasses
import functools
import math

import numpy as np
import pytest

from canav.nav import earth
from canav.nav.solution import NavFlag, NavState
from canav.samples import FixMethod, GnssFix, ImuSample, SpeedSample

from canav.nav.navigator import Navigator
from canav.sim.faults import shift_receive_clock

from robust_helpers import (base_run, imu_times, in_window, nav_config, run_checked, silently_wrong, sim,
                            truth_errors)


@functools.lru_cache(maxsize=1)
def baseline():
    run = base_run()
    return run, run_checked(run)


def speed_run():
    return sim("short", duration=110.0, wheel_speed=True)


def _check(run, samples, t_true=None):
    c = run_checked(run, samples)
    tt = imu_times(samples) if t_true is None else np.asarray(t_true)
    err, nees = truth_errors(run, c.sols, tt)
    assert c.problems == [], c.problems[:5]
    return c, tt, err, nees


def _recovered(c, tt, err, t0, t1, limit=0.05):
    m = (tt >= t0) & (tt <= t1)
    assert m.any()
    states = {s.state for s, k in zip(c.sols, m) if k}
    assert states == {NavState.NAVIGATING}, states
    assert np.nanmax(err[m]) < limit


# ------------------------------------------------------------------ clock jumps
@pytest.mark.parametrize("delta", [-0.5, -1.5, 1.0])
def test_receive_clock_jump_within_the_jump_limit(delta):
    """A jump of the receive clock smaller than NavConfig.time_jump_limit (2 s):
    the output must say so (TIME_JUMP) and must not be silently wrong: the
    vehicle did not move by |delta| * speed although the clock says so."""
    run = base_run()
    t0 = 60.0
    samples = shift_receive_clock(run.samples, t0, delta)
    c, tt, err, nees = _check(run, samples, imu_times(run.samples))   # truth at the true times
    # backwards is unambiguous (TIME_JUMP); forwards looks like a gap of the IMU
    # (all frames lost), which is flagged IMU_DEGRADED
    flag = NavFlag.TIME_JUMP if delta < 0 else NavFlag.TIME_JUMP | NavFlag.IMU_DEGRADED
    assert any(s.flags & flag for s in c.sols if abs(s.t - t0) < 2.5)
    assert silently_wrong(c.sols, err, nees, excuse=NavFlag.TIME_JUMP) == []
    _recovered(c, tt, err, t0 + 5.0, 110.0)


# ------------------------------------------------------------ silence and return
@pytest.mark.parametrize("t0,duration", [(60.0, 1.0), (60.0, 5.0), (72.0, 5.0), (60.0, 30.0)])
def test_imu_silence_and_return(t0, duration):
    """IMU frames stop (GNSS continues) and return: on a straight (60 s), in the
    headland turn (72 s, the heading changes while the IMU is silent), and for
    30 s across the turn. The navigator outputs nothing while silent (the
    service flags IMU_SILENT); when the IMU returns the first solution is
    flagged, none is silently wrong, and it is back under 5 cm within 10 s."""
    run = base_run()
    samples = [s for s in run.samples if not (isinstance(s, ImuSample) and t0 < s.t < t0 + duration)]
    c, tt, err, nees = _check(run, samples)
    back = [s for s in c.sols if s.t > t0 + duration]
    assert back[0].flags & (NavFlag.TIME_JUMP | NavFlag.IMU_DEGRADED | NavFlag.FILTER_RESET)
    assert silently_wrong(c.sols, err, nees, excuse=NavFlag.TIME_JUMP | NavFlag.FILTER_RESET) == []
    _recovered(c, tt, err, t0 + duration + 10.0, 110.0)


def test_wheel_speed_silence_and_return():
    """Wheel speed frames stop for 10 s and return: not used while silent (older
    than NavConfig.speed_timeout), used again afterwards; no spurious REVERSE."""
    run = speed_run()
    samples = [s for s in run.samples if not (isinstance(s, SpeedSample) and 60.0 < s.t < 70.0)]
    nav_used = []
    nav = Navigator(nav_config(run))
    sols = []
    for s in samples:
        if isinstance(s, ImuSample):
            sols.append(nav.imu(s))
            if 59.0 < s.t < 80.0:
                nav_used.append((s.t, nav.stats["speed_used"]))
        elif isinstance(s, GnssFix):
            nav.gnss(s)
        elif isinstance(s, SpeedSample):
            nav.speed(s)
    used = dict(nav_used)
    ts = np.array(list(used))
    n = np.array(list(used.values()))
    # not used while silent (after the speed timeout), used again when it returns
    quiet = (ts > 60.6) & (ts < 70.0)
    assert np.ptp(n[quiet]) == 0
    assert n[ts > 75.0][-1] > n[quiet][-1] + 30
    assert not any(s.flags & NavFlag.REVERSE for s in sols if s.valid)
    err, nees = truth_errors(run, sols, imu_times(samples))
    m = imu_times(samples) > 40.0
    assert np.nanmax(err[m]) < 0.05


# --------------------------------------------------- duplicate, reordered, late fixes
def _fix_window(run, fn, t0=60.0, t1=80.0):
    out = []
    for s in run.samples:
        if isinstance(s, GnssFix) and t0 < s.t < t1:
            r = fn(s)
            out.extend(r if isinstance(r, list) else [r])
        else:
            out.append(s)
    out.sort(key=lambda s: s.t)
    return out


def _pos_std(sols, t0, t1):
    return np.array([math.sqrt(s.pos_cov_ned[0, 0] + s.pos_cov_ned[1, 1]) for s in sols if t0 <= s.t <= t1])


def test_duplicate_gnss_fixes_add_no_information():
    """Every fix received twice (a repeated frame): the second copy carries no
    new information, so the reported position std must not shrink (a filter
    that uses it twice claims sqrt(2) better accuracy than it has)."""
    run, c0 = baseline()
    samples = _fix_window(run, lambda s: [s, s])
    c, tt, err, nees = _check(run, samples)
    ratio = _pos_std(c.sols, 62.0, 80.0) / _pos_std(c0.sols, 62.0, 80.0)
    assert np.min(ratio) > 0.97
    assert silently_wrong(c.sols, err, nees) == []


def test_reordered_gnss_fixes():
    """Consecutive fixes swapped on the bus: each is applied at its own time of
    validity; the result equals the clean run within millimetres."""
    run, c0 = baseline()
    out = list(run.samples)
    idx = [i for i, s in enumerate(out) if isinstance(s, GnssFix) and 60.0 < s.t < 80.0]
    for a, b in zip(idx[::2], idx[1::2]):
        fa, fb = out[a], out[b]
        out[a], out[b] = dataclasses.replace(fb, t=fa.t), dataclasses.replace(fa, t=fb.t)
    c, tt, err, nees = _check(run, out)
    err0, _ = truth_errors(run, c0.sols, imu_times(run.samples))
    m = tt > 60.0
    assert np.nanmax(np.abs(err[m] - err0[m])) < 0.01
    assert silently_wrong(c.sols, err, nees) == []


@pytest.mark.parametrize("late", [0.3, 3.0])
def test_late_gnss_fixes(late):
    """Fixes arriving `late` seconds after their time of validity: within the
    state history (1.5 s) they are applied in the past and the output stays on
    the truth; beyond it they are stale, counted, and the output coasts
    (COASTING, GNSS_LOST, DEAD_RECKONING) with a std that covers its error."""
    run, _ = baseline()
    samples = _fix_window(run, lambda s: dataclasses.replace(s, t=s.t + late))
    c, tt, err, nees = _check(run, samples)
    inside = in_window(c.sols, 62.0 + late, 80.0)
    if late < 1.0:
        assert c.nav.stats["gnss_stale"] == 0
        assert all(s.state == NavState.NAVIGATING for s in inside)
        assert np.nanmax(err[(tt > 60.0) & (tt < 85.0)]) < 0.05
    else:
        assert c.nav.stats["gnss_stale"] > 150
        assert all(s.state == NavState.COASTING and s.flags & NavFlag.GNSS_LOST
                   and s.fix_method == FixMethod.DEAD_RECKONING for s in inside)
    assert silently_wrong(c.sols, err, nees) == []
    _recovered(c, tt, err, 90.0, 110.0)


# ------------------------------------------------------------- gross outliers
@pytest.mark.parametrize("t_bad", [10.0, 22.0])
def test_gross_outlier_before_the_ins_runs(t_bad):
    """One fix 100 m off while levelling (10 s, stationary) or while the heading
    is pending (22 s, starting to move): the 12-state filter and the INS start
    must not take it; the run navigates as the clean one does."""
    run, c0 = baseline()
    out, done = [], False
    for s in run.samples:
        out.append(s)
        if isinstance(s, GnssFix) and s.t > t_bad and not done:
            lat, lon, h = earth.offset_geodetic(s.lat, s.lon, s.height, np.array([100.0, 0.0, 0.0]))
            out.append(dataclasses.replace(s, lat=lat, lon=lon, height=h))
            done = True
    c, tt, err, nees = _check(run, out)
    assert silently_wrong(c.sols, err, nees) == []
    _recovered(c, tt, err, 40.0, 110.0)


# ------------------------------------------------------ NaN-producing GNSS fields
BAD_FIX_FIELDS = [dict(hdop=0.0), dict(hdop=-1.0), dict(hdop=math.inf), dict(hdop=math.nan), dict(hdop=1e30),
                  dict(method=None), dict(num_sats=0), dict(height=math.inf), dict(height=1e9),
                  dict(t_meas=math.nan), dict(t_meas=math.inf), dict(t=math.inf), dict(lon=None),
                  dict(lat=math.pi / 2)]


def test_nan_producing_gnss_fields_while_navigating():
    """Extra fixes with degenerate fields (each kind ten times, between clean
    fixes) while navigating: never a crash, NaN or a non-SPD covariance, and
    the output stays on the truth."""
    run, _ = baseline()
    out, k = [], 0
    for s in run.samples:
        out.append(s)
        if isinstance(s, GnssFix) and 50.0 < s.t < 50.0 + 0.1 * 10 * len(BAD_FIX_FIELDS):
            out.append(dataclasses.replace(s, **BAD_FIX_FIELDS[k // 10 % len(BAD_FIX_FIELDS)]))
            k += 1
    c, tt, err, nees = _check(run, out)
    assert silently_wrong(c.sols, err, nees) == []
    assert np.nanmax(err[tt > 40.0]) < 0.05


def test_nan_producing_gnss_fields_while_aligning():
    """The same degenerate fixes while levelling (before the INS runs): the
    navigator still starts and reaches RTK accuracy."""
    run, _ = baseline()
    out, k = [], 0
    for s in run.samples:
        out.append(s)
        if isinstance(s, GnssFix) and 2.0 < s.t < 2.0 + 0.1 * 10 * len(BAD_FIX_FIELDS):
            out.append(dataclasses.replace(s, **BAD_FIX_FIELDS[k // 10 % len(BAD_FIX_FIELDS)]))
            k += 1
    c, tt, err, nees = _check(run, out)
    assert silently_wrong(c.sols, err, nees) == []
    _recovered(c, tt, err, 40.0, 110.0)


def test_nan_producing_speed_fields():
    """Degenerate wheel-speed samples between the real ones: ignored."""
    run = speed_run()
    bad = [math.nan, math.inf, -1.0, 1e9, None]
    out, k = [], 0
    for s in run.samples:
        out.append(s)
        if isinstance(s, SpeedSample) and 50.0 < s.t < 55.0:
            out.append(dataclasses.replace(s, speed=bad[k % len(bad)]))
            out.append(dataclasses.replace(s, t=math.nan))
            out.append(dataclasses.replace(s, direction=5))
            k += 1
    c, tt, err, nees = _check(run, out)
    assert silently_wrong(c.sols, err, nees) == []
    assert np.nanmax(err[tt > 40.0]) < 0.05
