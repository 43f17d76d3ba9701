"""The smoother over the forward filter's optional blocks (mount residual, GNSS
latency, time-correlated GNSS error), on an IMU mounted off the vehicle axes and a
receiver with an unknown latency, against the simulator's truth."""

import dataclasses
import math

import numpy as np
import pytest

from canav.eval.evaluate import compare, nav_config_for, track_from_solutions
from canav.nav import attitude
from canav.nav.navigator import Navigator
from canav.post.recorder import FilterRecorder
from canav.post.smoothing import navigate_and_smooth, smooth_solutions
from canav.samples import ImuSample
from canav.sim.scenario import scenario, simulate

DEG = math.pi / 180.0
LATENCY = 0.06
MOUNT_PITCH, MOUNT_YAW = 1.5 * DEG, -2.5 * DEG


@pytest.fixture(scope="module")
def mounted():
    cfg = scenario("short", seed=1)
    g = dataclasses.replace(cfg.gnss, latency=LATENCY, report_t_meas=False)
    run = simulate(cfg.replace(gnss=g, gnss_latency=LATENCY))
    c_vb = attitude.euler_to_dcm(0.0, MOUNT_PITCH, MOUNT_YAW).T        # x_imu = C_v^b x_vehicle
    run = dataclasses.replace(run, samples=[
        ImuSample(s.t, c_vb @ s.gyro, c_vb @ s.accel, s.flags, s.source, s.latency)
        if isinstance(s, ImuSample) else s for s in run.samples])
    ncfg = nav_config_for(run, latency_state=True)      # as the service's `latency: auto`
    nav = Navigator(ncfg)
    assert all(b in nav.layout for b in ("mount", "latency", "gnss_bias"))
    rec = FilterRecorder().attach(nav)
    sols, tau = [], []
    for s in run.samples:
        sol = nav.feed(s)
        if sol is not None:
            sols.append(sol)
            rec.count_solution()
            tau.append(nav.latency_estimate)
    nav.settle()
    st = smooth_solutions(sols, rec, nav.layout)
    return run, ncfg, sols, st, np.array(tau)


def test_smoothed_vehicle_attitude_includes_the_mount_residual(mounted):
    """The forward solution's attitude is the INS body's with a zero mount estimate;
    the smoother separates the body's heading error from the mount residual over
    the whole log, so the vehicle's heading is the body's corrected by both
    (psi = phi - C_b^n mu). Correcting by phi alone made the smoothed heading
    4 x worse than the forward one."""
    run, ncfg, sols, st, _ = mounted
    assert st.n_unlinked == 0
    fe = compare(run, track_from_solutions(run, sols, ncfg))
    se = compare(run, track_from_solutions(run, st.solutions, ncfg))
    m = fe.gnss_mask
    assert np.nanstd(se.heading[m]) < 0.8 * np.nanstd(fe.heading[m])
    assert abs(np.nanmean(se.heading[m])) < 0.2 * DEG
    assert np.nanstd(se.xte[m]) < np.nanstd(fe.xte[m])
    # its covariance: the vehicle heading's, A P A^T, covers the error
    ys = np.array([s.euler_std[2] for s in st.solutions])
    ok = m & np.isfinite(se.heading) & (ys > 0)
    assert np.mean(np.abs(se.heading[ok]) <= 3.0 * ys[ok]) >= 0.95
    nees = np.mean((se.heading[ok] / ys[ok]) ** 2)
    assert 0.3 < nees < 3.0


def test_whole_log_latency_is_used_from_the_first_fix(mounted):
    """The latency estimate of the whole log at every epoch: the smoothed latency
    (forward estimate minus its smoothed residual) is right from the start, where
    the forward filter is still at its prior."""
    run, _, sols, st, tau = mounted
    truth = LATENCY + 0.5 * run.config.gnss.latency_jitter
    L = st.blocks["latency"]
    t = np.array([s.t for s in sols])
    tau_s = tau - st.err[:, L.start]
    sig_s = st.sigma[:, L.start]
    early = st.smoothed & (t < t[0] + 60.0)
    assert np.sqrt(np.mean((tau[early] - truth) ** 2)) > 0.03       # forward: still near its 0 prior
    assert np.max(np.abs(tau_s[early] - truth)) < 0.015
    assert np.all(np.abs(tau_s[early] - truth) < 3.0 * sig_s[early])


def test_a_fix_type_change_restarts_the_gnss_bias_without_cutting_the_log():
    """RTK float and back: the filter re-sets its GNSS-bias block (another error
    process). The recorder makes that a step whose transition cuts only that block
    off from the past, so every other state stays linked across it (without it the
    implied process noise is indefinite and the whole step is not linked)."""
    run = simulate(scenario("short", seed=4, float_spells=(((1, 0.3), 20.0),)))
    cfg = nav_config_for(run)
    fwd, st, nav = navigate_and_smooth(run.samples, cfg)
    assert nav.layout.gnss_bias is not None
    assert st.n_unlinked == 0 and st.steps.gains_clipped == 0
    assert int(np.sum(~st.steps.linked[:-1])) <= 1       # the first step only (before the first link)
    fe = compare(run, track_from_solutions(run, fwd, cfg))
    se = compare(run, track_from_solutions(run, st.solutions, cfg))
    m = fe.gnss_mask
    assert np.nanstd(se.xte[m]) < 0.7 * np.nanstd(fe.xte[m])
    assert np.nanstd(se.heading[m]) < 0.7 * np.nanstd(fe.heading[m])
