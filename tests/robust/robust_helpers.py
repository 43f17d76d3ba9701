"""Shared helpers of the robustness tests (issue 6): simulated runs (cached),
the Navigator fed sample by sample, truth errors of its solutions, and the
checks every injection test applies to every solution: no NaN or infinity in
any field while the state is NAVIGATING or COASTING, and the INS filter's
covariance symmetric and positive definite.

The navigator never sees the truth; the truth is used here, afterwards."""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from canav.nav import earth
from canav.nav.config import NavConfig
from canav.nav.navigator import Navigator
from canav.nav.solution import NavSolution, NavState
from canav.samples import ImuSample
from canav.sim.scenario import scenario, simulate

# every numeric field of a NavSolution
SCALAR_FIELDS = ("t", "lat", "lon", "height", "roll", "pitch", "yaw", "gnss_age", "coast_time",
                 "fading_factor")
ARRAY_FIELDS = ("vel_ned", "rates", "accel", "pos_cov_ned", "vel_std", "att_cov", "euler_std",
                "pos_att_cov", "gyro_bias", "accel_bias")


@functools.lru_cache(maxsize=8)
def sim(name: str = "short", **kw):
    """A simulated run (cached: several tests inject faults into the same run)."""
    return simulate(scenario(name, **kw))


def base_run():
    """The run most injection tests use: the short field run cut at 110 s
    (stationary start, pass 0 at 3 m/s from t = 20 s)."""
    return sim("short", duration=110.0)


def nav_config(run, **kw) -> NavConfig:
    sc = run.config
    return NavConfig.from_control_point_levers(sc.imu_lever, sc.antenna_lever, **kw)


def non_finite_fields(sol: NavSolution) -> list[str]:
    """Names of the solution's fields that hold NaN or infinity."""
    bad = [k for k in SCALAR_FIELDS if not math.isfinite(float(getattr(sol, k)))]
    bad += [k for k in ARRAY_FIELDS if not np.all(np.isfinite(np.asarray(getattr(sol, k), dtype=float)))]
    return bad


def covariance_problem(nav: Navigator) -> str | None:
    """None when the INS filter's covariance is symmetric positive definite."""
    if nav.kf is None:
        return None
    P = np.asarray(nav.kf.P, dtype=float)
    if not np.all(np.isfinite(P)):
        return "P not finite"
    if not np.allclose(P, P.T, rtol=0.0, atol=1e-12 * max(1.0, float(np.max(np.abs(P))))):
        return "P not symmetric"
    try:
        np.linalg.cholesky(0.5 * (P + P.T))
    except np.linalg.LinAlgError:
        return "P not positive definite"
    return None


@dataclasses.dataclass
class Checked:
    nav: Navigator
    sols: list
    problems: list   # (t, what) for every solution or covariance that broke a rule


def run_checked(run, samples=None, check_every: int = 1, **cfg) -> Checked:
    """Feed the samples in order to a fresh Navigator; after every IMU sample
    check the solution (finite fields while NAVIGATING / COASTING) and the
    covariance (symmetric positive definite)."""
    nav = Navigator(nav_config(run, **cfg))
    sols, problems = [], []
    k = 0
    for s in (run.samples if samples is None else samples):
        sol = nav.feed(s)
        if sol is None:
            continue
        sols.append(sol)
        if sol.state in (NavState.NAVIGATING, NavState.COASTING):
            bad = non_finite_fields(sol)
            if bad:
                problems.append((sol.t, "non-finite " + ",".join(bad)))
        k += 1
        if k % check_every == 0:
            p = covariance_problem(nav)
            if p:
                problems.append((sol.t, p))
    p = covariance_problem(nav)
    if p:
        problems.append((math.nan, p))
    return Checked(nav, sols, problems)


def horizontal_errors(run, sols, t_from=-math.inf, t_to=math.inf, clock_shift: float = 0.0):
    """(t, horizontal error of the navigator position [m]) of the valid solutions
    in [t_from, t_to]; clock_shift is subtracted from solution times to find the truth."""
    sel = [s for s in sols if s.valid and t_from <= s.t <= t_to]
    if not sel:
        return np.empty(0), np.empty(0)
    ts = np.array([s.t for s in sel])
    T = run.truth.at(ts - clock_shift)
    e = np.array([np.hypot(*earth.geodetic_difference_ned(s.lat, s.lon, s.height,
                                                          float(T.lat[i]), float(T.lon[i]), float(T.h[i]))[:2])
                  for i, s in enumerate(sel)])
    return ts, e


def imu_times(samples) -> np.ndarray:
    return np.array([s.t for s in samples if isinstance(s, ImuSample)])


def in_window(sols, t0, t1):
    return [s for s in sols if t0 <= s.t <= t1]


def truth_errors(run, sols, t_true):
    """Per solution (aligned with t_true, the true time of the IMU sample that
    produced it): horizontal error [m] of the navigator position and its
    normalised error squared e^T P^-1 e (2 dof) with the reported covariance.
    NaN for solutions that are not valid."""
    t_true = np.asarray(t_true, dtype=float)
    T = run.truth.at(t_true)
    n = len(sols)
    err = np.full(n, np.nan)
    nees = np.full(n, np.nan)
    for i, s in enumerate(sols):
        if not s.valid:
            continue
        d = earth.geodetic_difference_ned(s.lat, s.lon, s.height, float(T.lat[i]), float(T.lon[i]),
                                          float(T.h[i]))[:2]
        err[i] = math.hypot(d[0], d[1])
        P = np.asarray(s.pos_cov_ned, dtype=float)[:2, :2]
        try:
            nees[i] = float(d @ np.linalg.solve(P, d))
        except np.linalg.LinAlgError:
            nees[i] = math.inf
    return err, nees


def with_true_times(samples, true_of=None):
    """(samples, true IMU times): true_of(sample) -> the true time of a modified
    IMU sample (default: its own t)."""
    samples = list(samples)
    tt = [(true_of(s) if true_of else s.t) for s in samples if isinstance(s, ImuSample)]
    return samples, np.array(tt)


# A solution is "silently wrong" when it is valid, its horizontal error is larger
# than RTK accuracy (5 cm) and its reported covariance does not cover the error:
# NEES(2 dof) beyond the chi-square value a consistent filter exceeds once in 10^6.
ERROR_FLOOR = 0.05
NEES_LIMIT = 27.63   # scipy.stats.chi2.ppf(1 - 1e-6, 2)


def silently_wrong(sols, err, nees, excuse=0) -> list:
    """(t, error, NEES) of valid solutions not covered by their std, except those
    carrying one of the `excuse` flags (e.g. TIME_JUMP on a repeated solution)."""
    out = []
    for s, e, n in zip(sols, err, nees):
        if s.valid and not (int(s.flags) & int(excuse)) and e > ERROR_FLOOR and n > NEES_LIMIT:
            out.append((round(s.t, 2), round(float(e), 3), round(float(n), 1)))
    return out


def replace_imu(run, fn):
    """Samples with every IMU sample s replaced by fn(s): a sample, a list of
    samples, or None (dropped)."""
    out = []
    for s in run.samples:
        if isinstance(s, ImuSample):
            r = fn(s)
            if r is None:
                continue
            out.extend(r if isinstance(r, list) else [r])
        else:
            out.append(s)
    return out
