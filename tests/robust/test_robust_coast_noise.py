"""Coasting noise from the gaps' ends (canav.nav.adaptive_noise.CoastNoiseScaler,
docs/derivations/noise-latency-mount.md): an IMU error that wanders over tens of
seconds, which the filter's white-noise model does not have, makes the covariance
of a 15 s GNSS gap too small and the first fixes after it are rejected as
outliers. The end of the first gap measures that; the later gaps are coasted with
the process noise scaled by it, their first fix is taken and the reported sigma
covers the error at their end. The fading at a coast's end (adaptive_noise.
fading_factor) takes the first fixes after every gap, the first one included. The
navigator never sees the truth; the truth here is the simulator's."""

import dataclasses
import math

import numpy as np
from robust_helpers import nav_config, replace_imu, sim

from canav.nav import earth
from canav.nav.navigator import Navigator

GAPS = (80.0, 120.0, 160.0)
GAP = 15.0
WANDER = 0.3          # m/s^2, a slow error on the horizontal accelerometers ...
WANDER_HZ = 0.02      # ... at a fiftieth of a hertz (vibration aliased near DC)


def gap_ends(coast_adapt: bool, fade: bool = False):
    """Per gap: (|horizontal error| at its end [m], reported sigma sqrt(var_N + var_E),
    whether the first fix after it was taken), the final coasting scale and the
    navigator's counters; `fade`: the fading at a coast's end on (the default)."""
    run = sim("road", seed=1, world=None, duration=190.0, outages=tuple((a, GAP) for a in GAPS))

    def wander(s):
        a = np.array(s.accel, dtype=float)
        a[0] += WANDER * math.sin(2.0 * math.pi * WANDER_HZ * s.t)
        a[1] += WANDER * math.cos(2.6 * math.pi * WANDER_HZ * s.t)
        return dataclasses.replace(s, accel=a)

    nav = Navigator(nav_config(run, coast_adapt=coast_adapt, coast_fade_max=100.0 if fade else 1.0,
                               record_innovations=True))
    sols = [sol for sol in map(nav.feed, replace_imu(run, wander)) if sol is not None]
    t = np.array([sol.t for sol in sols])
    out = []
    for a in GAPS:
        end = a + GAP
        sol = sols[int(np.searchsorted(t, end - 0.01))]
        p = run.truth.at(np.array([sol.t]))
        d = earth.geodetic_difference_ned(sol.lat, sol.lon, sol.height, p.lat[0], p.lon[0], p.h[0])
        sigma = math.sqrt(sol.pos_cov_ned[0, 0] + sol.pos_cov_ned[1, 1])
        first = next(r for r in nav.aiding.innovations if r[1] == "position" and r[0] >= end - 0.01)
        out.append((math.hypot(d[0], d[1]), sigma, bool(first[4])))
    coast = nav.aiding.noise.coast
    return out, (coast.scale if coast is not None else None), dict(nav.stats)


def test_later_gaps_are_coasted_with_the_noise_their_predecessors_showed():
    fixed, scale_off, _ = gap_ends(False)
    adapted, scale, _ = gap_ends(True)
    assert scale_off is None and scale > 1.0
    # the first gap is coasted with the measured noise either way: its end is far
    # outside the sigma and the first fixes after it are rejected
    assert fixed[0] == adapted[0]
    assert fixed[0][0] > 3.0 * fixed[0][1] and not fixed[0][2]
    # without the coasting scale a later gap's first fix is rejected too ...
    assert not all(taken for _, _, taken in fixed[1:])
    # ... with it every later gap's first fix is taken, its error inside 3 sigma
    for err, sigma, taken in adapted[1:]:
        assert taken and err <= 3.0 * sigma


def test_the_fixes_ending_a_coast_are_taken_when_faded():
    # without the coasting scale, the gaps' ends lie far outside P (the first and the
    # third gap's first fix rejected); faded to the fix's innovation, P admits them: the
    # first fix after each gap is taken (this world's wandering accelerometer error
    # has fixes rejected between the gaps too, no more of them than without the fading)
    faded, _, stats = gap_ends(False, fade=True)
    fixed, _, stats0 = gap_ends(False)
    assert fixed[0][0] > 3.0 * fixed[0][1] and not fixed[0][2]        # the same gap end, unfaded
    assert not all(taken for _, _, taken in fixed)
    assert all(taken for _, _, taken in faded)
    assert stats["coast_faded"] >= len(GAPS) and stats0["coast_faded"] == 0
    assert stats["gnss_rejected"] <= stats0["gnss_rejected"]


def test_a_wild_fix_at_a_coast_end_leaves_p_unfaded():
    # another sensor's frame read as a position, 600 km off, as the first "fix" after
    # the second gap: the fading reaches its ceiling and the fix is still far outside,
    # so P is put back as it was and the fix rejected; the real fixes after it are
    # taken (unfaded, a faded-to-the-ceiling P took the next fixes' metres as the
    # truth: 41 m of error on the foreign-id case's standing tractor)
    import dataclasses

    from canav.samples import GnssFix
    run = sim("road", seed=1, world=None, duration=190.0, outages=tuple((a, GAP) for a in GAPS))
    end = GAPS[1] + GAP
    samples, wild = [], None
    for s in run.samples:
        if wild is None and isinstance(s, GnssFix) and s.t >= end:
            s = dataclasses.replace(s, lat=s.lat + 0.1)
            wild = s.t
        samples.append(s)
    nav = Navigator(nav_config(run, record_innovations=True))
    sols = [sol for sol in map(nav.feed, samples) if sol is not None]
    pos = [r for r in nav.aiding.innovations if r[1] == "position" and end - 0.01 <= r[0] <= end + 3.0]
    assert not pos[0][4] and pos[0][2] > 1e6                # the wild one, rejected
    assert all(r[4] for r in pos[1:])                        # the real ones after it, taken
    t = np.array([sol.t for sol in sols])

    def sigma(at):
        so = sols[int(np.searchsorted(t, at))]
        return math.sqrt(so.pos_cov_ned[0, 0] + so.pos_cov_ned[1, 1])
    # the covariance the wild fix left: as before it (faded x100 it would be 10 x)
    assert sigma(wild + 0.12) < 1.5 * sigma(wild - 0.05)
    sol = sols[int(np.searchsorted(t, end + 3.0))]
    p = run.truth.at(np.array([sol.t]))
    d = earth.geodetic_difference_ned(sol.lat, sol.lon, sol.height, p.lat[0], p.lon[0], p.h[0])
    assert math.hypot(d[0], d[1]) < 0.5
