"""The process noise measured at rest is the noise below the filter's bandwidth
(issue 10 item 1): on an idling IMU of the mismatched world (white noise plus engine
vibration whose broadband part the sampling folds to 0 Hz), StationaryNoiseMeter's
density is within 15 % of the true low-frequency density (Welch periodogram of the
same record, 0.02-1 Hz; canav.eval.world_bound), where 0.1 s blocks (what it used
before) count tones of 1-5 Hz that integrate to a bounded wobble."""

from __future__ import annotations

import math

import numpy as np
import pytest

from canav.eval.world_bound import density_of, vibration_record
from canav.nav.noise_estimate import StationaryNoiseMeter, block_density
from canav.sim.sensors import ImuConfig
from canav.sim.world import draw_world, imu_config


def _idle(seed, seconds=60.0, fs=100.0):
    ic = imu_config(ImuConfig(), draw_world(seed, "road"))
    y = vibration_record(ic.vibration, fs, 0.0, seconds, seed)
    rng = np.random.default_rng([seed, 99])
    y[:, :3] += rng.standard_normal((len(y), 3)) * ic.gyro_noise_density * math.sqrt(fs)
    y[:, 3:] += rng.standard_normal((len(y), 3)) * ic.accel_noise_density * math.sqrt(fs)
    return np.arange(len(y)) / fs, y


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_measured_density_is_the_low_frequency_density(seed):
    t, y = _idle(seed)
    meter = StationaryNoiseMeter()
    for k in range(len(t)):
        if k % 10 == 0:
            meter.speed_hint(t[k], 0.0)           # GNSS: standing
        meter.add(t[k], tuple(y[k, :3]), tuple(y[k, 3:]))
    r = meter.result()
    truth = density_of(y, 100.0)
    assert float(np.max(r.gyro_filter_density)) == pytest.approx(float(np.max(truth[:3])), rel=0.15)
    assert float(np.max(r.accel_filter_density)) == pytest.approx(float(np.max(truth[3:])), rel=0.15)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_short_blocks_overstate_the_low_frequency_density(seed):
    """The 0.1 s blocks of before on the same records: the tones' leakage puts them
    above the truth, and farther from it than the meter's blocks."""
    t, y = _idle(seed)
    truth = float(np.max(density_of(y, 100.0)[:3]))
    short = float(np.max(block_density(t, y[:, :3], (0.1, 0.5))))
    long = float(np.max(block_density(t, y[:, :3], StationaryNoiseMeter.BLOCKS)))
    assert short > 1.05 * truth
    assert abs(short - truth) > abs(long - truth)
