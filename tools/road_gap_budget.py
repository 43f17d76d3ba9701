"""Error budget of the road profile's GNSS gaps (issue 10 item 1), from the
simulator's truth: an evaluation script, the navigator never sees truth.

For every gap it prints, at the gap's start, the heading error, the velocity
error in the vehicle's axes, the accelerometer and gyro bias errors (estimated
minus true), the process noise in use, the R scales, and at the gap's end the
horizontal error split into along-track and lateral of the true travel
direction, beside the first-order predictions of the along-track part
(dv_x T + b_x T^2 / 2) and the lateral part (integral of v dpsi).

    python tools/road_gap_budget.py [--seed 1] [--short]
"""

from __future__ import annotations

import argparse
import math

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--short", action="store_true")
    ap.add_argument("--detail", action="store_true")
    ap.add_argument("--world", action="append", default=[], help="World field=VALUE fixed (python literal)")
    ap.add_argument("--gaps", type=int, default=99)
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--step", type=int, default=100)
    ap.add_argument("--set", action="append", default=[], help="navigation.KEY=VALUE (python literal)")
    a = ap.parse_args(argv)
    import ast
    import dataclasses

    from canav.demo import sensor_frames
    from canav.eval.realworld import _scenario, operator_config
    from canav.nav import earth
    from canav.service.pipeline import Pipeline
    from canav.service.replay import run_frames
    from canav.sim.scenario import simulate

    sc = _scenario("road", a.seed, a.short)
    if a.world:
        wf = dict(sc.world_fixed)
        for kv in a.world:
            k, v = kv.split("=", 1)
            wf[k] = ast.literal_eval(v)
        sc = sc.replace(world_fixed=wf)
    run = simulate(sc)
    cfg = operator_config(run)
    for kv in a.set:
        k, v = kv.split("=", 1)
        nc = cfg.nav_config
        if "." in k:
            sec, key = k.split(".", 1)
            nc = dataclasses.replace(nc, **{sec: dataclasses.replace(getattr(nc, sec), **{key: ast.literal_eval(v)})})
        else:
            nc = dataclasses.replace(nc, **{k: ast.literal_eval(v)})
        cfg = dataclasses.replace(cfg, nav_config=nc)
    pipe = Pipeline(cfg)
    frames = sensor_frames(run)
    rec = []
    epochs = 0

    def feed():
        nonlocal epochs
        for m in frames:
            yield m
            if pipe.stats.imu_epochs != epochs:
                epochs = pipe.stats.imu_epochs
                s = pipe.last_solution
                nav = pipe.navigator
                rs = {k: v.scale for k, v in nav.aiding.r_scale.items()}
                rec.append((s, nav.noise.gyro_noise, nav.noise.accel_noise, rs, dict(nav.stats),
                            tuple(round(math.degrees(x), 2) for x in nav.rotation.residual)))

    list(run_frames(pipe, feed()))
    t = np.array([r[0].t for r in rec])
    tr = run.truth.at(t)
    ie = run.imu_errors
    w = run.world
    print(f"seed {a.seed}: world gyro x{w.gyro_noise_factor:.1f} accel x{w.accel_noise_factor:.1f} "
          f"vib gyro {np.degrees(w.gyro_vibration_rms)} deg/s accel {w.accel_vibration_rms} m/s2 "
          f"mount {np.degrees(w.mount)} deg")
    print(f"  true accel bias {ie.accel_bias} scale {ie.accel_scale}  gyro bias {np.degrees(ie.gyro_bias)} deg/s"
          f" scale {ie.gyro_scale}")
    D = 180 / math.pi
    print(f"  f_idle {w.f_idle:.2f} f_work {w.f_work:.2f}")
    summary = []
    for (t0, d) in run.outages[a.first:a.gaps]:
        i0 = int(np.searchsorted(t, t0))
        i1 = int(np.searchsorted(t, t0 + d)) - 1
        s0, g0, a0, rs0, st0, mnt0 = rec[i0]
        s1, *_, st1, _ = rec[i1]
        yaw_t = tr.yaw[i0]
        dpsi = math.remainder(s0.yaw - yaw_t, 2 * math.pi)
        c, sn = math.cos(yaw_t), math.sin(yaw_t)
        dv = np.asarray(s0.vel_ned) - tr.vel_ned[i0]
        dv_b = (c * dv[0] + sn * dv[1], -sn * dv[0] + c * dv[1])
        gb_true = run.truth.gyro_bias[np.searchsorted(run.truth.t, t0)]
        # horizontal error at the end, split along / lateral of the true travel direction at the end
        dn = earth.geodetic_difference_ned(s1.lat, s1.lon, s1.height, tr.lat[i1], tr.lon[i1], tr.h[i1])
        ye = math.atan2(tr.vel_ned[i1][1], tr.vel_ned[i1][0])
        along = math.cos(ye) * dn[0] + math.sin(ye) * dn[1]
        lat = -math.sin(ye) * dn[0] + math.cos(ye) * dn[1]
        # heading error history in the gap
        hs = np.array([math.remainder(rec[i][0].yaw - tr.yaw[i], 2 * math.pi) for i in range(i0, i1 + 1)])
        v = tr.speed[i0:i1 + 1]
        tt = t[i0:i1 + 1]
        lat_pred = float(np.trapezoid(v * hs, tt))
        summary.append(math.hypot(dn[0], dn[1]))
        print(f"gap {t0:.0f}+{d:.0f}s: |e|end {math.hypot(dn[0], dn[1]):.2f} m along {along:+.2f} lateral {lat:+.2f}"
              f" | lateral from v*dpsi {lat_pred:+.2f}")
        print(f"   start: dpsi {dpsi * D:+.3f} deg (std {s0.euler_std[2] * D:.3f}), dv body x {dv_b[0]:+.3f} y {dv_b[1]:+.3f}"
              f" m/s, speed {tr.speed[i0]:.1f}..{tr.speed[i1]:.1f} (min {v.min():.1f} max {v.max():.1f})")
        print(f"   dpsi end {hs[-1] * D:+.3f} deg; accel bias est {np.round(s0.accel_bias, 4)} true {np.round(ie.accel_bias, 4)};"
              f" gyro bias err z {(s0.gyro_bias[2] - gb_true[2]) * D:+.4f} deg/s")
        print(f"   Q gyro {g0 * D:.4f} deg/s/rtHz accel {a0:.4f} m/s2/rtHz; R scales {rs0}; "
              f"nhc used {st1['nhc_used'] - st0['nhc_used']} rej {st1['nhc_rejected'] - st0['nhc_rejected']} "
              f"zupt {st1['zupt'] - st0['zupt']}  mount {mnt0}")
        # error in the gap over time (every 3 s)
        row = []
        for k in range(i0, i1 + 1, 300):
            s = rec[k][0]
            e = earth.geodetic_difference_ned(s.lat, s.lon, s.height, tr.lat[k], tr.lon[k], tr.h[k])
            ye = math.atan2(tr.vel_ned[k][1], tr.vel_ned[k][0]) if tr.speed[k] > 0.5 else tr.yaw[k]
            row.append(f"{t[k] - t0:4.0f}s:{math.cos(ye) * e[0] + math.sin(ye) * e[1]:+.2f}/{-math.sin(ye) * e[0] + math.cos(ye) * e[1]:+.2f}")
        print("   along/lateral:", " ".join(row))
        if a.detail:
            for k in range(i0, i1 + 1, a.step):
                s = rec[k][0]
                ye = tr.yaw[k]
                dv = np.asarray(s.vel_ned) - tr.vel_ned[k]
                fx = math.cos(ye) * dv[0] + math.sin(ye) * dv[1]
                print(f"     {t[k]-t0:5.1f}s v {tr.speed[k]:5.2f} dvx {fx:+.3f} dvD {dv[2]:+.3f} droll {(s.roll-tr.roll[k])*D:+.3f}"
                      f" dpitch {(s.pitch-tr.pitch[k])*D:+.3f} dyaw {math.remainder(s.yaw-tr.yaw[k], 2*math.pi)*D:+.3f}"
                      f" ba {np.round(s.accel_bias, 3)} pitch {tr.pitch[k]*D:+.2f} flags {int(s.flags):#x} st {int(s.state)}")
    print(f"SUMMARY {' '.join(a.set + a.world)}: end-of-gap errors {np.round(summary, 2)} median {np.median(summary):.2f} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
