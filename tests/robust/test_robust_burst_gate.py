"""A multipath burst whose covariance lets one of its outliers under the gate
(issue 10 item 3): while the fixes just rejected point their own ways, a fix
inside the ordinary gate (chi2(3) 99.99 %) but beyond chi2(3) 99 %
(NavConfig.gate_position_in_run) is taken for one more of them, not as a
correction. In the mismatched world (tractor-burst seed 3, 4 Hz) one such
outlier was taken, and the control point moved 1.15 m. Inside it too, a fix
is one more of them when that is likelier than a good fix
(innovation_monitor.burst_likelier): on tractor-burst seed 10 (5 Hz, a strongly
vibrating IMU) the covariance grew in the burst until an outlier 0.42 m out had
NIS 7.6, and taken it moved the control point 0.7 m. The navigator never
sees the truth; the fixes are built from it here."""

import dataclasses
import math

import numpy as np
from robust_helpers import base_run, nav_config

from canav.nav import earth
from canav.nav.navigator import Navigator
from canav.samples import GnssFix

T_BURST = 60.0                    # s: pass 0, on the straight at 3 m/s
BURST_DIRECTIONS = (0.0, 180.0, 90.0, 270.0, 45.0, 225.0)   # deg: six outliers, each its own way
OUTLIER = 0.5                     # m


def _offset(f: GnssFix, north: float, east: float) -> GnssFix:
    la, lo, h = earth.offset_geodetic(f.lat, f.lon, f.height, np.array([north, east, 0.0]))
    return dataclasses.replace(f, lat=la, lon=lo, height=h)


def _run(probe_offset: float, grown: float = 0.0):
    """The base run with the six burst outliers from T_BURST on and the seventh fix
    moved by probe_offset [m] to the north-east; returns the seventh fix's NIS and
    how many fixes it added to the navigator's used and rejected counts. grown [m]:
    added to the position sigma (each axis) just before the seventh fix."""
    run = base_run()
    nav = Navigator(nav_config(run))
    fixes = [s for s in run.samples if isinstance(s, GnssFix) and s.t >= T_BURST][:7]
    u = math.sqrt(0.5)
    changed = {id(f): _offset(f, OUTLIER * math.cos(math.radians(a)), OUTLIER * math.sin(math.radians(a)))
               for f, a in zip(fixes[:6], BURST_DIRECTIONS)}
    changed[id(fixes[6])] = _offset(fixes[6], probe_offset * u, probe_offset * u)
    probe_t = fixes[6].t_meas
    out = []
    apply = nav.aiding.apply_fix

    def watched(f, t_now):
        before = (nav.stats["gnss_used"], nav.stats["gnss_rejected"])
        if grown and abs(float(f.t_meas) - probe_t) < 1e-9:
            nav.aiding.flush_covariance()
            nav.kf.inflate(nav.layout.pos, grown)
        apply(f, t_now)
        if abs(float(f.t_meas) - probe_t) < 1e-9:
            out.append((nav.aiding.last_position_nis, nav.stats["gnss_used"] - before[0],
                        nav.stats["gnss_rejected"] - before[1]))

    nav.aiding.apply_fix = watched
    for s in run.samples:
        nav.feed(changed.get(id(s), s))
        if s.t > probe_t + 1.0:
            break
    assert len(out) == 1
    assert nav.stats["shifts"] == 0 and nav.aiding.monitor.tests >= 3    # the burst: tested, not consistent
    return out[0]


def test_a_burst_member_grown_under_the_gate_is_rejected():
    nis_probe, _, _ = _run(0.2)
    # the probe's offset for a NIS of 15 (z is linear in the fix's offset)
    s = 0.2 * math.sqrt(15.0 / nis_probe)
    nis, used, rejected = _run(s)
    assert 11.3 < nis < 21.1, nis          # inside the ordinary gate, beyond the run's
    assert (used, rejected) == (0, 1)
    # a fix that lies well inside (NIS ~ 1) is taken after the same burst
    nis, used, rejected = _run(0.2 * math.sqrt(1.0 / nis_probe))
    assert nis < 2.0 and (used, rejected) == (1, 0)


def test_a_burst_member_under_the_run_gate_is_rejected_when_the_covariance_has_grown():
    # the position sigma grown by 0.15 m, as a strongly vibrating IMU's does in a 2 s
    # burst: an outlier on the burst's ring (0.42 m out) passes both gates
    nis, used, rejected = _run(0.42, grown=0.15)
    assert nis < 11.3, nis                 # the run's gate alone would take it
    assert (used, rejected) == (0, 1)
    # a good fix (5 cm out) is taken after the same burst with the same covariance
    nis, used, rejected = _run(0.05, grown=0.15)
    assert nis < 1.0 and (used, rejected) == (1, 0)
