"""Issue 10 items 3, 6, 7 through the daemon's pipeline (what `canav replay`
runs), on the short simulated field run (147 s, RTK at 10 Hz), scored against
the simulator's truth by canav/eval/fault_injection.py:

* 1 % of the IMU's ARI/ACCS frames with random payloads, and separately 1 % of
  the sensor frames under another sensor's identifier: position error with RTK
  p95 <= 5 cm, no output field out of range, the faults counted (navigator
  stats) and reported (IMU_FAULT in the status frames);
* a 2 s burst of 0.5 m GNSS outliers, each in its own direction: the control
  point moves < 5 cm, no shift accepted;
* a genuine 0.3 m step of every fix: followed within 2 s, no good fix
  rejected for more than 1 s;
* 0.5 s of IMU silence at 10 and 100 Hz, and of the whole bus: the outputs
  keep their configured rates from the navigator's prediction, flagged
  IMU_DEGRADED, within RTK accuracy.
The thresholds are the issue's, written out here."""

import functools

import pytest

from canav.eval import fault_injection


def tool():
    return fault_injection


@functools.lru_cache(maxsize=None)
def figures(case, seed=1, imu_rate=None, gnss_rate=None):
    return tool().evaluate(case, "short", seed, imu_rate, gnss_rate=gnss_rate)


@pytest.mark.parametrize("case", ["imu-payload", "id-swap"])
@pytest.mark.parametrize("seed", [1, 2])
def test_glitching_sensor_frames_keep_rtk_accuracy_and_are_reported(case, seed):
    f = figures(case, seed)
    assert f["frames corrupted"] > 20
    assert f["position error with RTK, p95 [m]"] <= 0.05
    assert f["valid solutions after 40 s [%]"] == 100.0
    assert f["output fields out of range"] == 0
    assert f["IMU spikes counted (navigator)"] > 0
    assert f["status frames with IMU_FAULT"] > 0


def test_glitching_imu_at_100_hz():
    f = figures("imu-payload", 1, 100.0)
    assert f["position error with RTK, p95 [m]"] <= 0.05
    assert f["output fields out of range"] == 0
    assert f["IMU spikes counted (navigator)"] > 0


def test_clean_run_has_no_spike_fault_or_shift():
    """The same pipeline on the clean frames: nothing to find (the detectors'
    false alarms on the simulated drive)."""
    t = tool()
    from canav.sim.scenario import scenario, simulate
    run = simulate(scenario("short", seed=1))
    r = t.run_pipeline(run, t.sensor_frames(run, t0=t.T0))
    st = r.pipeline.navigator.stats
    assert st["imu_spikes"] == 0 and st["shifts"] == 0
    assert t.status_fault_bits(r.out)[3] == 0                      # IMU_FAULT
    assert float(t.np.percentile(t.horizontal_errors(run, r.sols), 95)) <= 0.05


@pytest.mark.parametrize("seed", [1, 2])
def test_random_direction_outlier_burst_is_rejected(seed):
    f = figures("burst", seed)
    assert f["largest control-point move [m]"] < 0.05
    assert f["shifts accepted"] == 0
    assert f["fixes rejected"] >= 15


@pytest.mark.parametrize("seed", [1, 2])
def test_genuine_step_is_followed_within_2_s(seed):
    f = figures("step", seed)
    assert f["time to follow the 0.3 m step within 5 cm [s]"] <= 2.0
    assert f["largest residual 2 s after the step [m]"] < 0.05
    assert f["last GNSS_OUTLIER after the step [s]"] <= 1.0        # no good fix rejected > 1 s
    assert f["shifts accepted"] == 1


def test_genuine_step_is_followed_within_2_s_at_4_hz():
    """At 4 Hz the decision counts fixes, not seconds: the direction test takes
    the step at its 3rd-4th fix (the F test alone needed 5: rejected 1.25 s)."""
    f = figures("step", 1, gnss_rate=4.0)
    assert f["time to follow the 0.3 m step within 5 cm [s]"] <= 2.0
    assert f["last GNSS_OUTLIER after the step [s]"] <= 1.0
    assert f["shifts accepted"] == 1


def test_step_at_1_hz_is_taken_at_its_4th_fix():
    """At 1 Hz 2 s is out of reach at alpha = 1e-4 (two fixes; derivation,
    "Detection"), but the step is taken once 4 fixes agree, also when the grown
    covariance lets one of them through the gate (tested with the window, not
    a partial update that turned the step into a 0.9 m ramp for 8 s): within
    5 cm from 5 s to 20 s after the step, no fix rejected after 3 s. The burst
    at 1 Hz is still not taken."""
    f = figures("step", 1, gnss_rate=1.0)
    assert f["largest residual 5-20 s after the step [m]"] < 0.05
    assert f["last GNSS_OUTLIER after the step [s]"] <= 3.0
    assert f["shifts accepted"] == 1
    b = figures("burst", 1, gnss_rate=1.0)
    assert b["largest control-point move [m]"] < 0.05 and b["shifts accepted"] == 0


@pytest.mark.parametrize("case,imu_rate", [("silence", None), ("silence", 100.0), ("bus-silence", None)])
def test_short_imu_silence_keeps_the_output_rates(case, imu_rate):
    """IMU frames silent (GNSS frames go on: their times are "now"), and the
    whole bus silent (the ticks alone, as the daemon's timer)."""
    f = figures(case, 1, imu_rate)
    for name in ("position_rapid", "heading"):
        sent, configured = f[f"{name} frames in the 0.5 s silence / configured"].split(" / ")
        assert int(sent) >= int(float(configured)), (name, sent, configured)
    n, ok = f["predicted solutions (all IMU_DEGRADED and valid)"].split(" ")
    assert int(n) > 0 and ok == "(True)"
    assert f["predicted solutions' position error, max [m]"] < 0.05
    assert f["position error 2 s after the silence, max [m]"] < 0.05
