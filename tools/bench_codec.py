#!/usr/bin/env python3
"""Throughput of canav's CAN codec: frames decoded and encoded per second.

    python tools/bench_codec.py [--seconds-of-traffic 20] [--runs 7]

Decode: InputDecoder.feed over a realistic mix (100 Hz IMU = ARI + ACCS; 10 Hz
GNSS = 129025 + 129029 fast packet (7 frames) + 129026; 10 Hz wheel speed),
produced by SensorEncoder. Encode: OutputEncoder, every output PGN for each
navigation solution (129029 as 7 frames). The figure is the median of --runs.
Wall-clock and process-CPU-time rates are both printed: on a shared machine the
wall figure includes time spent waiting for a CPU. Targets: a fully loaded 1 Mbit/s bus carries ~8,000 frames/s; log replay must
push 20,000 input frames/s through the whole pipeline, so decode should stay well
under 20 us per frame.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from canav.bus.inputs import InputDecoder  # noqa: E402
from canav.bus.outputs import OutputEncoder  # noqa: E402
from canav.bus.sensors_out import SensorEncoder  # noqa: E402
from canav.guidance.solution import Disengage, GuidanceSolution  # noqa: E402
from canav.nav.solution import NavSolution, NavState  # noqa: E402
from canav.samples import FixMethod, GnssFix, GnssVelocity, ImuSample, SpeedSample  # noqa: E402


def traffic(seconds: float):
    enc = SensorEncoder()
    rng = np.random.default_rng(1)
    frames = []
    for k in range(int(seconds * 100)):
        t = k * 0.01
        frames += enc.imu(ImuSample(t, rng.normal(0, 0.05, 3), np.array([0.1, 0.0, -9.8]) + rng.normal(0, 0.02, 3)))
        if k % 10 == 0:
            lat, lon = math.radians(52.0 + 1e-6 * k), math.radians(5.0)
            frames += enc.gnss(GnssFix(t + 0.002, lat, lon, 10.0, FixMethod.RTK_FIXED, 14, 0.8, 1.3, 3600 + t, 20000))
            frames += enc.velocity(GnssVelocity(t + 0.003, 1.0, 2.5))
            frames += enc.speed(SpeedSample(t + 0.004, 2.5, 1))
    return frames


def bench_decode(frames, runs):
    rates, cpu_rates, samples = [], [], 0
    for _ in range(runs):
        dec = InputDecoder()
        t0, c0 = time.perf_counter(), time.process_time()
        for m in frames:
            samples += len(dec.feed(m))
        rates.append(len(frames) / (time.perf_counter() - t0))
        cpu_rates.append(len(frames) / max(time.process_time() - c0, 1e-9))
    return statistics.median(rates), statistics.median(cpu_rates), samples // runs


def bench_encode(n, runs):
    enc = OutputEncoder(0x2A)
    sols = [NavSolution(t=0.01 * k, state=NavState.NAVIGATING, lat=0.9 + 1e-9 * k, lon=0.1, height=10.0,
                        vel_ned=np.array([2.0, 0.1, 0.0]), roll=0.01, pitch=0.02, yaw=1.0 + 1e-4 * k,
                        rates=np.array([0.0, 0.0, 0.01]), pos_cov_ned=np.eye(3) * 1e-4,
                        euler_std=np.full(3, 1e-3), gnss_age=0.1, fix_method=FixMethod.RTK_FIXED)
            for k in range(n)]
    g = GuidanceSolution(t=0.0, valid=True, xte=0.03, curvature_cmd=0.001, steer_intended=True,
                         disengage=Disengage.NONE)
    rates, cpu_rates, per_sol = [], [], 0
    for _ in range(runs):
        count = 0
        t0, c0 = time.perf_counter(), time.process_time()
        for s in sols:
            count += len(enc.position_rapid(s)) + len(enc.cog_sog(s)) + len(enc.heading(s))
            count += len(enc.rate_of_turn(s)) + len(enc.attitude(s)) + len(enc.vehicle_direction_speed(s))
            count += len(enc.vehicle_position(s)) + len(enc.cross_track(g, s)) + len(enc.guidance_command(g, 0x13))
            count += len(enc.status(s, g)) + len(enc.gnss_position(s, 3600.0, 20000))
        rates.append(count / (time.perf_counter() - t0))
        cpu_rates.append(count / max(time.process_time() - c0, 1e-9))
        per_sol = count // n
    return statistics.median(rates), statistics.median(cpu_rates), per_sol


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds-of-traffic", type=float, default=20.0)
    ap.add_argument("--runs", type=int, default=7)
    args = ap.parse_args(argv)
    frames = traffic(args.seconds_of_traffic)
    rate, cpu, samples = bench_decode(frames, args.runs)
    print(f"decode: {len(frames)} frames -> {samples} samples per run; median over {args.runs} runs: "
          f"{rate:,.0f} frames/s wall ({1e6 / rate:.1f} us/frame), {cpu:,.0f} frames/s of CPU time "
          f"({1e6 / cpu:.1f} us/frame)")
    erate, ecpu, per_sol = bench_encode(2000, args.runs)
    print(f"encode: {per_sol} frames per solution (all output PGNs); median: {erate:,.0f} frames/s wall "
          f"({1e6 / erate:.1f} us/frame, {erate / per_sol:,.0f} solutions/s), {ecpu:,.0f} frames/s of CPU "
          f"time ({1e6 / ecpu:.1f} us/frame)")
    print("(wall time includes waiting for the CPU when other processes load the machine)")
    for name, r, c in (("decode", rate, cpu), ("encode", erate, ecpu)):
        print(f"{name}: {c / 8000:.1f} x (CPU time; {r / 8000:.1f} x wall) the 8,000 frames/s of a fully "
              f"loaded 1 Mbit/s bus; {c / 20000:.1f} x ({r / 20000:.1f} x wall) the 20,000 frames/s replay target")
    return 0


if __name__ == "__main__":
    sys.exit(main())
