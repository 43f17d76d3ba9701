"""The engine's harmonic aliased near 0 Hz, through the whole pipeline (issue 10,
"make the simulator disagree with the filter"). Tractor seed 10 of the
mismatched world, CI-sized run (2 passes): its engine works at 50.11 Hz, whose
second harmonic (100.22 Hz) the 100 Hz IMU shows at 0.22 Hz on every axis
(1.7 deg/s RMS on gyro x at working load), and the roll error it causes moves
the control point through the antenna's 3 m lever arm. canav at its defaults
finds the harmonic in its own samples (canav.nav.vibration_tone) and takes it
out; the navigator never sees the drawn world, the truth here is the
simulator's. Measured on this run (18 Dec 2026): cross-track beyond the GNSS's
own error std 2.86 cm, roll error std 0.75 deg, inside 3 sigma 100 / 97.3 %;
with `vibration_tone.enabled: false` 4.33 cm and 1.17 deg."""

import math

import numpy as np
import pytest

from canav.eval.realworld import _scenario, gnss_own_error, inside_3sigma, pipeline_run
from canav.sim.scenario import simulate

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def tone_run():
    return pipeline_run(simulate(_scenario("tractor", 10, True)))


def test_the_harmonic_is_taken_out_on_the_straights(tone_run):
    st = tone_run.nav_stats
    # subtracted during most of the straights (found 20-25 s into each)
    assert st["imu_tone"] > 0.35 * st["imu"]


def test_cross_track_and_roll_follow_the_truth(tone_run):
    e, run = tone_run.errs, tone_run.run
    m = e.gnss_mask & np.isfinite(e.xte)
    lateral, _ = gnss_own_error(run, e.t)
    xb = (e.xte - lateral)[m]
    assert float(np.std(xb)) < 0.035           # 2.86 cm measured; 4.33 cm without the canceller
    assert math.degrees(float(np.std(e.roll[m]))) < 0.95    # 0.75 deg; 1.17 deg without


def test_the_reported_sigma_still_covers_the_error(tone_run):
    sp, sh = inside_3sigma(tone_run, tone_run.errs.gnss_mask)
    assert sp >= 0.95 and sh >= 0.95
