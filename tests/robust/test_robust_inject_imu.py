"""Bad IMU input injected into a simulated run, at the Navigator (issue 6):
saturation, stuck values, figure-of-merit bits, half an epoch missing, huge and
degenerate values. Each test asserts the flags and states of the output, that
no field is NaN/inf while NAVIGATING/COASTING, that the covariance stays
symmetric positive definite, that no solution is silently wrong (an error
beyond 5 cm that its reported covariance does not cover), and that the
solution is back on the truth afterwards.

Not repeated here (tests/nav/test_robust_nav.py has them): NaN gyro component,
GYRO_ERROR for 2 s, all six values frozen, duplicate/late IMU samples."""

import dataclasses
import functools
import math

import numpy as np
import pytest

from canav.bus.inputs import InputConfig, InputDecoder
from canav.bus.sensors_out import SensorEncoder
from canav.nav.solution import NavFlag, NavState
from canav.samples import ImuFlag, ImuSample

from robust_helpers import (base_run, imu_times, in_window, replace_imu, run_checked, silently_wrong,
                            truth_errors)

DEG = math.pi / 180.0


@functools.lru_cache(maxsize=1)
def baseline():
    run = base_run()
    return run_checked(run)


def _check_run(samples, t_true=None):
    run = base_run()
    c = run_checked(run, samples)
    tt = imu_times(samples) if t_true is None else t_true
    err, nees = truth_errors(run, c.sols, tt)
    assert c.problems == [], c.problems[:5]
    return c, np.asarray(tt), err, nees


def _recovered(c, tt, err, t0, t1, limit=0.05):
    m = (tt >= t0) & (tt <= t1)
    assert all(s.state == NavState.NAVIGATING for s, k in zip(c.sols, m) if k)
    assert np.nanmax(err[m]) < limit


def _max_heading_error(c, tt, t0, t1):
    """Largest |heading error| against the truth of the valid solutions in [t0, t1]."""
    T = base_run().truth.at(tt)
    e = [abs(math.remainder(s.yaw - y, 2 * math.pi)) for s, y, t in zip(c.sols, T.yaw, tt)
         if s.valid and t0 <= t <= t1]
    assert e
    return max(e)


def _flagged(sols, t0, t1, flag):
    w = in_window(sols, t0, t1)
    assert w
    return all(s.flags & flag for s in w)


def test_baseline_is_sound():
    # the reference the injections are measured against: clean data, no flags
    c = baseline()
    run = base_run()
    tt = imu_times(run.samples)
    err, nees = truth_errors(run, c.sols, tt)
    assert c.problems == []
    assert silently_wrong(c.sols, err, nees) == []
    assert all(int(s.flags) == 0 for s in c.sols if s.t > 40)
    _recovered(c, tt, err, 40.0, 110.0)
    assert _max_heading_error(c, tt, 40.0, 70.0) < 0.3 * DEG      # the straight of pass 0


@pytest.mark.parametrize("duration", [0.3, 2.0])
def test_saturation_flag(duration):
    t0 = 60.0
    samples = replace_imu(base_run(), lambda s: dataclasses.replace(s, flags=ImuFlag.SATURATED)
                          if t0 < s.t < t0 + duration else s)
    c, tt, err, nees = _check_run(samples)
    assert _flagged(c.sols, t0 + 0.01, t0 + duration - 0.01, NavFlag.IMU_FAULT)
    inside = in_window(c.sols, t0, t0 + duration)
    # unusable for longer than NavConfig.imu_fault_limit (1 s) -> INVALID, before that NAVIGATING
    assert all(s.state == NavState.NAVIGATING for s in inside if s.t < t0 + 0.95)
    assert any(s.state == NavState.INVALID for s in inside) == (duration > 1.0)
    assert all(s.state == NavState.INVALID for s in inside if s.t > t0 + 1.15)
    assert c.nav.stats["imu_bad"] >= int(duration * 10) - 1
    assert silently_wrong(c.sols, err, nees) == []
    _recovered(c, tt, err, t0 + duration + 5.0, 110.0)


def test_saturation_through_the_bus():
    """A 300 deg/s yaw rate cannot be carried by ARI (+-250 deg/s): the encoder
    clips it, the decoder flags SATURATED, the navigator IMU_FAULT."""
    enc, dec = SensorEncoder(), InputDecoder()

    def through_bus(s):
        if 60.0 < s.t < 60.35:
            s = dataclasses.replace(s, gyro=np.array([s.gyro[0], s.gyro[1], 300.0 * DEG]))
            [r] = [o for m in enc.imu(s) for o in dec.feed(m)]
            assert r.flags & ImuFlag.SATURATED
            return r
        return s

    c, tt, err, nees = _check_run(replace_imu(base_run(), through_bus))
    assert _flagged(c.sols, 60.01, 60.34, NavFlag.IMU_FAULT)
    assert silently_wrong(c.sols, err, nees) == []
    # the clipped 252 deg/s was not integrated: the heading stays within the
    # issue's 0.3 deg (the bound through a whole 30 s GNSS outage)
    assert _max_heading_error(c, tt, 60.0, 66.0) < 0.3 * DEG
    _recovered(c, tt, err, 65.0, 110.0)


def test_figure_of_merit_degraded_is_flagged_and_still_used():
    flags = ImuFlag.GYRO_DEGRADED | ImuFlag.ACCEL_DEGRADED
    samples = replace_imu(base_run(), lambda s: dataclasses.replace(s, flags=flags) if 60 < s.t < 70 else s)
    c, tt, err, nees = _check_run(samples)
    inside = in_window(c.sols, 60.01, 69.99)
    assert all(s.flags & NavFlag.IMU_DEGRADED and not s.flags & NavFlag.IMU_FAULT for s in inside)
    assert all(s.state == NavState.NAVIGATING for s in inside)
    assert c.nav.stats["imu_bad"] == 0          # degraded values are used, not held
    _recovered(c, tt, err, 60.0, 110.0)


@pytest.mark.parametrize("duration", [0.3, 2.0])
def test_figure_of_merit_accel_error(duration):
    """ACCS figure of merit 2 (error) with the decoder's n/a component: IMU_FAULT,
    and INVALID once unusable for longer than the fault limit."""
    t0 = 60.0
    samples = replace_imu(base_run(), lambda s: dataclasses.replace(
        s, flags=ImuFlag.ACCEL_ERROR, accel=np.array([s.accel[0], math.nan, s.accel[2]]))
        if t0 < s.t < t0 + duration else s)
    c, tt, err, nees = _check_run(samples)
    assert _flagged(c.sols, t0 + 0.01, t0 + duration - 0.01, NavFlag.IMU_FAULT)
    inside = in_window(c.sols, t0, t0 + duration)
    assert any(s.state == NavState.INVALID for s in inside) == (duration > 1.0)
    assert silently_wrong(c.sols, err, nees) == []
    _recovered(c, tt, err, t0 + duration + 5.0, 110.0)


def test_figure_of_merit_error_with_finite_values_is_not_used():
    """ARI figure of merit 2 while the rates look plausible: the sensor says they
    are wrong, so they must not be integrated (a 5 deg/s error would turn the
    heading by 1.5 deg in 0.3 s)."""
    samples = replace_imu(base_run(), lambda s: dataclasses.replace(
        s, flags=ImuFlag.GYRO_ERROR, gyro=s.gyro + np.array([0.0, 0.0, 5.0 * DEG])) if 60 < s.t < 60.35 else s)
    c, tt, err, nees = _check_run(samples)
    assert _flagged(c.sols, 60.01, 60.34, NavFlag.IMU_FAULT)
    assert _max_heading_error(c, tt, 60.0, 66.0) < 0.3 * DEG
    assert silently_wrong(c.sols, err, nees) == []


@pytest.mark.parametrize("half", ["gyro", "accel"])
def test_stuck_half_epoch_is_detected(half):
    """One half of the IMU frozen (the sensor repeats its last ARI or ACCS
    values) while the other half is live: the frozen half is a stuck value and
    must be flagged IMU_FAULT within the fault limit (1 s), like six frozen values."""
    frozen = {}

    def freeze(s):
        if 60.0 < s.t < 62.0:
            v = frozen.setdefault("v", (s.gyro if half == "gyro" else s.accel).copy())
            return dataclasses.replace(s, **{half: v.copy()})
        return s

    c, tt, err, nees = _check_run(replace_imu(base_run(), freeze))
    assert _flagged(c.sols, 61.0, 61.99, NavFlag.IMU_FAULT)
    assert silently_wrong(c.sols, err, nees) == []
    _recovered(c, tt, err, 67.0, 110.0)


@pytest.mark.parametrize("missing", ["gyro", "accel"])
def test_half_epoch_missing(missing):
    """The decoder's output for a missing ARI or ACCS: NaN components and
    GYRO_MISSING / ACCEL_MISSING. Flagged IMU_DEGRADED, never NaN out."""
    flag = ImuFlag.GYRO_MISSING if missing == "gyro" else ImuFlag.ACCEL_MISSING
    samples = replace_imu(base_run(), lambda s: dataclasses.replace(
        s, flags=flag, **{missing: np.full(3, math.nan)}) if 60 < s.t < 60.35 else s)
    c, tt, err, nees = _check_run(samples)
    inside = in_window(c.sols, 60.01, 60.34)
    assert all(s.flags & NavFlag.IMU_DEGRADED and s.state == NavState.NAVIGATING for s in inside)
    assert c.nav.stats["imu_bad"] == 3
    assert silently_wrong(c.sols, err, nees) == []
    _recovered(c, tt, err, 65.0, 110.0)


def test_half_epochs_through_the_decoder():
    """ACCS frames lost for 0.3 s on the bus: the decoder emits flagged halves
    (feed and flush), the navigator degrades and recovers."""
    enc, dec = SensorEncoder(), InputDecoder(InputConfig(pair_window=0.005))

    def through_bus(s):
        frames = enc.imu(s)
        if 60.0 < s.t < 60.35:
            frames = frames[:1]                      # ARI only
        out = [o for m in frames for o in dec.feed(m)]
        out += dec.flush(s.t + 0.05)
        return out

    samples = replace_imu(base_run(), through_bus)
    halves = [s for s in samples if isinstance(s, ImuSample) and s.flags & ImuFlag.ACCEL_MISSING]
    assert len(halves) == 3 and dec.stats.half_epochs == 3
    c, tt, err, nees = _check_run(samples)
    assert _flagged(c.sols, 60.01, 60.34, NavFlag.IMU_DEGRADED)
    assert silently_wrong(c.sols, err, nees) == []
    _recovered(c, tt, err, 65.0, 110.0)


def test_huge_unflagged_value_does_not_break_the_filter():
    """One epoch with an absurd but finite, unflagged specific force (1e30 m/s^2):
    a NaN-producing corner case. No NaN/inf out, covariance kept SPD, and the
    output is flagged (IMU_FAULT or FILTER_RESET) rather than silently wrong."""
    samples = replace_imu(base_run(), lambda s: dataclasses.replace(s, accel=np.array([1e30, 0.0, -9.8]))
                          if 60.0 < s.t < 60.11 else s)
    c, tt, err, nees = _check_run(samples)
    w = in_window(c.sols, 60.0, 60.11)
    assert any(s.flags & (NavFlag.IMU_FAULT | NavFlag.FILTER_RESET) for s in w)
    assert silently_wrong(c.sols, err, nees, excuse=NavFlag.FILTER_RESET) == []
    _recovered(c, tt, err, 66.0, 110.0)


def test_degenerate_time_steps_and_values():
    """Corner cases of the mechanisation: an epoch 1 us after the previous one,
    an epoch at t = inf, a gyro vector of the wrong length. None may crash or
    produce NaN/inf."""
    prev = [0.0]

    def mangle(s):
        t_prev, prev[0] = prev[0], s.t
        if 60.0 < s.t < 60.11:
            return [dataclasses.replace(s, t=t_prev + 1e-6), s]
        if 61.0 < s.t < 61.11:
            return [dataclasses.replace(s, t=math.inf), s]
        if 62.0 < s.t < 62.11:
            return [dataclasses.replace(s, gyro=np.zeros(2)), dataclasses.replace(s, t=s.t + 1e-3)]
        return s

    samples = replace_imu(base_run(), mangle)
    # a sample at t = inf is skipped and the previous solution repeated: its truth
    # time is the previous sample's
    tt, last = [], 0.0
    for s in samples:
        if isinstance(s, ImuSample):
            last = s.t if math.isfinite(s.t) else last
            tt.append(last)
    tt = np.array(tt)
    c, tt, err, nees = _check_run(samples, tt)
    assert silently_wrong(c.sols, err, nees) == []
    _recovered(c, tt, err, 68.0, 110.0)
