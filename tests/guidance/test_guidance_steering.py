"""Controllers on a simple kinematic model, and the steering-intended logic."""

import math

import numpy as np
import pytest

from canav.guidance.guidance import Guidance, GuidanceConfig, MachineStatus
from canav.guidance.lines import ABLine, CurveLine, PivotLine
from canav.guidance.solution import Disengage
from canav.guidance.steering import ControllerConfig, PathController
from canav.nav.solution import NavFlag, NavState
from guidance_geo import NAV_LAT0, NAV_LON0, bearing_point, enu_point, nav_at

D = math.radians


def run_rear_axle(ctrl, path_curvature, e0, psi0, v, dist, dt=0.002, tau=0.0, kappa_max=0.25,
                  steer_rate=None, delay=0.0, cmd_dt=None, wheelbase=2.8, measured=False):
    """Rear-axle kinematic model in the path's Frenet frame with constant
    path curvature; first-order steering lag tau, optional steering-rate
    limit [rad/s], command period and transport delay. Returns (s, e)."""
    e, psi, delta = e0, psi0, 0.0
    s, t, t_next, cmd = 0.0, 0.0, 0.0, 0.0
    queue, out_s, out_e = [], [], []
    kp = path_curvature
    dmax = math.atan(wheelbase * kappa_max)
    while s < dist:
        if cmd_dt is None or t >= t_next - 1e-9:
            kv = math.tan(delta) / wheelbase if measured else None
            queue.append((t + delay, ctrl.curvature(e, psi, kp, v, kv)))
            t_next += cmd_dt or 0.0
        while queue and queue[0][0] <= t + 1e-9:
            cmd = queue.pop(0)[1]
        target = max(-dmax, min(dmax, math.atan(wheelbase * cmd)))
        rate = (target - delta) / tau if tau > 0 else (target - delta) / dt
        if steer_rate is not None:
            rate = max(-steer_rate, min(steer_rate, rate))
        delta += rate * dt
        kap = math.tan(delta) / wheelbase
        ds = v * dt
        e += math.sin(psi) * ds
        psi += (kap - kp * math.cos(psi) / (1 - kp * e)) * ds
        s += ds
        t += dt
        out_s.append(s)
        out_e.append(e)
    return np.array(out_s), np.array(out_e)


def acquisition(s, e):
    """Distance after which |e| stays below 10 cm, and the overshoot."""
    outside = np.nonzero(np.abs(e) >= 0.10)[0]
    if not len(outside):
        settled = 0.0
    else:
        settled = s[outside[-1] + 1] if outside[-1] + 1 < len(s) else math.inf
    return settled, max(0.0, float(np.max(-np.sign(e[0]) * e)))


@pytest.mark.parametrize("kind", ["lookahead", "pure_pursuit"])
@pytest.mark.parametrize("v", [2.0, 4.0])
def test_controller_acquires_a_straight_line(kind, v):
    ctrl = PathController(ControllerConfig(kind=kind))
    s, e = run_rear_axle(ctrl, 0.0, 2.0, 0.0, v, 40.0, tau=0.15)
    assert abs(e[-1]) < 0.01
    settled, overshoot = acquisition(s, e)
    assert settled < 15.0
    assert overshoot < (0.10 if kind == "lookahead" else 0.25)
    # starting on the other side converges the same way (mirror)
    s2, e2 = run_rear_axle(ctrl, 0.0, -2.0, 0.0, v, 40.0, tau=0.15)
    np.testing.assert_allclose(e2, -e, atol=1e-9)


@pytest.mark.parametrize("v", [2.0, 3.0, 4.0])
def test_latency_prediction_with_a_slow_rate_limited_actuator(v):
    """10 Hz commands, 0.1 s delay, 0.2 s lag, 35 deg/s steering rate: with
    the measured curvature the 2 m offset is acquired within 15 m and
    < 10 cm overshoot; without the prediction it overshoots more."""
    kw = dict(tau=0.2, steer_rate=math.radians(35.0), delay=0.1, cmd_dt=0.1)
    ctrl = PathController()
    s, e = run_rear_axle(ctrl, 0.0, 2.0, 0.0, v, 50.0, measured=True, **kw)
    settled, overshoot = acquisition(s, e)
    assert settled < 15.0 and overshoot < 0.10
    assert abs(e[-1]) < 0.01
    s0, e0 = run_rear_axle(PathController(ControllerConfig(latency=0.0)), 0.0, 2.0, 0.0, v, 50.0, **kw)
    assert acquisition(s0, e0)[1] > overshoot


def test_prediction_is_exact_on_an_arc():
    ctrl = PathController(ControllerConfig(latency=0.5))
    # straight path, vehicle on the line heading along it but turning at 0.1 1/m, 2 m/s:
    # after 1 m of arc: heading 0.1 rad, offset 1 - cos... = R(1 - cos(0.1))
    e, psi = ctrl.predict(0.0, 0.0, 0.0, 2.0, 0.1)
    assert psi == pytest.approx(0.1)
    assert e == pytest.approx(10.0 * (1 - math.cos(0.1)), rel=1e-3)


@pytest.mark.parametrize("kind", ["lookahead", "pure_pursuit"])
def test_controller_tracks_a_circle(kind):
    ctrl = PathController(ControllerConfig(kind=kind))
    for kp in (1 / 30.0, -1 / 30.0):
        s, e = run_rear_axle(ctrl, kp, 0.5, D(5.0), 3.0, 80.0)
        assert abs(e[-1]) < 0.01


def test_lookahead_grows_with_speed():
    ctrl = PathController(ControllerConfig(lookahead_base=2.0, lookahead_time=0.5, lookahead_max=6.0))
    assert ctrl.lookahead(1.0) < ctrl.lookahead(4.0) < ctrl.lookahead(20.0) == 6.0


def test_command_signs():
    ctrl = PathController()
    assert ctrl.curvature(0.3, 0.0, 0.0, 3.0) < 0     # right of the line: turn left
    assert ctrl.curvature(-0.3, 0.0, 0.0, 3.0) > 0
    assert ctrl.curvature(0.0, D(5), 0.0, 3.0) < 0    # pointing right: turn left
    assert ctrl.curvature(0.0, 0.0, 0.02, 3.0) == pytest.approx(0.02)  # feed-forward on a curve
    assert ctrl.curvature(50.0, D(80), 0.0, 3.0) == -ctrl.cfg.curvature_max


# ---------------------------------------------------------------------------
# steering-intended logic on hand-made navigation solutions

LAT0, LON0 = NAV_LAT0, NAV_LON0


def make_guidance(**cfg):
    g = Guidance(GuidanceConfig(**cfg), np.zeros(3))
    g.set_line(ABLine(enu_point(LAT0, LON0, 0, 0), enu_point(LAT0, LON0, 0, 200), extend=False))
    return g


def test_steering_intended_when_everything_holds():
    g = make_guidance()
    assert g.update(nav_at(0.2, 50)).disengage == Disengage.NOT_ENGAGED
    g.engage(True)
    out = g.update(nav_at(0.2, 50, t=0.1))
    assert out.steer_intended and out.disengage == Disengage.NONE
    assert out.xte == pytest.approx(0.2, abs=1e-3)
    assert out.xte_std == pytest.approx(0.01, rel=1e-3)
    assert out.curvature_cmd < 0


def test_no_line():
    g = Guidance(GuidanceConfig(), np.zeros(3))
    g.engage(True)
    out = g.update(nav_at(0, 0))
    assert out.disengage == Disengage.NO_LINE and not out.steer_intended and out.curvature_cmd == 0.0


@pytest.mark.parametrize("sol_kw,cfg,reason,latched", [
    ({"state": NavState.INVALID}, {}, Disengage.NAV_INVALID, True),
    ({"state": NavState.HEADING_PENDING}, {}, Disengage.NAV_INVALID, True),
    ({"state": NavState.COASTING, "coast_time": 3.0, "gnss_age": 3.0}, {"coast_limit": 2.0},
     Disengage.GNSS_LOST, True),
    ({"flags": NavFlag.COAST_LIMIT}, {}, Disengage.GNSS_LOST, True),
    ({"pos_cov_ned": np.diag([0.2, 0.2, 0.2]) ** 2}, {"max_xte_std": 0.1}, Disengage.NAV_DEGRADED, True),
    ({"euler_std": np.array([0.0, 0.0, D(5.0)])}, {}, Disengage.NAV_DEGRADED, True),
    ({"flags": NavFlag.REVERSE}, {}, Disengage.REVERSING, False),
    ({"vel_ned": np.array([0.2, 0.0, 0.0])}, {"speed_min": 0.5}, Disengage.SPEED_LOW, False),
    ({"vel_ned": np.array([9.0, 0.0, 0.0])}, {"speed_max": 8.0}, Disengage.SPEED_HIGH, False),
])
def test_each_disengage_reason(sol_kw, cfg, reason, latched):
    g = make_guidance(**cfg)
    g.engage(True)
    assert g.update(nav_at(0.1, 50, t=0.0)).steer_intended
    out = g.update(nav_at(0.1, 50, t=0.1, **sol_kw))
    assert out.disengage == reason
    assert not out.steer_intended and out.curvature_cmd == 0.0
    back = g.update(nav_at(0.1, 50, t=0.2))
    if latched:   # a fault drops the engagement: the operator has to engage again
        assert back.disengage == Disengage.NOT_ENGAGED and g.last_fault == reason
        g.engage(True)
        assert g.update(nav_at(0.1, 50, t=0.3)).steer_intended
    else:         # speed window and reversing only pause
        assert back.steer_intended


def test_coasting_within_the_limit_keeps_steering():
    g = make_guidance(coast_limit=2.0)
    g.engage(True)
    out = g.update(nav_at(0.1, 50, state=NavState.COASTING, coast_time=1.5, gnss_age=1.5))
    assert out.steer_intended


def test_end_of_a_bounded_line():
    g = make_guidance(end_margin=1.0)
    g.engage(True)
    assert g.update(nav_at(0.0, 200.5)).steer_intended
    out = g.update(nav_at(0.0, 201.5, t=0.1))
    assert out.disengage == Disengage.END_OF_LINE
    assert out.distance_to_end == pytest.approx(-1.5, abs=1e-3)


def test_machine_status_lockout_readiness_and_timeout():
    g = make_guidance(machine_status_timeout=0.5)
    g.engage(True)
    assert g.update(nav_at(0.1, 50, t=0.0)).disengage == Disengage.STEERING_FAULT   # none received
    g.engage(True)
    g.on_machine_status({"t": 0.05, "estimated_curvature": 0.0, "lockout": False, "ready": True})
    assert g.update(nav_at(0.1, 50, t=0.1)).steer_intended
    g.on_machine_status(MachineStatus(t=0.15, lockout=True))
    assert g.update(nav_at(0.1, 50, t=0.2)).disengage == Disengage.STEERING_FAULT
    g.engage(True)
    g.on_machine_status(MachineStatus(t=0.25, ready=False))
    assert g.update(nav_at(0.1, 50, t=0.3)).disengage == Disengage.STEERING_FAULT
    g.engage(True)
    g.on_machine_status(MachineStatus(t=0.35))
    assert g.update(nav_at(0.1, 50, t=0.4)).steer_intended
    assert g.update(nav_at(0.1, 50, t=1.0)).disengage == Disengage.STEERING_FAULT   # stale


def test_driving_against_the_line_steers_the_right_way():
    g = make_guidance()
    g.engage(True)
    out = g.update(nav_at(0.3, 100, yaw_deg=180.0))
    assert out.reverse and out.xte == pytest.approx(-0.3, abs=1e-3)
    assert out.curvature_cmd > 0    # left of the line heading south: turn right


def test_lever_arm_moves_the_control_point():
    # control point 2 m behind and 1 m left of the IMU, heading east, level
    g = Guidance(GuidanceConfig(), np.array([-2.0, -1.0, 1.5]))
    g.set_line(ABLine(enu_point(LAT0, LON0, 0, 0), enu_point(LAT0, LON0, 200, 0)))
    out = g.update(nav_at(50, 0.0, yaw_deg=90.0))
    assert out.xte == pytest.approx(-1.0, abs=1e-3)   # left of an eastward line
    assert out.along_track == pytest.approx(48.0, abs=1e-3)


def test_roll_compensation_versus_antenna_projection():
    """On a 5 deg side slope the compensated control point is exact; the
    antenna projection is off by h sin(roll) (analytic)."""
    l_ant = np.array([0.5, 0.0, -3.0])      # antenna 3 m above the IMU
    l_cp = np.array([-1.0, 0.0, 0.3])       # rear axle on the ground
    roll = D(5.0)
    # IMU position such that the true control point is on the line (east = 0)
    from canav.nav.attitude import euler_to_dcm
    c = euler_to_dcm(roll, 0.0, 0.0)
    imu_ned = -c @ l_cp + np.array([50.0, 0.0, 0.0])
    lat, lon, h = enu_point(LAT0, LON0, imu_ned[1], imu_ned[0], -imu_ned[2])
    sol = nav_at(0, 0, yaw_deg=0.0)
    sol.lat, sol.lon, sol.height, sol.roll = lat, lon, h, roll
    line = ABLine(enu_point(LAT0, LON0, 0, 0), enu_point(LAT0, LON0, 0, 200))
    g1 = Guidance(GuidanceConfig(), l_cp)
    g1.set_line(line)
    assert g1.update(sol).xte == pytest.approx(0.0, abs=1e-3)
    g2 = Guidance(GuidanceConfig(terrain_compensation=False, antenna_lever_from_imu=tuple(l_ant)), l_cp)
    g2.set_line(line)
    # roll right side down moves the antenna (above) to the right by (3.3) sin(roll)
    assert g2.update(sol).xte == pytest.approx((3.0 + 0.3) * math.sin(roll), abs=2e-3)


def test_curve_and_pivot_lines_in_guidance():
    g = Guidance(GuidanceConfig(swath_width=6.0), np.zeros(3))
    g.set_line(PivotLine(enu_point(LAT0, LON0, 0, 0), 100.0))
    g.engage(True)
    lat, lon, h = bearing_point(LAT0, LON0, 90.0, 100.5)
    sol = nav_at(0, 0, yaw_deg=180.0)
    sol.lat, sol.lon = lat, lon
    out = g.update(sol)
    assert out.xte == pytest.approx(-0.5, abs=1e-3) and out.steer_intended
    assert out.curvature_cmd > 0
    pts = [enu_point(LAT0, LON0, e, 0.01 * e * e) for e in range(0, 60, 2)]
    g.set_line(CurveLine(pts))
    sol = nav_at(10.0, 1.0 + 0.3, yaw_deg=90.0 - math.degrees(math.atan(0.2)))
    out = g.update(sol)
    assert out.xte == pytest.approx(-0.3 * math.cos(math.atan(0.2)), abs=0.01)


def test_machine_status_from_the_bus_decoder_type():
    from canav.bus.inputs import MachineStatus as BusMachineStatus
    g = make_guidance()
    g.engage(True)
    g.on_machine_status(BusMachineStatus(t=0.0, estimated_curvature=0.01, lockout=None, ready=None,
                                         exit_code=None, remote_engage=None))
    assert g.update(nav_at(0.1, 50, t=0.05)).steer_intended      # n/a fields do not block
    g.on_machine_status(BusMachineStatus(t=0.1, estimated_curvature=0.0, lockout=True, ready=True,
                                         exit_code=3, remote_engage=None))
    assert g.update(nav_at(0.1, 50, t=0.15)).disengage == Disengage.STEERING_FAULT
    with pytest.raises(ValueError):
        g.on_machine_status({"lockout": False})


def test_xte_std_propagates_attitude_through_the_lever_arm():
    """Control point 1.5 m below the IMU, heading north: the roll sigma adds
    (1.5 m * sigma_roll)^2 to the east (= cross-track) variance; a lever arm
    along the body x axis adds the yaw sigma instead."""
    line = ABLine(enu_point(LAT0, LON0, 0, 0), enu_point(LAT0, LON0, 0, 200))
    g = Guidance(GuidanceConfig(), np.array([0.0, 0.0, 1.5]))
    g.set_line(line)
    out = g.update(nav_at(0.0, 50.0))
    assert out.xte_std == pytest.approx(math.hypot(0.01, 1.5 * D(0.1)), rel=1e-6)
    g = Guidance(GuidanceConfig(), np.array([-3.0, 0.0, 0.0]))
    g.set_line(line)
    out = g.update(nav_at(0.0, 50.0))
    assert out.xte_std == pytest.approx(math.hypot(0.01, 3.0 * D(0.3)), rel=1e-6)
