"""The vibration-tone canceller (canav.nav.vibration_tone) on synthetic IMU
samples whose tone is known: an engine harmonic at 100.217 Hz sampled at a
nominal 100 Hz by a clock whose interval jitters (the alias's phase wanders
by radians within a second, the harmonic's does not in the sample times), on
top of a vehicle's own motion (turns, gravity, terrain) and white noise.

Judged against the injected tone: what is left of it in the output's low band
(block means, 0.05-2 Hz), that the motion passes unchanged where no tone is,
and that a tone that moves away (the engine's load changes) stops being
subtracted within seconds."""

import math

import numpy as np
import pytest

from canav.nav.vibration_tone import ToneCanceller, ToneConfig

DEG = math.pi / 180.0
F_TONE = 100.2173


def clock(rng, n, jitter=0.05, rate=100.0):
    """Sample times whose intervals are (1 + U(-j, j)) / rate (the jitter accumulates)."""
    return 10.0 + np.cumsum((1.0 + jitter * (2.0 * rng.random(n) - 1.0)) / rate)


def motion(t):
    """(n, 6) a vehicle's own signal: a 25 deg/s turn of 6 s every 40 s on the yaw
    gyro, slow roll and pitch rates from the terrain, gravity on the vertical
    accelerometer with the terrain's tilt and the turn's lateral acceleration."""
    ph = np.mod(t, 40.0)
    yaw = np.clip(np.minimum(ph - 20.0, 26.0 - ph), 0.0, 1.0) * 25.0 * DEG
    out = np.zeros((len(t), 6))
    out[:, 0] = 0.5 * DEG * np.sin(2 * math.pi * t / 7.3)
    out[:, 1] = 0.4 * DEG * np.cos(2 * math.pi * t / 11.1)
    out[:, 2] = yaw
    out[:, 3] = 0.2 * np.sin(2 * math.pi * t / 13.0)
    out[:, 4] = 3.0 * yaw + 9.81 * 0.02 * np.sin(2 * math.pi * t / 9.0)
    out[:, 5] = -9.81 + 0.1 * np.sin(2 * math.pi * t / 5.0)
    return out


def tone(t, amp, phase, f=F_TONE):
    """(n, 6) the harmonic at the sample times: amp_i cos(2 pi f t + phase_i)."""
    return amp[None, :] * np.cos(2 * math.pi * f * t[:, None] + phase[None, :])


AMP = np.array([2.0 * DEG, 1.5 * DEG, 2.0 * DEG, 0.3, 0.2, 0.15])
NOISE = np.array([0.3 * DEG] * 3 + [0.03] * 3)


def run(t, y, cfg=None):
    tc = ToneCanceller(cfg or ToneConfig())
    out = np.empty_like(y)
    active = np.zeros((len(t), 6), bool)
    for i in range(len(t)):
        g, a = tc.apply(float(t[i]), tuple(y[i, :3].tolist()), tuple(y[i, 3:].tolist()), True)
        out[i, :3], out[i, 3:] = g, a
        active[i] = tc.active
    return out, active, tc


def low_band(t, x):
    """Block means over 0.1 s, 0.05-2 Hz (what the filter integrates)."""
    k = np.floor(t / 0.1).astype(int)
    k -= k[0]
    n = np.bincount(k)
    b = np.column_stack([np.bincount(k, x[:, j]) for j in range(x.shape[1])]) / np.maximum(n, 1)[:, None]
    F = np.fft.rfft(b - b.mean(axis=0), axis=0)
    f = np.fft.rfftfreq(len(b), 0.1)
    F[(f < 0.05) | (f > 2.0)] = 0.0
    return np.fft.irfft(F, len(b), axis=0)


def test_tone_in_a_jittering_clock_is_found_and_subtracted():
    rng = np.random.default_rng(3)
    t = clock(rng, 9000)                               # 90 s
    phase = rng.uniform(0, 2 * math.pi, 6)
    tn = tone(t, AMP, phase)
    clean = motion(t) + NOISE * rng.standard_normal((len(t), 6))
    out, active, tc = run(t, clean + tn)
    assert tc.tone is not None and abs(tc.tone.f - F_TONE) < 0.003
    # after the first window and its validation, every channel is cleaned
    late = t > t[0] + 35.0
    assert active[late].mean(axis=0).min() > 0.9
    lb_in = low_band(t, tn)
    lb_left = low_band(t, out - clean)
    tb = np.arange(len(lb_in)) * 0.1 + t[0]
    m = tb > t[0] + 35.0
    ratio = np.sqrt(np.mean(lb_left[m] ** 2, axis=0) / np.mean(lb_in[m] ** 2, axis=0))
    # what is left of the alias in the low band, per channel (the turns at 60
    # and 100 s included: the harmonic does not move with them here)
    assert np.all(ratio < 0.25), ratio


def test_no_tone_passes_every_sample_unchanged():
    rng = np.random.default_rng(4)
    t = clock(rng, 9000)
    y = motion(t) + NOISE * rng.standard_normal((len(t), 6))
    # a slalom at 0.4 Hz on the yaw and lateral channels: the vehicle's own
    # periodic motion is no tone in the heterodyned samples
    y[:, 2] += 5.0 * DEG * np.sin(2 * math.pi * 0.4 * t)
    y[:, 4] += 0.3 * np.sin(2 * math.pi * 0.4 * t)
    out, active, _ = run(t, y)
    assert not active.any()
    assert np.array_equal(out, y)


def test_steady_clock_alias_is_left_to_the_opt_in_raw_search():
    """With a steady clock the alias is a clean line in the samples themselves,
    like a vehicle's own periodic motion: the default heterodyned search leaves
    it alone; multiples (0,) (documented opt-in) finds it."""
    rng = np.random.default_rng(5)
    t = clock(rng, 9000, jitter=0.0)
    f = 100.45                                        # alias 0.45 Hz
    phase = rng.uniform(0, 2 * math.pi, 6)
    tn = tone(t, AMP, phase, f)
    clean = 0.2 * motion(t) + NOISE * rng.standard_normal((len(t), 6))
    clean[:, 5] += 9.81 * 0.8
    out, active, _ = run(t, clean + tn)
    assert not active.any()
    out0, active0, tc0 = run(t, clean + tn, ToneConfig(multiples=(0,)))
    assert abs(tc0.tone.f - 0.45) < 0.003
    lb_in = low_band(t, tn)
    lb_left = low_band(t, out0 - clean)
    m = np.arange(len(lb_in)) * 0.1 > 35.0
    assert np.all(np.sqrt(np.mean(lb_left[m] ** 2, axis=0) / np.mean(lb_in[m] ** 2, axis=0)) < 0.3)


def test_a_tone_that_moves_away_stops_being_subtracted():
    rng = np.random.default_rng(6)
    t = clock(rng, 8000)
    phase = rng.uniform(0, 2 * math.pi, 6)
    t_move = t[0] + 50.0
    # the engine's load drops: the harmonic sweeps from 100.217 Hz to 96 Hz over 2 s
    f_inst = np.where(t < t_move, F_TONE, F_TONE - np.minimum((t - t_move) / 2.0, 1.0) * 4.2)
    ph = 2 * math.pi * np.cumsum(np.r_[0.0, np.diff(t)] * f_inst) + 2 * math.pi * F_TONE * t[0]
    tn = AMP[None, :] * np.cos(ph[:, None] + phase[None, :])
    clean = motion(t) + NOISE * rng.standard_normal((len(t), 6))
    out, active, _ = run(t, clean + tn)
    assert active[(t > t_move - 10.0) & (t < t_move)].all(axis=1).mean() > 0.9
    # within 5 s of the move nothing is subtracted any more
    assert not active[t > t_move + 5.0].any()
    # and what the subtraction added meanwhile stays below the tone's own size
    err = np.abs(out - clean - tn)[(t > t_move) & (t < t_move + 5.0)]
    assert np.all(err.max(axis=0) < 2.0 * AMP)


def test_a_gap_starts_the_search_afresh():
    rng = np.random.default_rng(7)
    t = clock(rng, 6000)
    t = np.where(t > t[0] + 40.0, t + 1.0, t)          # a 1 s silence at 40 s
    y = tone(t, AMP, rng.uniform(0, 2 * math.pi, 6)) + motion(t) + NOISE * rng.standard_normal((len(t), 6))
    _, active, _ = run(t, y)
    assert active[(t > t[0] + 35.0) & (t < t[0] + 40.0)].any()
    after = (t > t[0] + 41.0) & (t < t[0] + 41.0 + 0.8 * ToneConfig().window)
    assert not active[after].any()


@pytest.mark.parametrize("bad, key", [
    ({"multiples": ()}, "multiples"), ({"multiples": (1, 1)}, "multiples"), ({"f_max": 0.1}, "f_max"),
    ({"keep_gain": 0.4}, "keep_gain"), ({"min_channels": 7}, "min_channels"), ({"f_min": 0.05}, "f_min"),
    ({"window": -1.0}, "window"), ({"enabled": "yes"}, "enabled"),
])
def test_config_errors_name_the_key(bad, key):
    with pytest.raises(ValueError, match=key):
        ToneConfig(**bad)


def test_the_loose_tone_is_the_power_the_filter_has_to_carry():
    """While subtracted, no channel is loose; once the harmonic moves away its
    power (|C|^2 / 2, here amp^2 / 2) is loose on every channel it was fitted on."""
    rng = np.random.default_rng(6)
    t = clock(rng, 8000)
    t_move = t[0] + 50.0
    f_inst = np.where(t < t_move, F_TONE, F_TONE - np.minimum((t - t_move) / 2.0, 1.0) * 4.2)
    ph = 2 * math.pi * np.cumsum(np.r_[0.0, np.diff(t)] * f_inst) + 2 * math.pi * F_TONE * t[0]
    y = AMP[None, :] * np.cos(ph[:, None] + rng.uniform(0, 2 * math.pi, 6)[None, :]) \
        + motion(t) + NOISE * rng.standard_normal((len(t), 6))
    tc = ToneCanceller(ToneConfig())
    loose = {}
    for i in range(len(t)):
        tc.apply(float(t[i]), tuple(y[i, :3].tolist()), tuple(y[i, 3:].tolist()), True)
        if abs(t[i] - (t_move - 2.0)) < 0.006 or abs(t[i] - (t_move + 8.0)) < 0.006:
            loose[t[i] > t_move] = (tc.loose, tc.active)
    (before, on_before), (after, on_after) = loose[False], loose[True]
    assert all(on_before) and before == (0.0, 0.0)
    assert not any(on_after)
    assert after[0] == pytest.approx(0.5 * AMP[:3].max() ** 2, rel=0.25)
    assert after[1] == pytest.approx(0.5 * AMP[3:].max() ** 2, rel=0.25)


def test_the_loose_tone_raises_the_process_noise_up_to_its_ceiling():
    """MeasuredImuNoise.set_tone: the loose power over the bandwidth is added to
    the squared densities, at most to noise_*_max, and taken away again."""
    from canav.nav.config import NavConfig
    from canav.nav.measured_noise import MeasuredImuNoise

    class Filter:
        def set_imu_noise(self, g, a):
            self.densities = (g, a)

    cfg = NavConfig()
    m = MeasuredImuNoise(cfg)
    kf = Filter()
    g0, a0 = cfg.imu.gyro_noise, cfg.imu.accel_noise
    small = ((0.2 * DEG) ** 2, 0.01 ** 2)          # (rad/s)^2, (m/s^2)^2 of power
    m.set_tone(kf, small, 1.0)
    assert kf.densities == pytest.approx((math.hypot(g0, 0.2 * DEG), math.hypot(a0, 0.01)))
    m.set_tone(kf, ((5.0 * DEG) ** 2, 1.0), 1.0)    # beyond the ceilings
    assert kf.densities == pytest.approx((cfg.noise_gyro_max, cfg.noise_accel_max))
    m.set_tone(kf, (0.0, 0.0), 1.0)
    assert kf.densities == pytest.approx((g0, a0))


def _nominal_rate(t):
    """The canceller's nominal rate after the samples at times t (None: not yet)."""
    tc = ToneCanceller(ToneConfig())
    for x in t:
        tc.apply(float(x), (0.0, 0.0, 0.0), (0.0, 0.0, -9.81), True)
    return tc.f_c


def test_the_nominal_rate_waits_until_its_whole_number_is_certain():
    # a 5 % jittering 100 Hz clock whose first 100 intervals average above 100.5 Hz
    # (two of the evaluation's ten seeds did): their mean alone reads 101 Hz
    for seed in range(200):
        t = clock(np.random.default_rng(seed), 3000)
        if 100.0 / (t[100] - t[0]) > 100.5:
            break
    else:
        pytest.fail("no such clock in 200 seeds")
    assert round(100.0 / (t[100] - t[0])) == 101
    assert _nominal_rate(t[:102]) is None                 # its 3-sigma interval crosses 100.5 Hz
    assert _nominal_rate(t) == 100.0


@pytest.mark.parametrize("rate", [100.0, 10.0, 50.0])
def test_a_steady_clock_gives_its_rate_after_rate_samples_intervals(rate):
    n = ToneConfig().rate_samples
    t = 5.0 + np.arange(n + 1) / rate
    assert _nominal_rate(t[:-1]) is None
    assert _nominal_rate(t) == rate


def test_the_recent_fit_spans_enough_of_the_tones_cycles():
    """The channels that show the tone now are judged over `recall` s or
    `recall_cycles` of the tone's cycles, whichever is longer, at most the window."""
    cfg = ToneConfig()
    tc = ToneCanceller(cfg)
    blocks = lambda s: int(round(s / cfg.block))
    assert tc._recall_blocks(1.0) == blocks(cfg.recall)                    # 2.5 cycles in 2.5 s: recall's 6 s
    assert tc._recall_blocks(-0.2173) == blocks(cfg.recall_cycles / 0.2173)  # 11.5 s
    assert tc._recall_blocks(0.05) == blocks(cfg.window)


def _engine(rng, t):
    """The rest of a working engine at the IMU: its firing frequency (half the
    tone's, aliased to 49.9 Hz), the third harmonic (aliased to 49.7 Hz) and
    broadband white: several deg/s in every sample besides the tone."""
    return (tone(t, 1.6 * AMP, rng.uniform(0, 2 * math.pi, 6), F_TONE / 2)
            + tone(t, 0.6 * AMP, rng.uniform(0, 2 * math.pi, 6), 1.5 * F_TONE)
            + np.array([1.5 * DEG] * 3 + [0.15] * 3) * rng.standard_normal((len(t), 6)))


def _under_engine(amp, f, seeds=range(3, 9)):
    """The tone amp_i cos(2 pi f t + phase_i) over 120 s under a working engine's
    noise (_engine) and the vehicle's motion, per seed: after 35 s, the mean over
    the seeds of the least subtracted channel's share of the time, and per channel
    the root of the low band left of the tone over its low band, pooled."""
    shares, left, power = [], 0.0, 0.0
    for seed in seeds:
        rng = np.random.default_rng(seed)
        t = clock(rng, 12000)
        tn = tone(t, amp, rng.uniform(0, 2 * math.pi, 6), f)
        clean = motion(t) + _engine(rng, t)
        out, active, _ = run(t, clean + tn)
        shares.append(active[t > t[0] + 35.0].mean(axis=0).min())
        lb_in, lb_left = low_band(t, tn), low_band(t, out - clean)
        m = np.arange(len(lb_in)) * 0.1 + t[0] > t[0] + 35.0
        left = left + np.sum(lb_left[m] ** 2, axis=0)
        power = power + np.sum(lb_in[m] ** 2, axis=0)
    return float(np.mean(shares)), np.sqrt(left / power)


def test_a_slow_alias_under_a_working_engines_noise_stays_subtracted():
    """At 0.22 Hz a 6 s recent fit holds 1.3 of the tone's cycles, too few to
    tell it from the fit's trend under a working engine's noise, and it dropped
    channels that carry the tone; the weak ones (the accelerometers at half the
    amplitude of AMP) kept dropping with the missed-fit hold as well. With the
    old rule (recall_cycles ~ 0) the least subtracted channel is subtracted 49 %
    of the time in the mean over these seeds, and accelerometer z keeps 0.75 of
    the tone's low band."""
    share, ratio = _under_engine(AMP * np.array([1.0, 1.0, 1.0, 0.5, 0.5, 0.5]), F_TONE)
    assert share > 0.65, share
    assert np.all(ratio[:3] < 0.25) and ratio[5] < 0.65, ratio


def test_a_channel_that_misses_the_tone_in_one_fit_keeps_its_amplitude():
    """A weak channel (the accelerometers at half the amplitude of AMP under a
    working engine's noise, alias 0.51 Hz) shows the tone a little above or
    below fit_chi2 from fit to fit. For hold_missed s after it last showed the
    tracked tone it keeps its amplitude, carried on in phase. Without the hold
    (hold_missed ~ 0) the least subtracted channel is subtracted 51 % of the
    time in the mean over these seeds, and the accelerometers' low band keeps
    0.45 / 0.72 (y / z) of the tone's."""
    share, ratio = _under_engine(AMP * np.array([1.0, 1.0, 1.0, 0.5, 0.5, 0.5]), 100.51)
    assert share > 0.65, share
    assert ratio[4] < 0.38 and ratio[5] < 0.64, ratio
