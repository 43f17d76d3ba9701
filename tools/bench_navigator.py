"""Benchmark of canav.nav.navigator.Navigator: CPU time per call.

    python tools/bench_navigator.py [--rate 100] [--scenario short] [--seed 1]

Simulates the scenario, then feeds every sample to a Navigator and prints the
mean process time per Navigator.imu call (with and without the GNSS and speed
calls), over the whole run and over the NAVIGATING part only. A benchmark,
not a test: the figures depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import time

from canav.nav.config import NavConfig
from canav.nav.navigator import Navigator
from canav.nav.solution import NavState
from canav.samples import GnssFix, ImuSample, SpeedSample
from canav.sim.scenario import scenario, simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=100.0, help="IMU rate [Hz]")
    ap.add_argument("--scenario", default="short")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--nhc", choices=("on", "off"), default="on")
    a = ap.parse_args()
    sc = scenario(a.scenario, seed=a.seed, imu_rate=a.rate)
    run = simulate(sc)
    nav = Navigator(NavConfig.from_control_point_levers(sc.imu_lever, sc.antenna_lever, nhc=a.nhc == "on"))
    clock = time.process_time
    t_imu = t_other = 0.0
    n_imu = 0
    t_nav_imu = t_nav_other = 0.0
    n_nav = 0
    for s in run.samples:
        navigating = nav.ins is not None
        c0 = clock()
        if isinstance(s, ImuSample):
            sol = nav.imu(s)
            dt = clock() - c0
            t_imu += dt
            n_imu += 1
            if navigating and sol.state in (NavState.NAVIGATING, NavState.COASTING):
                t_nav_imu += dt
                n_nav += 1
        else:
            if isinstance(s, GnssFix):
                nav.gnss(s)
            elif isinstance(s, SpeedSample):
                nav.speed(s)
            dt = clock() - c0
            t_other += dt
            if navigating:
                t_nav_other += dt
    print(f"scenario {a.scenario} seed {a.seed} IMU {a.rate:g} Hz, NHC {a.nhc}: {n_imu} IMU samples, "
          f"{len(run.samples) - n_imu} other samples")
    print(f"whole run:   imu() {1e6 * t_imu / n_imu:7.1f} us/call; including gnss()/speed(): "
          f"{1e6 * (t_imu + t_other) / n_imu:7.1f} us per IMU sample")
    if n_nav:
        print(f"navigating:  imu() {1e6 * t_nav_imu / n_nav:7.1f} us/call; including gnss()/speed(): "
              f"{1e6 * (t_nav_imu + t_nav_other) / n_nav:7.1f} us per IMU sample")


if __name__ == "__main__":
    main()
