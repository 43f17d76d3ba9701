"""The evaluation against truth, with solutions whose errors are known:
solutions made from the simulator's truth plus prescribed offsets must give
exactly those offsets back as errors (and a report that shows them)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from canav.eval.evaluate import (EvalOptions, compare, nav_config_for, summarise,
                                 track_from_solutions)
from canav.eval.report import json_report, text_report
from canav.nav import attitude, earth
from canav.nav.solution import NavSolution, NavState
from canav.samples import ImuSample
from canav.sim.scenario import scenario, simulate

LATERAL = 0.10          # m, to the right of the body
YAW_OFF = math.radians(0.5)
RATE_OFF = 0.01         # rad/s
BIAS_OFF = 0.001        # rad/s
SIGMA = 0.1             # m, reported horizontal 1-sigma


@pytest.fixture(scope="module")
def fake():
    run = simulate(scenario("short", seed=4, outages=(((1, 0.3), 5.0),)))
    t = np.array([s.t for s in run.samples if isinstance(s, ImuSample)])
    tr = run.truth.at(t)
    sols = []
    for i in range(len(t)):
        c = attitude.euler_to_dcm(tr.roll[i], tr.pitch[i], tr.yaw[i])
        lat, lon, h = earth.offset_geodetic(tr.lat[i], tr.lon[i], tr.h[i], c @ np.array([0.0, LATERAL, 0.0]))
        sols.append(NavSolution(
            t=float(t[i]), state=NavState.NAVIGATING if t[i] > 5.0 else NavState.LEVELLING,
            lat=lat, lon=lon, height=h, vel_ned=tr.vel_ned[i].copy(),
            roll=float(tr.roll[i]), pitch=float(tr.pitch[i]), yaw=float(tr.yaw[i]),
            rates=tr.w_nb[i] + RATE_OFF, pos_cov_ned=np.diag([SIGMA**2, SIGMA**2, 0.04]),
            att_cov=np.zeros((3, 3)), euler_std=np.full(3, 0.001),
            gyro_bias=tr.gyro_bias[i] + BIAS_OFF))
    nav_cfg = nav_config_for(run)
    track = track_from_solutions(run, sols, nav_cfg)
    err = compare(run, track, EvalOptions(settle=10.0))
    # the same with a heading offset only (position exact)
    sols2 = []
    for s, i in zip(sols, range(len(t))):
        s2 = NavSolution(t=s.t, state=s.state, lat=float(tr.lat[i]), lon=float(tr.lon[i]),
                         height=float(tr.h[i]), vel_ned=s.vel_ned, roll=s.roll, pitch=s.pitch,
                         yaw=float(attitude.wrap_2pi(s.yaw + YAW_OFF)), rates=s.rates,
                         pos_cov_ned=s.pos_cov_ned, att_cov=s.att_cov, euler_std=s.euler_std,
                         gyro_bias=s.gyro_bias)
        sols2.append(s2)
    err2 = compare(run, track_from_solutions(run, sols2, nav_cfg), EvalOptions(settle=10.0))
    return run, tr, err, err2


def _on_passes(run, err):
    """GNSS available and on the straight passes (not in the headland)."""
    m = np.zeros(len(err.t), dtype=bool)
    for t0, t1 in run.pass_times:
        m |= (err.t > t0 + 3.0) & (err.t < t1 - 3.0)
    return m & err.gnss_mask


def test_cross_track_error_of_a_lateral_offset(fake):
    run, tr, err, _ = fake
    m = _on_passes(run, err)
    assert m.sum() > 500
    # the estimated control point lies 10 cm right of the true one, on
    # passes in both directions
    np.testing.assert_allclose(err.xte[m], LATERAL, atol=1e-3)
    assert np.any(err.xte_true[m] != 0.0)
    # horizontally the body's right axis is shortened by the roll angle
    right_h = np.array([np.hypot(*attitude.euler_to_dcm(r, p, y)[:2, 1])
                        for r, p, y in zip(tr.roll[m], tr.pitch[m], tr.yaw[m])])
    np.testing.assert_allclose(err.horizontal[m], LATERAL * right_h, atol=1e-6)
    # the uncompensated antenna projection adds the roll-induced offset
    # h_antenna * sin(roll) (3 m antenna height)
    expect = LATERAL + 3.0 * np.sin(tr.roll[m])
    np.testing.assert_allclose(err.xte_uncompensated[m], expect, atol=2e-3)
    np.testing.assert_allclose(err.heading[m], 0.0, atol=1e-12)
    np.testing.assert_allclose(err.yaw_rate[m], RATE_OFF, atol=1e-12)
    np.testing.assert_allclose(err.gyro_bias_error, BIAS_OFF, atol=1e-9)
    # NEES of a 10 cm error with a 10 cm sigma: 1
    np.testing.assert_allclose(err.nees_h[m], right_h ** 2, atol=1e-6)


def test_heading_error_and_its_lever_arm_effect(fake):
    run, tr, _, err2 = fake
    m = _on_passes(run, err2)
    np.testing.assert_allclose(np.degrees(err2.heading[m]), 0.5, atol=1e-9)
    # the control point 0.5 m behind the IMU swings left when the heading is
    # too far clockwise: 0.5 m * sin(0.5 deg) to the left
    np.testing.assert_allclose(err2.xte[m], -0.5 * math.sin(YAW_OFF), atol=2e-4)


def test_masks_outage_windows_and_summary(fake):
    run, tr, err, _ = fake
    (t0, d), = run.outages
    assert not np.any(err.gnss_mask & (err.t >= t0) & (err.t < t0 + d + 10.0))
    assert not np.any(err.gnss_mask & (err.t < run.pass_times[0][0] + 10.0))
    (o,) = err.outages
    assert o.max_during == pytest.approx(LATERAL, abs=1e-6)
    assert o.recovery_time == math.inf        # never below 3 cm: the offset stays
    s = summarise([err])
    straight = err.gnss_mask & ~err.turn_mask
    assert s["xtrack_straight_m"]["mean"] == pytest.approx(np.mean(err.xte[straight]), rel=1e-12)
    assert s["xtrack_straight_m"]["n"] == straight.sum()
    assert s["yaw_rate_dps"]["mean"] == pytest.approx(math.degrees(RATE_OFF), rel=1e-9)
    assert s["nees_h"]["mean"] == pytest.approx(1.0, abs=0.01)

    class E:
        scenario, nhc, imu_rate, summary = "short", True, 10.0, s
    text = text_report(E)
    assert "Table 2" in text and "cross-track" in text
    data = json.loads(json_report(E))
    assert data["summary"]["xtrack_m"]["n"] == s["xtrack_m"]["n"]
