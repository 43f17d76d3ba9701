"""Coasting noise from the gaps' ends (canav.nav.adaptive_noise.CoastNoiseScaler,
docs/derivations/noise-latency-mount.md): an IMU error that wanders over tens of
seconds, which the filter's white-noise model does not have, makes the covariance
of a 15 s GNSS gap too small and the first fixes after it are rejected as
outliers. The end of the first gap measures that; the later gaps are coasted with
the process noise scaled by it, their first fix is taken and the reported sigma
covers the error at their end. The navigator never sees the truth; the truth here
is the simulator's."""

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


def gap_ends(coast_adapt: bool):
    """Per gap: (|horizontal error| at its end [m], reported sigma sqrt(var_N + var_E),
    whether the first fix after it was taken), and the final coasting scale."""
    run = sim("road", seed=1, world=None, duration=190.0, outages=tuple((a, GAP) for a in GAPS))

    def wander(s):
        a = np.array(s.accel, dtype=float)
        a[0] += WANDER * math.sin(2.0 * math.pi * WANDER_HZ * s.t)
        a[1] += WANDER * math.cos(2.6 * math.pi * WANDER_HZ * s.t)
        return dataclasses.replace(s, accel=a)

    nav = Navigator(nav_config(run, coast_adapt=coast_adapt, record_innovations=True))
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
    return out, (coast.scale if coast is not None else None)


def test_later_gaps_are_coasted_with_the_noise_their_predecessors_showed():
    fixed, scale_off = gap_ends(False)
    adapted, scale = gap_ends(True)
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
