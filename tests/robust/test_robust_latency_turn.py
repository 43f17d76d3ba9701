"""The latency is estimated in turns only (a consider state on the straights,
docs/derivations/noise-latency-mount.md). A turn is a turn of the velocity: the
INS heading's change over the window, confirmed by the GNSS velocity's course
(canav.nav.course_turn) wherever the speed lets the course be read. On a
vibrating IMU the INS heading swings: the yaw gyro's engine harmonic, aliased to
a fraction of a hertz, moved the heading's change over the 1 s window past
3 deg/s on a 2.4 deg/s road turn, and the turn's cross-track noise went into the
latency (road seed 10 of `canav evaluate-real`: the estimate jumped from 20 to
-50 ms for a true 35 ms, and good fixes were rejected for 1.23 s). The navigator
never sees the truth; the truth here is the simulator's."""

import dataclasses
import math

import numpy as np
from robust_helpers import nav_config, replace_imu, sim

from canav.nav.navigator import Navigator
from canav.nav.state import Z

TONE = math.radians(10.0)    # rad/s, amplitude of the yaw gyro's aliased tone
TONE_HZ = 0.3                # Hz


def rates_read(run, tone: float = TONE):
    """(turn rate read, INS heading's rate, true rate, true speed) on the straights
    and in the turns (faster than 8 deg/s), the yaw gyro shaken by a tone of
    amplitude `tone` and 3 deg/s of white noise per sample."""
    rng = np.random.default_rng(7)

    def shaken(s):
        g = np.array(s.gyro, dtype=float)
        g[Z] += tone * math.sin(2.0 * math.pi * TONE_HZ * s.t) + math.radians(3.0) * rng.standard_normal()
        return dataclasses.replace(s, gyro=g)

    cfg = nav_config(run, latency_state=True)
    nav = Navigator(cfg)
    truth = run.truth
    w = cfg.latency_turn_window
    ts, yaws = [], []
    straight, turn = [], []
    for s in replace_imu(run, shaken):
        sol = nav.feed(s)
        if nav.ins is None or sol is None:
            continue
        ts.append(s.t)
        yaws.append(sol.yaw)
        if s.t < ts[0] + w + 5.0:
            continue
        k = int(np.searchsorted(ts, s.t - w))
        ins_rate = math.remainder(sol.yaw - yaws[k], 2 * math.pi) / (s.t - ts[k])
        yaw = truth.at(np.array([s.t - w, s.t])).yaw
        true_rate = math.remainder(float(yaw[1] - yaw[0]), 2 * math.pi) / w
        speed = float(np.hypot(*truth.at(np.array([s.t - w, s.t])).vel_ned[:, :2].T).min())
        got = (nav.aiding.turn_rate(s.t), ins_rate, true_rate, speed)
        if abs(true_rate) < math.radians(0.5):
            straight.append(got)
        elif abs(true_rate) > math.radians(8.0):
            turn.append(got)
    return cfg, np.array(straight), np.array(turn)


def test_a_swinging_ins_heading_is_no_turn_where_the_course_says_straight():
    run = sim("road", seed=1, world=None, duration=150.0, outages=())
    cfg, straight, turn = rates_read(run)
    straight, turn = straight[straight[:, 3] > 2.0], turn[turn[:, 3] > 2.0]
    assert len(straight) > 2000 and len(turn) > 300
    # the INS heading of the shaken gyro turns faster than the threshold on the straights ...
    assert np.sum(np.abs(straight[:, 1]) >= cfg.latency_turn_rate) >= 100
    # ... the rate read never does: the fixes' course does not swing with it
    assert np.max(np.abs(straight[:, 0])) < cfg.latency_turn_rate
    # in the turns (faster than 8 deg/s) it passes the threshold (the rate is a switch:
    # the smaller witness, read over a pair of fixes, lags the true rate at the ramps)
    assert np.mean(np.abs(turn[:, 0]) >= cfg.latency_turn_rate) >= 0.95


def test_slow_headland_turns_are_read_from_the_ins_heading():
    # the paper field's headland turns are at 0.7 m/s, below the course's 1.5 m/s:
    # the INS heading's change over the window reads them, and the yaw gyro's white
    # noise (3 deg/s per 100 Hz sample) averages out over it, on the straights too
    run = sim("short", duration=110.0, imu_rate=100.0)
    cfg, straight, slow_turn = rates_read(run, tone=0.0)
    straight = straight[straight[:, 3] > 1.0]
    assert len(straight) > 1000 and len(slow_turn) > 100
    assert np.max(np.abs(straight[:, 0])) < cfg.latency_turn_rate
    assert np.all(np.abs(slow_turn[:, 0]) >= cfg.latency_turn_rate)
    assert np.max(np.abs(slow_turn[:, 0] - slow_turn[:, 2])) < math.radians(2.0)
