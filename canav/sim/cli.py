"""`canav simulate`: simulate a tractor field run with exact truth.

    canav simulate --scenario paper --seed 1 --out run.npz
    canav simulate --scenario outage --seed 3 --candump run.log
    canav simulate --list

Writes the sensor samples and the truth to an .npz file (see
canav/sim/runfile.py for its arrays) and/or the sensor frames as a
candump -L log (ARI + ACCS for the IMU, 129025 + 129029 for GNSS, 65096 for
wheel speed), which `canav replay` and `canav decode` read.
"""

from __future__ import annotations

import argparse
import math
import sys

from canav.samples import GnssFix, ImuSample, SpeedSample


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("simulate", help="simulate a tractor field run (sensor data + truth)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="paper", help="scenario name (see --list)")
    p.add_argument("--seed", type=int, default=1, help="random seed of the sensor errors")
    p.add_argument("--out", help="write samples and truth to this .npz file")
    p.add_argument("--candump", help="write the sensor frames as a candump -L log")
    p.add_argument("--channel", default="can0", help="channel name in the candump log")
    p.add_argument("--t0", type=float, default=0.0, help="offset added to candump timestamps [s]")
    p.add_argument("--imu-rate", type=float, help="IMU rate [Hz] (overrides the scenario)")
    p.add_argument("--passes", type=int, help="number of passes")
    p.add_argument("--pass-length", type=float, help="pass length [m]")
    p.add_argument("--duration", type=float, help="cut the run after this many seconds")
    p.add_argument("--list", action="store_true", help="list the scenarios and exit")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from canav.sim.runfile import save_npz, write_candump
    from canav.sim.scenario import SCENARIOS, scenario, simulate

    if args.list:
        for name, ov in SCENARIOS.items():
            desc = ", ".join(f"{k}={v}" for k, v in ov.items()) or "defaults"
            print(f"{name:14s} {desc}")
        return 0
    if not args.out and not args.candump:
        print("canav simulate: give --out FILE.npz and/or --candump FILE.log", file=sys.stderr)
        return 2
    overrides = {}
    if args.imu_rate is not None:
        overrides["imu_rate"] = args.imu_rate
    if args.passes is not None:
        overrides["passes"] = args.passes
    if args.pass_length is not None:
        overrides["pass_length"] = args.pass_length
    if args.duration is not None:
        overrides["duration"] = args.duration
    try:
        cfg = scenario(args.scenario, seed=args.seed, **overrides)
        sim = simulate(cfg)
    except ValueError as exc:
        print(f"canav simulate: {exc}", file=sys.stderr)
        return 2
    n_imu = len(sim.of_type(ImuSample))
    n_fix = len(sim.of_type(GnssFix))
    n_spd = len(sim.of_type(SpeedSample))
    print(f"scenario {cfg.name} seed {cfg.seed}: {sim.truth.t[-1]:.1f} s, {cfg.passes} passes, "
          f"{n_imu} IMU samples ({cfg.imu_rate:g} Hz), {n_fix} GNSS fixes, {n_spd} speed samples")
    if sim.outages:
        print("outages: " + ", ".join(f"{t0:.1f} s + {d:.0f} s" for t0, d in sim.outages))
    gb = sim.imu_errors.gyro_bias * 180.0 / math.pi
    print(f"gyro bias [deg/s]: {gb[0]:+.3f} {gb[1]:+.3f} {gb[2]:+.3f}")
    if args.out:
        save_npz(sim, args.out)
        print(f"wrote {args.out}")
    if args.candump:
        try:
            n = write_candump(sim, args.candump, channel=args.channel, t_offset=args.t0)
        except ImportError as exc:
            print(f"canav simulate: the CAN encoder is not available ({exc})", file=sys.stderr)
            return 1
        print(f"wrote {n} frames to {args.candump}")
    return 0
