"""Terrain compensation on the simulator: the navigator's control point versus
the uncompensated antenna projection, against the simulator's truth."""

import math

import numpy as np
import pytest

from canav.guidance.control_point import antenna_projection, control_point
from canav.guidance.lines import ABLine, Swaths, SwathTracker
from canav.nav.config import NavConfig
from canav.nav.navigator import Navigator
from canav.samples import GnssFix, ImuSample, SpeedSample
from canav.sim.scenario import scenario, simulate


@pytest.fixture(scope="module")
def errors():
    cfg = scenario("short", terrain_slope_deg=5.0, seed=4)
    run = simulate(cfg)
    nav = Navigator(NavConfig.from_control_point_levers(cfg.imu_lever, cfg.antenna_lever))
    l_cp = -np.asarray(cfg.imu_lever, float)
    l_ant = np.asarray(cfg.antenna_lever, float) - np.asarray(cfg.imu_lever, float)
    h_ant = -cfg.antenna_lever[2]          # antenna height above the ground point
    fl = run.line
    line = ABLine((fl.lat_a, fl.lon_a, fl.height), (fl.lat_b, fl.lon_b, fl.height))
    sw = Swaths(fl.swath_width)
    est, unc, true = (SwathTracker(line, sw) for _ in range(3))
    rows = []
    for s in run.samples:
        if isinstance(s, GnssFix):
            nav.gnss(s)
        elif isinstance(s, SpeedSample):
            nav.speed(s)
        elif isinstance(s, ImuSample):
            sol = nav.imu(s)
            # straight parts, after 10 s of convergence on the first
            if not sol.valid or not any(a + 10.0 <= s.t <= b for a, b in run.pass_times):
                continue
            cp = control_point(sol, l_cp)
            up = antenna_projection(sol, l_ant, l_cp)
            tr = run.truth.at(s.t)
            x_true = true.locate(float(tr.cp_lat), float(tr.cp_lon), float(tr.yaw)).xte
            t_est = est.locate(cp.lat, cp.lon, sol.yaw)
            rows.append((t_est.xte - x_true, unc.locate(up.lat, up.lon, sol.yaw).xte - x_true,
                         h_ant * math.sin(float(tr.roll)), t_est.swath))
    r = np.array(rows)
    assert len(r) > 500 and set(r[:, 3]) == {0.0, 1.0}   # both passes evaluated
    return r


def test_compensated_control_point_meets_the_navigation_figure(errors):
    e = errors[:, 0]
    assert abs(e.mean()) < 0.01
    assert e.std() < 0.015


def test_antenna_projection_misses_by_the_roll_offset(errors):
    comp, unc, roll_offset = errors[:, 0], errors[:, 1], errors[:, 2]
    assert np.std(roll_offset) > 0.03            # the terrain rolls enough to matter
    assert np.sqrt(np.mean(unc ** 2)) > 0.015    # the uncompensated point misses 1.5 cm
    # and what it misses by is the roll-induced offset h sin(roll)
    resid = unc - roll_offset
    assert np.std(resid) < 0.015
    assert np.corrcoef(unc, roll_offset)[0, 1] > 0.95
    assert np.sqrt(np.mean(comp ** 2)) < 0.5 * np.sqrt(np.mean(unc ** 2))
