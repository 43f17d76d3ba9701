"""The accelerometer bias is held, per axis, while a vibration tone is loose.

Tractor seed 8 of the mismatched world draws an engine whose second harmonic shows
at 0.51 Hz on every axis of its 100 Hz IMU. In each headland turn the engine's load
changes, the harmonic sweeps and the canceller (canav.nav.vibration_tone) stops
subtracting it until it has found it again: the tone is loose. Meanwhile the tone
swings the attitude; the updates read the swing, and the attitude it leaves behind
when the subtraction starts again, partly as accelerometer and gyro bias, and on a
straight nothing takes a wrong lateral bias out again (it is one with the roll).
Judged against the simulator's truth and against the same run without the rule
(NavConfig.tone_hold); docs/derivations/noise-latency-mount.md, "A loose tone is no
bias"."""

import functools
import math

import numpy as np

import pytest

from canav.nav.config import NavConfig
from canav.nav.navigator import Navigator
from canav.nav.state import X, Y, Z
from canav.samples import ImuSample
from canav.sim.scenario import simulate


@functools.lru_cache(maxsize=1)
def _run():
    from canav.eval.realworld import _scenario
    return simulate(_scenario("tractor", 8, True))


@functools.lru_cache(maxsize=2)
def _navigate(hold: bool):
    """(t, accelerometer bias estimate, tone loose on gyro x or accelerometer y, the
    lateral bias's hold_until) at every IMU solution."""
    from canav.eval.realworld import operator_config
    run = _run()
    cfg = operator_config(run, {"tone_hold": hold}).nav_config
    nav = Navigator(cfg)
    out = []
    for s in run.samples:
        sol = nav.feed(s)
        if sol is not None and isinstance(s, ImuSample) and nav.ins is not None:
            tc = nav.front.tone
            # the channels whose swing reads as the lateral bias: gyro x (roll), accelerometer y
            loose = tc is not None and (tc.loose_channels[0] or tc.loose_channels[4])
            out.append((sol.t, np.array(nav.corrections.accel_bias), loose, nav.aiding.tone_hold_until[Y]))
    t = np.array([o[0] for o in out])
    return t, np.array([o[1] for o in out]), np.array([o[2] for o in out]), np.array([o[3] for o in out]), cfg


def _held_runs(t, loose, after):
    """[start, end) of each run of solutions the rule holds: from a loose tone's
    start to `after` s past the end of the last loose one (worked out from the
    canceller's state alone)."""
    runs, start, last = [], None, -math.inf
    for i in range(len(t)):
        if loose[i]:
            last = t[i]
            if start is None:
                start = t[i]
        elif start is not None and t[i] >= last + after:
            runs.append((start, t[i]))
            start = None
    if start is not None:
        runs.append((start, math.inf))
    return runs


def test_accelerometer_bias_is_held_while_the_tone_is_loose():
    t, b, loose, until, cfg = _navigate(True)
    runs = _held_runs(t, loose, cfg.tone_hold_after)
    assert len(runs) >= 2, "the run shows no loose tone: the world changed"
    held_moves = []
    for a, e in runs:
        w = (t >= a) & (t < e)
        # the navigator holds exactly there (one IMU interval of slack at each end)
        assert np.all(t[w][1:] < until[w][1:])
        held_moves.append(np.max(np.abs(b[w, Y] - b[w, Y][0])))
    # the lateral estimate stays: the mount residual's yaw feedback turns the bias
    # vector a little (x's share into y; without the hold the same runs move it by
    # up to 5e-3, the next test)
    assert max(held_moves) < 5e-4
    # between the runs the rule lets go, and the estimate moves again, by more
    # than anything it did while held
    free_moves = []
    for (_, e), (a_next, _) in zip(runs, runs[1:] + [(math.inf, None)]):
        w = (t >= e) & (t < a_next)
        assert np.all(t[w] >= until[w] - 0.02)
        if w.sum() > 10:
            free_moves.append(np.max(np.abs(b[w, Y] - b[w, Y][0])))
    assert free_moves and max(free_moves) > 2.0 * max(held_moves)


def test_without_the_hold_the_loose_tone_moves_the_bias():
    """The same runs in the navigator without the rule: the lateral bias is kicked
    there (what the hold keeps out)."""
    t, b, loose, until, cfg = _navigate(False)
    assert np.all(~np.isfinite(until))
    kicks = [np.max(np.abs(b[(t >= a) & (t < e), Y] - b[(t >= a) & (t < e), Y][0]))
             for a, e in _held_runs(t, loose, cfg.tone_hold_after)]
    assert max(kicks) > 3e-3


def test_the_hold_leaves_the_lateral_bias_nearer_the_truth():
    """Judged against the simulator's drawn bias, at the end of the run."""
    run = _run()
    true_y = float(run.imu_errors.accel_bias[Y])
    e_hold = abs(_navigate(True)[1][-1, Y] - true_y)
    e_free = abs(_navigate(False)[1][-1, Y] - true_y)
    assert e_hold < e_free


@pytest.mark.parametrize("channel, axes", [
    (0, (Y,)),        # gyro x: the swung roll reads as lateral bias
    (1, (X,)),        # gyro y: the swung pitch reads as forward bias
    (2, ()),          # gyro z: a swung heading is no specific force
    (3, (X,)), (4, (Y,)), (5, (Z,)),
])
def test_each_loose_channel_holds_the_axis_it_reads_as(channel, axes):
    nav = Navigator(NavConfig())
    ai, L = nav.aiding, nav.layout
    loose = tuple(i == channel for i in range(6))
    ai.tone_loose(100.0, loose)
    held = ai._consider(150.0) or []
    assert sorted(held) == sorted(L.comp("accel_bias", k) for k in axes)
    ai.tone_loose(160.0, (False,) * 6)            # no longer loose: held tone_hold_after more
    after = nav.cfg.tone_hold_after
    assert (ai._consider(160.0 + after - 0.01) or []) == held
    assert ai._consider(160.0 + after + 0.01) is None
