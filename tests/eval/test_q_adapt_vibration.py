"""Issue 10 item 1, in motion: the process noise from the whiteness of the GNSS
position innovations (canav.nav.adaptive_noise.ProcessNoiseScaler), judged against
the simulator's truth on the world where the noise measured at rest is not the
noise in motion: canav evaluate-real's tractor, seed 10 (5 Hz GNSS, the working
engine's vibration aliased to 0.2-0.5 Hz, which no stand sees), short run, defaults
but for the vibration-tone canceller (canav.nav.vibration_tone), switched off here
so that the law meets the tone as it meets one the canceller cannot find (a
steady-clock IMU: tests/nav/test_vibration_tone.py).

Without the law this run's heading is inside 3 HeadingStd on 67.7 % of the epochs
(heading error std 1.82 deg); with it on 95.3 % (1.19 deg)."""

import numpy as np

from canav.eval.realworld import _scenario, _tractor_figures, pipeline_run
from canav.sim.scenario import simulate


def test_vibration_unseen_at_rest_raises_the_process_noise_until_the_heading_sigma_covers():
    run = simulate(_scenario("tractor", 10, True))
    r = _tractor_figures(pipeline_run(run, navigation={"vibration_tone": {"enabled": False}}))
    assert r["inside_heading"] >= 0.9
    assert np.degrees(np.std(r["heading"])) < 1.5
