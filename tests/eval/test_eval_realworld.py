"""Issue 10's acceptance evaluation, CI-sized: one seed of every case of
canav.eval.realworld in its short form (`canav evaluate-real --short --seeds 1`),
each figure a test with the issue's threshold (checked here too, so that no
threshold is loosened in the evaluation without this file changing).

The figures that canav does not reach yet are strict xfails with the figure
measured on this run in the reason: one that starts to pass fails the suite
(XPASS, strict) and is then flipped to a plain test. main's navigator before the
issue-10 work (1195944) failed 25 of these 31 figures (docs/simulation.md has its
table); the issue-10 navigator fails 8 (below)."""

from __future__ import annotations

import pytest

from canav.eval.realworld import run_all

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def checks():
    return {(c.case, c.name): c for c in run_all([1], short=True)}


def _x(reason):
    return pytest.mark.xfail(strict=True, reason=f"issue-10 navigator (short run, seed 1): {reason}")


# (case, figure, op, the issue's threshold, xfail reason or None)
FIGURES = [
    ("tractor", "cross-track beyond GNSS lateral error, std", "<=", 1.5, "XTE_STD"),
    ("tractor", "cross-track beyond GNSS lateral error, p95 |e|", "<=", 3.0, "XTE_P95"),
    ("tractor", "cross-track beyond GNSS lateral error, |mean|", "<=", 0.5, "XTE_MEAN"),
    ("tractor", "heading error std", "<=", 0.15, "HEAD_STD"),
    ("tractor", "along-track beyond GNSS along error, |mean|", "<=", 1.0, "ALONG"),
    ("tractor", "position inside 3 sigma (PositionStd)", ">=", 95.0, "T_POS3"),
    ("tractor", "heading inside 3 sigma (HeadingStd)", ">=", 95.0, "T_HEAD3"),
    ("tractor", "horizontal NEES (2 dof): share above the chi2 97.5 % bound", "<=", 0.05, "T_NEES"),
    ("tractor", "position NIS: share above the chi2 97.5 % bound", "<=", 0.05, "T_NIS"),
    ("latency", "latency estimate error after 2 min (largest)", "<=", 5.0, "LAT"),
    ("road", "median over gaps of the largest error in the gap", "<=", 2.0, "R_GAP"),
    ("road", "mean horizontal error with RTK available", "<=", 5.0, "R_MEAN"),
    ("road", "longest run of good fixes rejected", "<=", 1.0, "R_REJ"),
    ("road", "position inside 3 sigma (PositionStd)", ">=", 95.0, "R_POS3"),
    ("road", "heading inside 3 sigma (HeadingStd)", ">=", 95.0, "R_HEAD3"),
    ("road", "horizontal NEES (2 dof): share above the chi2 97.5 % bound", "<=", 0.05, "R_NEES"),
    ("road", "position NIS: share above the chi2 97.5 % bound", "<=", 0.05, "R_NIS"),
    ("burst", "control-point move from the 2 s burst of 0.5 m outliers (largest)", "<", 5.0, "BURST"),
    ("step", "time to follow a genuine 0.3 m step (largest)", "<=", 2.0, "STEP"),
    ("imu-payload", "1 % random IMU payloads: horizontal error p95 with RTK", "<=", 5.0, "P_P95"),
    ("imu-payload", "output signals out of range", "<=", 0.0, "P_RANGE"),
    ("imu-payload", "status frames flagging input/IMU faults (share)", ">", 0.0, "P_STATUS"),
    ("imu-payload", "horizontal NEES (2 dof): share above the chi2 97.5 % bound", "<=", 0.05, "P_NEES"),
    ("imu-payload", "position NIS: share above the chi2 97.5 % bound", "<=", 0.05, "P_NIS"),
    ("foreign-id", "1 % frames with another sensor's identifier: horizontal error p95 with RTK", "<=", 5.0, "F_P95"),
    ("foreign-id", "output signals out of range", "<=", 0.0, "F_RANGE"),
    ("foreign-id", "status frames flagging input/IMU faults (share)", ">", 0.0, "F_STATUS"),
    ("foreign-id", "horizontal NEES (2 dof): share above the chi2 97.5 % bound", "<=", 0.05, "F_NEES"),
    ("foreign-id", "position NIS: share above the chi2 97.5 % bound", "<=", 0.05, "F_NIS"),
    ("paper", "clean paper scenario: cross-track std", "<=", 0.979, "PAPER_X"),
    ("paper", "clean paper scenario: heading std", "<=", 0.0935, "PAPER_H"),
]

# the figures of this run not reached yet (canav evaluate-real --short --seeds 1, defaults)
MEASURED = {
    "HEAD_STD": "0.281 deg (the aliased vibration integrates as white gyro noise: the ideal observer's "
                "lower bound with the world's low-frequency gyro density is 0.149 deg on seed 1, 0.17-0.19 on "
                "seeds 2-3, python -m canav.eval.world_bound)",
    "ALONG": ("-4.0 cm (the latency error times the speed: 10 cm on the first straight, where the latency is "
              "not estimated before the first turn; 8.6 ms after it)"),
    "LAT": ("8.6 ms off a 39 ms mean latency after 2 min, reported sigma 16.6 ms; no estimator's "
            "sigma can be below 6.2 ms on this run (canav.eval.latency_bound)"),
    "R_GAP": "2.97 m (4 gaps, largest 6.24 m; the ideal observer's lower bound with the world's aliased "
             "vibration is 2.8 m on seed 1, 3.8-4.0 m on seeds 2-3, python -m canav.eval.world_bound)",
    "R_MEAN": ("8.23 cm: the latency error times the road's speed (8.56 cm while a gap's epochs between its end "
               "and the arrival of the first fix after it counted as with RTK, before coast_windows; "
               "9.0 cm before the fading at a coast's end and "
               "the pull-away test; 8.3 cm before the turn test asked the GNSS "
               "course as well, 'A turn is a turn of the velocity'; 4.7 cm while it read the momentary mean gyro "
               "rate, whose vibration-driven crossings of 3 deg/s on the straights estimated the latency there, "
               "noise-latency-mount.md, 'A turn is a turn of the heading'); 10 seeds: 6.65 cm (8.17 cm before "
               "coast_windows, 11.37 cm before the fading, noise-latency-mount.md, 'Fading at a coast's end')"),
    "BURST": ("9.1 cm: the INS coasting through the 2 s burst (every outlier rejected, no shift taken); "
              "the ideal observer's median |e| after 2 s without fixes is 5.6 cm on seed 1 "
              "(python -m canav.eval.world_bound); 4.5 cm before the consider update's conditioned gain"),
    "P_P95": ("10.4 cm (mean 4.5 cm, max 12.9 cm); the same run without faults 10.4 cm: the error is the "
              "fault-free along-track (latency) error of the first straight, not the faults' (413 of 415 "
              "corrupted frames refused). Beyond the information: with the latency unknown before the first "
              "turn, any estimator's expected share of these epochs within 5 cm is <= 82.1 % (canav 71.2 %), "
              "95 % needed; 10 seeds <= 80.4 % (python -m canav.eval.latency_bound --full --seeds 1-10)"),
    "F_P95": ("10.4 cm (mean 3.8 cm, max 12.6 cm); the same run without faults 10.4 cm: the first straight's "
              "latency error, as P_P95; any estimator's expected share within 5 cm is <= 82.1 % (canav "
              "71.8 %), 95 % needed. It passed while the turn test read the momentary mean gyro rate: the "
              "foreign frames' and the vibration's crossings of 3 deg/s then estimated the latency on the "
              "straight (22.5 cm after abb6833); 10 seeds: 30.4 cm"),
}


def _params():
    out = []
    for case, name, op, thr, key in FIGURES:
        reason = MEASURED.get(key)
        marks = [_x(reason)] if reason else []
        out.append(pytest.param(case, name, op, thr, marks=marks, id=f"{case}:{key}"))
    return out


@pytest.mark.parametrize("case,name,op,threshold", _params())
def test_issue10_figure(checks, case, name, op, threshold):
    c = checks[(case, name)]
    assert (c.op, c.threshold) == (op, threshold), "the issue's threshold changed in canav.eval.realworld"
    assert c.passed, c.line()


def test_every_figure_with_a_verdict_is_tested(checks):
    judged = {k for k, c in checks.items() if c.op != "info"}
    assert judged == {(case, name) for case, name, *_ in FIGURES}
