"""The scripted field run and the scenarios: geometry of the passes and
turns, terrain attitude, stationary start, events in the right places,
reproducibility by seed, saving and the candump log."""

from __future__ import annotations

import math

import numpy as np
import pytest

from canav.nav import attitude, earth
from canav.samples import FixMethod, GnssFix, ImuSample, SpeedSample
from canav.sim.scenario import SCENARIOS, scenario, simulate

DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def paper():
    return simulate(scenario("paper", seed=1, passes=3, pass_length=200.0))


def _field_coords(run):
    """Along-track u and lateral w (right of the field heading) of the true
    control point, from geodetic positions (independent of the path's own
    north/east integration)."""
    tr = run.truth
    frame = earth.LocalFrame(run.line.lat_a, run.line.lon_a, run.line.height)
    ned = np.array([frame.to_ned(a, b, c) for a, b, c in zip(tr.cp_lat[::10], tr.cp_lon[::10], tr.cp_h[::10])])
    psi = run.line.heading
    u = ned[:, 0] * math.cos(psi) + ned[:, 1] * math.sin(psi)
    w = -ned[:, 0] * math.sin(psi) + ned[:, 1] * math.cos(psi)
    return tr.t[::10], u, w


def test_passes_are_parallel_one_swath_apart(paper):
    cfg = paper.config
    t, u, w = _field_coords(paper)
    for k, (t0, t1) in enumerate(paper.pass_times):
        m = (t > t0 + 5) & (t < t1 - 5)
        # wiggles of 5 cm around the pass line k swaths to the right
        assert np.all(np.abs(w[m] - k * cfg.swath_width) < 0.1), k
        assert np.ptp(u[m]) > 0.8 * cfg.pass_length
    # the headland turn reaches the configured yaw rate and stays in the headland
    yr = paper.truth.w_nb[:, 2]
    assert np.max(np.abs(yr)) == pytest.approx(17 * DEG, rel=0.03)
    assert np.all(u > -cfg.swath_width) and np.all(u < cfg.pass_length + cfg.swath_width)


def test_speeds_stationary_start_and_terrain_attitude(paper):
    tr = paper.truth
    cfg = paper.config
    still = tr.t < cfg.stationary_time
    assert np.all(np.abs(tr.speed[still]) < 1e-12)
    assert np.all(np.linalg.norm(tr.w_nb[still], axis=1) < 1e-12)
    moving = (tr.t > paper.pass_times[0][0] + 20) & (tr.t < paper.pass_times[0][1] - 20)
    v_h = np.hypot(tr.cp_vel_ned[:, 0], tr.cp_vel_ned[:, 1])    # planned as horizontal speed
    assert 2.0 <= np.min(v_h[moving]) and np.max(v_h) <= 3.5 + 1e-9
    # the body-x speed is the speed along the slope
    np.testing.assert_allclose(tr.speed, np.linalg.norm(tr.cp_vel_ned, axis=1), atol=1e-9)
    # rolling terrain: roll and pitch of a few degrees that vary along a pass
    assert 1.0 * DEG < np.max(np.abs(tr.roll)) < cfg.terrain_slope_deg * DEG
    assert 1.0 * DEG < np.max(np.abs(tr.pitch)) < cfg.terrain_slope_deg * DEG
    assert np.ptp(tr.roll[moving]) > 1.0 * DEG
    # the attitude's z axis is the surface normal: the terrain's gradient
    n, e = tr.north[::500], tr.east[::500]
    _, hn, he, *_ = paper.terrain.evaluate(n, e)
    for i in range(len(n)):
        c = attitude.euler_to_dcm(tr.roll[::500][i], tr.pitch[::500][i], tr.yaw[::500][i])
        normal = np.array([hn[i], he[i], 1.0]) / math.sqrt(1 + hn[i] ** 2 + he[i] ** 2)
        np.testing.assert_allclose(c[:, 2], normal, atol=1e-12)


def test_smooth_specific_force_and_rates():
    # C2 path: specific force and rates have no jumps on the fine grid
    run = simulate(scenario("paper", seed=1, passes=2, pass_length=120.0, truth_rate=500.0))
    tr = run.truth
    assert np.max(np.abs(np.diff(tr.f_b, axis=0))) < 0.01      # m/s^2 per 2 ms
    assert np.max(np.abs(np.diff(tr.w_nb, axis=0))) < 0.002    # rad/s per 2 ms


def test_reproducible_by_seed():
    a = simulate(scenario("short", seed=5))
    b = simulate(scenario("short", seed=5))
    c = simulate(scenario("short", seed=6))
    ga = np.array([s.gyro for s in a.of_type(ImuSample)])
    assert np.array_equal(ga, np.array([s.gyro for s in b.of_type(ImuSample)]))
    assert np.array_equal([f.lat for f in a.of_type(GnssFix)], [f.lat for f in b.of_type(GnssFix)])
    assert not np.allclose(ga[:100], np.array([s.gyro for s in c.of_type(ImuSample)])[:100])
    # the truth does not depend on the seed
    np.testing.assert_array_equal(a.truth.cp_lat, c.truth.cp_lat)
    ts = [s.t for s in a.samples]
    assert ts == sorted(ts)


def test_outage_scenario_has_no_fixes_mid_pass():
    run = simulate(scenario("outage", seed=2, passes=2, pass_length=200.0))
    (t0, d), = run.outages
    assert d == 10.0
    p0, p1 = run.pass_times[1]
    assert p0 + 0.3 * (p1 - p0) < t0 < p0 + 0.6 * (p1 - p0)
    tm = np.array([f.t_meas for f in run.of_type(GnssFix)])
    assert not np.any((tm >= t0) & (tm < t0 + d))
    assert np.sum((tm >= t0 - 5) & (tm < t0)) == 50 and np.sum((tm >= t0 + d) & (tm < t0 + d + 5)) == 50
    m = (run.truth.t >= t0) & (run.truth.t < t0 + d)
    assert np.array_equal(m, run.truth.in_outage)
    assert np.all(np.abs(run.truth.w_nb[m, 2]) < 2 * DEG)    # a straight part


def test_reverse_scenario_backs_up_with_direction_bits():
    run = simulate(scenario("reverse", seed=1, passes=2, pass_length=150.0))
    tr = run.truth
    back = tr.speed < -0.5
    assert back.any()
    # the reverse distance is the configured one
    dist = -np.sum(tr.speed[tr.speed < 0]) * (tr.t[1] - tr.t[0])
    assert dist == pytest.approx(run.config.reverse[0][1], rel=0.01)
    sp = run.of_type(SpeedSample)
    t_rev = np.array([s.t for s in sp if s.direction == -1])
    assert len(t_rev) > 0
    v = run.truth.at(t_rev - run.config.speed.delay).speed
    assert np.all(v < 0.02)
    # heading is kept while reversing (the tractor backs up along the pass)
    yaw = np.unwrap(tr.yaw[back])
    assert np.ptp(yaw) < 2 * DEG


def test_float_outlier_latency_scenarios():
    fl = simulate(scenario("float", seed=1, passes=2, pass_length=250.0))
    methods = {f.method for f in fl.of_type(GnssFix)}
    assert FixMethod.RTK_FLOAT in methods and FixMethod.RTK_FIXED in methods
    la = simulate(scenario("latency", seed=1, passes=2, pass_length=120.0))
    d = np.array([f.t - f.t_meas for f in la.of_type(GnssFix)])
    assert np.all(d >= 0.05) and np.all(d < 0.06)
    ol = simulate(scenario("outlier", seed=1, passes=2, pass_length=120.0))
    fixes = ol.of_type(GnssFix)
    tr = ol.truth.at(np.array([f.t_meas for f in fixes]))
    err = np.array([np.hypot(*earth.geodetic_difference_ned(f.lat, f.lon, f.height, a, b, c)[:2])
                    for f, a, b, c in zip(fixes, tr.ant_lat, tr.ant_lon, tr.ant_h)])
    assert np.sum(err > 0.5) == 1 and np.max(err) == pytest.approx(1.0, abs=0.1)


def test_every_named_scenario_simulates_and_bad_names_fail():
    for name in SCENARIOS:
        cfg = scenario(name, seed=1, duration=40.0)
        run = simulate(cfg)
        assert len(run.of_type(ImuSample)) >= 39 * cfg.imu_rate
    with pytest.raises(ValueError, match="unknown scenario"):
        scenario("nope")
    with pytest.raises(ValueError, match="unknown scenario field"):
        scenario("paper", colour="red")
    with pytest.raises(ValueError, match="too short"):
        simulate(scenario("paper", pass_length=10.0))
    with pytest.raises(ValueError, match="the run has passes 0..0"):
        simulate(scenario("outage", passes=1))
    with pytest.raises(ValueError, match="beyond the run"):
        simulate(scenario("paper", passes=1, outages=(((0, 1.5), 5.0),)))


def test_northern_hemisphere_field():
    from canav.sim.trajectory import FieldConfig
    cfg = scenario("short", seed=1, field_config=FieldConfig(lat0=math.radians(52.0), lon0=math.radians(-1.0)))
    run = simulate(cfg)
    assert run.truth.cp_lat[0] == pytest.approx(math.radians(52.0))
    # at rest the gyro measures the local Earth rate (ideal sensor check of w_ib)
    w = run.truth.w_ib[0]
    assert np.linalg.norm(w) == pytest.approx(earth.OMEGA_IE, rel=1e-9)


def test_save_npz_and_candump(tmp_path, paper):
    from canav.sim.runfile import load_samples, load_truth, save_npz, write_candump
    run = simulate(scenario("short", seed=3, duration=20.0, wheel_speed=True))
    p = tmp_path / "run.npz"
    save_npz(run, p)
    back = load_samples(p)
    assert len(back) == len(run.samples)
    for a, b in zip(back[:50], run.samples[:50]):
        assert type(a) is type(b) and a.t == b.t
    np.testing.assert_array_equal(load_truth(p).cp_lat, run.truth.cp_lat)
    log = tmp_path / "run.log"
    n = write_candump(run, log)
    lines = log.read_text().splitlines()
    assert len(lines) == n
    # every IMU sample gives ARI + ACCS, every fix 129025 + 129029 (fast packet), speed 65096
    from canav.bus import j1939
    pgns = [j1939.pgn_of(int(line.split()[2].split("#")[0], 16)) for line in lines]
    n_imu = len(run.of_type(ImuSample))
    assert pgns.count(61482) == n_imu and pgns.count(61485) == n_imu
    assert pgns.count(129025) == len(run.of_type(GnssFix))
    assert pgns.count(65096) == len(run.of_type(SpeedSample))
