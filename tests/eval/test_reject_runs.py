"""canav.eval.realworld.rejected_good_runs on hand-made innovation records:
runs of consecutive rejected good fixes, their span in the simulated fixes' times."""

from types import SimpleNamespace

import numpy as np
import pytest

from canav.eval.realworld import rejected_good_runs

RATE = 4.0


def pipe_run(records, errors, latency_hat):
    """A PipeRun stand-in: the simulated fixes at RATE Hz with horizontal errors
    `errors` [m]; records (k, accepted) of the navigator for fix k, at the
    pipeline's time of fix k (true time plus latency_hat(k))."""
    n = len(errors)
    t_meas = (np.arange(n) + 1) / RATE
    err = np.zeros((n, 3))
    err[:, 0] = errors
    world = SimpleNamespace(gnss_white_std=0.005, gnss_correlated_std=0.015, gnss_rate=RATE)
    run = SimpleNamespace(gnss_truth={"t_meas": t_meas, "error": err}, world=world,
                          config=SimpleNamespace(gnss_rate=RATE))
    innov = [(t_meas[k] + latency_hat(k), "position", 50.0 if not ok else 1.0, 3, ok, None)
             for k, ok in records]
    return SimpleNamespace(run=run, track=SimpleNamespace(innovations=innov))


def test_four_rejected_fixes_at_4_hz_are_one_second_whatever_the_latency_estimate_does():
    errors = np.full(40, 0.01)
    records = [(k, not (10 <= k < 14)) for k in range(40)]
    # the pipeline's times move with the latency estimate: 0.15 us over the run
    pr = pipe_run(records, errors, lambda k: 0.030 + 1.5e-7 * (k >= 12))
    assert rejected_good_runs(pr) == [1.0]


def test_runs_split_by_an_accepted_fix_and_bad_fixes_do_not_count():
    errors = np.full(40, 0.01)
    errors[20:23] = 0.5                       # outliers: rejecting them is right
    rejected = {5, 6, 8, 9, 10, 20, 21, 22, 30}
    records = [(k, k not in rejected) for k in range(40)]
    pr = pipe_run(records, errors, lambda k: 0.02)
    assert rejected_good_runs(pr) == pytest.approx([0.5, 0.75, 0.25])
