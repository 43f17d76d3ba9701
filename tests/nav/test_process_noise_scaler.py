"""ProcessNoiseScaler (canav.nav.adaptive_noise): the IMU's process noise from the
whiteness of the GNSS position innovations, against sequences of known
autocorrelation."""

import math

import numpy as np
import pytest

from canav.nav.adaptive_noise import ProcessNoiseScaler


def ar1(phi, n, rng, dim=3):
    """Unit-variance AR(1) innovations of lag-one autocorrelation phi."""
    x = np.zeros((n, dim))
    e = rng.standard_normal((n, dim)) * math.sqrt(1.0 - phi * phi)
    x[0] = rng.standard_normal(dim)
    for k in range(1, n):
        x[k] = phi * x[k - 1] + e[k]
    return x


@pytest.mark.parametrize("phi", [0.0, 0.3, 0.8])
def test_rho_is_the_lag_one_autocorrelation(phi):
    """Whitened by S, the windowed rho is the sequence's lag-one autocorrelation,
    whatever the innovations' scale (S = 4: z twice as large)."""
    rng = np.random.default_rng(7)
    q = ProcessNoiseScaler(window=1e9)
    for k, u in enumerate(ar1(phi, 4000, rng)):
        q.add(0.1 * k, 2.0 * u, np.full(3, 4.0))
    assert q.rho() == pytest.approx(phi, abs=0.03)


def test_white_innovations_keep_the_floor_correlated_ones_raise_it_bounded():
    rng = np.random.default_rng(3)
    q = ProcessNoiseScaler(window=30.0, max_scale=25.0, step_factor=1.25)
    t = 0.0
    for u in ar1(0.0, 3000, rng):              # 5 min of white innovations at 10 Hz
        t += 0.1
        q.add(t, u, np.ones(3))
        if abs(t / 5.0 - round(t / 5.0)) < 1e-9:
            q.step()
    assert q.scale == 1.0
    steps = 0
    for u in ar1(0.85, 6000, rng):             # correlated: too little gain
        t += 0.1
        q.add(t, u, np.ones(3))
        if abs(t / 5.0 - round(t / 5.0)) < 1e-9:
            q.step()
            steps += 1
    assert q.scale == 25.0                     # at its ceiling, not beyond
    for u in ar1(0.0, 6000, rng):              # white again: back down to the floor
        t += 0.1
        q.add(t, u, np.ones(3))
        if abs(t / 5.0 - round(t / 5.0)) < 1e-9:
            q.step()
    assert q.scale == 1.0


def test_a_gap_breaks_the_chain_and_too_few_pairs_decide_nothing():
    q = ProcessNoiseScaler(window=30.0, min_weight=20.0)
    for k in range(10):                        # 10 innovations: too few pairs
        q.add(float(k), np.ones(2), np.ones(2))
    assert q.rho() is None and q.step() == 1.0
    q = ProcessNoiseScaler(window=1e9, min_weight=1.0)
    # runs of 30 innovations at 10 Hz alternating in sign (rho -1 within a run), 5 s
    # gaps between the runs, the first of a run equal to the last before the gap:
    # counted, the pairs across the gaps would lift rho above -1
    t, v = 0.0, 1.0
    for run in range(20):
        t += 5.0
        for k in range(30):
            if k:
                t += 0.1
                v = -v
            q.add(t, np.full(2, v), np.ones(2))
    r = q.rho()
    assert r is not None and r == pytest.approx(-1.0)
    q.reset()
    assert q.rho() is None and q.scale == 1.0


class _Filter:
    """The INS filter's noise setter, noted."""

    def __init__(self, gyro, accel):
        self.densities = (gyro, accel)

    def set_imu_noise(self, g, a):
        self.densities = (g, a)


def test_the_scale_multiplies_the_floor_and_a_new_filter_gets_the_noise_in_use():
    """MeasuredImuNoise: the densities set are the floor times sqrt(scale); after a
    restart (a new INS filter, built with the configured densities) the scale starts
    from 1 and the measured noise is set on the new filter at once."""
    from types import SimpleNamespace

    from canav.nav.config import NavConfig
    from canav.nav.measured_noise import MeasuredImuNoise
    cfg = NavConfig()
    m = MeasuredImuNoise(cfg)
    g0, a0 = cfg.imu.gyro_noise, cfg.imu.accel_noise
    rest = SimpleNamespace(gyro_std=np.full(3, 1e-3), accel_std=np.full(3, 1e-2),
                           gyro_filter_density=np.full(3, 3.0 * g0), accel_filter_density=np.full(3, 2.0 * a0))
    m.meter = SimpleNamespace(result=lambda: rest, moving=lambda t: None)
    m.vibration = SimpleNamespace(ratio=lambda: None)
    kf = _Filter(g0, a0)
    m.apply(0.0, kf)
    assert kf.densities == pytest.approx((3.0 * g0, 2.0 * a0))
    m.in_motion = ProcessNoiseScaler(min_weight=1e9)   # no innovations count: the scale stays
    m.in_motion.scale = 4.0                  # as if the innovations had raised it
    m.apply(5.0, kf)
    assert m.scale == 4.0
    assert kf.densities == pytest.approx((6.0 * g0, 4.0 * a0))
    m.restart()
    kf2 = _Filter(g0, a0)                    # a new filter has the configured densities
    m.apply(10.0, kf2)
    assert m.scale == 1.0
    assert kf2.densities == pytest.approx((3.0 * g0, 2.0 * a0))


def test_without_new_innovations_the_scale_stays():
    """A GNSS gap: the window still says "correlated", but it holds no new evidence,
    so the steps during the gap leave the scale where it was."""
    rng = np.random.default_rng(5)
    q = ProcessNoiseScaler(window=30.0)
    t = 0.0
    for u in ar1(0.85, 600, rng):              # 60 s of correlated innovations
        t += 0.1
        q.add(t, u, np.ones(3))
    assert q.step() == 1.25
    for _ in range(6):                         # 30 s of gap: no innovations
        assert q.step() == 1.25


def test_the_law_hears_the_position_innovations_with_rs_matching_off():
    """cfg.adaptive_noise (R's covariance matching) off: the accepted position
    innovations still reach the process-noise law; rejected ones never do."""
    from types import SimpleNamespace

    from canav.nav.aiding import InsAiding
    heard = []
    stub = SimpleNamespace(cfg=SimpleNamespace(adaptive_noise=False), r_scale={},
                           noise=SimpleNamespace(innovation=lambda t, z, s: heard.append((t, list(z)))))
    ok = SimpleNamespace(accepted=True, innovation=np.array([0.1, -0.2, 0.0]), s_diag=np.ones(3))
    bad = SimpleNamespace(accepted=False, innovation=np.array([5.0, 5.0, 5.0]), s_diag=np.ones(3))
    InsAiding._adapt(stub, "position", 1.0, ok, np.ones(3), np.ones(3))
    InsAiding._adapt(stub, "position", 2.0, bad, np.ones(3), np.ones(3))
    InsAiding._adapt(stub, "nhc", 3.0, ok, np.ones(3), np.ones(3))
    assert heard == [(1.0, [0.1, -0.2, 0.0])]
