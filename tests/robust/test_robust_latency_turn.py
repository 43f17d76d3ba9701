"""The latency is estimated in turns only (a consider state on the straights,
docs/derivations/noise-latency-mount.md): the turn is read from the INS heading's
change over NavConfig.latency_turn_window, not from the momentary mean gyro rate.
On a vibrating IMU that mean rate crossed latency_turn_rate on the straights and
let their along-track offset into the latency (a foreign-identifier run took the
estimate to 120 ms for a true 39 ms on its first straight). The navigator never
sees the truth; the truth here is the simulator's."""

import dataclasses
import math

import numpy as np
from robust_helpers import nav_config, replace_imu, sim

from canav.nav.navigator import Navigator
from canav.nav.state import Z

VIBRATION = math.radians(3.0)       # rad/s, white on the yaw gyro, per 100 Hz sample


def test_turn_is_read_from_the_heading_not_the_momentary_rate():
    run = sim("short", duration=110.0, imu_rate=100.0)
    rng = np.random.default_rng(7)

    def shaken(s):
        g = np.array(s.gyro, dtype=float)
        g[Z] += VIBRATION * rng.standard_normal()
        return dataclasses.replace(s, gyro=g)

    cfg = nav_config(run, latency_state=True)
    nav = Navigator(cfg)
    truth = run.truth
    straight, turn = [], []         # (turn_rate read, mean gyro rate, true heading rate)
    w = cfg.latency_turn_window
    for s in replace_imu(run, shaken):
        nav.feed(s)
        if nav.ins is None or not hasattr(s, "gyro") or s.t < truth.t[0] + w + 35.0:
            continue
        yaw = truth.at(np.array([s.t - w, s.t])).yaw
        true_rate = math.remainder(float(yaw[1] - yaw[0]), 2 * math.pi) / w
        got = (nav.aiding.turn_rate(s.t), float(nav.aiding.mean_rate()[Z]), true_rate)
        speed = float(np.hypot(*truth.at(np.array([s.t])).vel_ned[0, :2]))
        if speed > 1.0 and abs(true_rate) < math.radians(0.5):
            straight.append(got)
        elif abs(true_rate) > math.radians(8.0):
            turn.append(got)
    straight, turn = np.array(straight), np.array(turn)
    assert len(straight) > 1000 and len(turn) > 100
    # the momentary mean rate of the shaken gyro crosses the threshold on the straight ...
    assert np.sum(np.abs(straight[:, 1]) >= cfg.latency_turn_rate) >= 5
    # ... the heading's change over the window never does
    assert np.max(np.abs(straight[:, 0])) < cfg.latency_turn_rate
    # in the turns (faster than 8 deg/s) it reads the true heading rate and passes it
    assert np.all(np.abs(turn[:, 0]) >= cfg.latency_turn_rate)
    assert np.max(np.abs(turn[:, 0] - turn[:, 2])) < math.radians(2.0)
