"""canav.eval.world_bound: the low-frequency density of the world's vibration
against the closed form of sampling (aliasing) a filtered white noise, the
density estimator against white noise of known density, and the steady-state
heading bound against the continuous-time Riccati solution."""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import sosfreqz

from canav.eval import outage_bound as ob
from canav.eval import world_bound as wb
from canav.sim.vibration import VibrationConfig, VibrationModel


def test_density_of_white_noise_is_its_density():
    fs, N = 100.0, 0.02
    rng = np.random.default_rng(3)
    x = rng.standard_normal((200_000, 2)) * (N * math.sqrt(fs))       # sigma = N / sqrt(dt)
    d = wb.density_of(x, fs)
    np.testing.assert_allclose(d, N, rtol=0.05)


def test_aliased_broadband_matches_the_sampling_closed_form():
    """Broadband vibration only (no tones), at idle: white of variance b^2 on the
    2 kHz grid through the band-pass and the sensor low-pass (H), point-sampled at
    100 Hz. Sampling keeps every 20th value, so the sampled sequence's two-sided
    PSD at 0 Hz is the sum of the grid's at the multiples of 100 Hz:
    N^2 = sum_{m=0}^{19} b^2 |H(m 100 Hz)|^2 / 2000 (canav's N^2 = two-sided PSD)."""
    cfg = VibrationConfig(gyro_rms=(0.03, 0.02, 0.01), accel_rms=(0.3, 0.2, 0.1), tone_share=0.0)
    y = wb.vibration_record(cfg, 100.0, 0.0, 1200.0, seed=5)
    d = wb.density_of(y, 100.0)
    vm = VibrationModel(cfg, np.random.default_rng(0))
    f = 100.0 * np.arange(20)
    f = np.where(f > 1000.0, 2000.0 - f, f)                    # |H| is even and 2 kHz-periodic
    _, h_bp = sosfreqz(vm._bp, worN=f, fs=2000.0)
    _, h_lp = sosfreqz(vm._lp, worN=f, fs=2000.0)
    expect = vm.broad_amp * math.sqrt(float(np.sum(np.abs(h_bp * h_lp) ** 2)) / 2000.0)
    np.testing.assert_allclose(d, expect, rtol=0.06)
    # and it is a large part of the vibration: at least a tenth of the density a
    # white noise of the same RMS would have
    assert np.all(d > 0.1 * np.concatenate([cfg.gyro_rms, cfg.accel_rms]) / math.sqrt(100.0))


def test_heading_bound_matches_the_continuous_riccati_solution():
    """y' = v psi, psi' = n (density q), y measured with white noise of variance r
    every dt: for dt -> 0 the steady-state P_psi = sqrt(2) q^(3/4) (r dt)^(1/4) / sqrt(v)
    (the double integrator u = v psi, u' = v n, observed through y: P_uu = sqrt(2)
    (v^2 q)^(3/4) (r dt)^(1/4))."""
    q, v, r, dt = (0.2 * math.pi / 180) ** 2, 2.75, 0.005 ** 2, 0.002
    F = np.zeros((2, 2))
    F[0, 1] = v
    start, _ = ob.channel(F, np.diag([0.0, q]), [np.array([1.0, 0.0])], [r], lambda k: [], [], dt, 60.0, 0, [dt])
    expect = math.sqrt(2.0) * q ** 0.75 * (r * dt) ** 0.25 / math.sqrt(v)
    assert math.isclose(start[1, 1], expect, rel_tol=0.03)


def test_median_norm_of_a_circular_gaussian():
    # |e| of a circular 2-D Gaussian is Rayleigh: median sigma sqrt(2 ln 2)
    assert math.isclose(wb.median_norm(1.5, 1.5), 1.5 * math.sqrt(2 * math.log(2)), rel_tol=0.01)


def test_burst_bound_lies_between_the_accelerometer_walk_and_the_road_gap():
    """2 s of coasting: along-track (no odometer, nothing holds the speed) at least
    what the accelerometer's own noise integrates to from a perfectly known start
    (sigma = N t^1.5 / sqrt(3)); cross-track the exact NHC holds the lateral
    velocity, so only less than the same world's 15 s gap."""
    b = wb.burst_bound(1)
    n_along = float(max(b["noise"].accel[0], b["noise"].accel[2]))
    assert b["along"] >= n_along * 2.0 ** 1.5 / math.sqrt(3.0)
    longer = wb.burst_bound(1, length=15.0)
    assert longer["along"] > b["along"] and longer["cross"] > b["cross"]


def test_tone_free_record_keeps_the_broadband_and_drops_the_harmonic():
    """A working engine at 50.1 Hz puts its second harmonic at 0.2 Hz after 100 Hz
    sampling: in the 0.02-1 Hz band it stands far above the broadband. The
    tone-free record has the same broadband stream (the same seed) and no
    harmonics; its band density is the one of the same engine whose second
    harmonic is 0 (its first and third alias at 49.9 and 49.7 Hz, out of the band)."""
    kw = dict(gyro_rms=(0.03, 0.02, 0.01), accel_rms=(0.3, 0.2, 0.1), f_work=50.1, work_speed=2.0)
    full = wb.density_of(wb.vibration_record(VibrationConfig(**kw), 100.0, 3.0, 600.0, seed=5), 100.0)
    free = wb.density_of(wb.vibration_record(VibrationConfig(**kw), 100.0, 3.0, 600.0, seed=5, tone_free=True), 100.0)
    no2nd = wb.density_of(wb.vibration_record(VibrationConfig(harmonics=(1.0, 0.0, 0.35), **kw), 100.0, 3.0, 600.0,
                                              seed=5), 100.0)
    np.testing.assert_allclose(free, no2nd, rtol=0.03)
    assert np.all(full > 3.0 * free)
