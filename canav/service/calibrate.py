"""`canav calibrate LOG`: the IMU's noise from a recorded log; `canav calibrate --roll LOG`:
the mount roll and pitch from two stands 180 deg apart.

    canav calibrate idle.log [--config canav.yaml] [--plot allan.png]
    canav calibrate --roll turn.log [--config canav.yaml]

Noise: the log's stationary stretches (canav.nav.noise_estimate.stationary_segments;
engine running is what you want: vibration is part of the noise the filter must
carry) give per axis the standard deviation at the sampling rate, the ARI/ACCS
quantisation removed, and from it the equivalent white density sigma sqrt(dt)
that `navigation.imu.gyro_noise` / `accel_noise` mean; the Allan deviation of the
longest stretch gives the angle / velocity random walk (the -1/2 slope) and the
bias instability. The YAML block to paste is printed last.

Roll: stand still (>= 20 s), turn on the spot by 180 deg, stand still again. The
mean accelerometer of the two stands separates the mount's roll and pitch from
the ground's slope (docs/nav-ins.md, "Mount calibration"); the printed
`vehicle.imu_rotation` keeps the configured yaw.

The log is decoded with the configuration's IMU axis mapping and sources (the
defaults without --config). Exit status 2 with one line for a bad file or argument
or a log without what the calibration needs.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

_DEG = math.pi / 180.0


class CalibrationError(Exception):
    """A log that cannot be calibrated (the message says why)."""


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("calibrate", help="IMU noise (Allan deviation) or mount roll from a log",
                              description=__doc__.split("\n\n")[1],
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", help="candump -L log (or any python-can log format)")
    p.add_argument("--config", help="YAML configuration (IMU axis mapping, sources, imu_rotation)")
    p.add_argument("--roll", action="store_true", help="mount roll/pitch from stand, 180 deg turn, stand")
    p.add_argument("--plot", help="write the Allan deviation plot to this PNG")
    p.add_argument("--min-stand", type=float, default=10.0, help="shortest stationary stretch used [s]")
    p.set_defaults(func=_main)


# ---------------------------------------------------------------------------- reading

def read_imu_log(path: str | Path, config=None) -> dict:
    """IMU samples (t, gyro, accel; body axes of the slot mapping, SI) and the GNSS
    speed (t, speed from consecutive fixes, or 129026 SOG) of a log."""
    import can

    from canav.bus.errors import DecodeError
    from canav.bus.inputs import InputConfig, InputDecoder
    from canav.bus.logread import LogError
    from canav.nav import earth
    from canav.samples import GnssFix, GnssVelocity, ImuSample
    from canav.service.replay import read_log

    if config is not None:
        from canav.service.config import input_config
        icfg = config.input_config if config.input_config is not None else input_config(config.sensors)
        # the speed from consecutive fixes wants their time of fix where the receive
        # clock allows it (as without a configuration), not the receive time's jitter
        icfg = dataclasses.replace(icfg, fix_time_latency=True)
    else:
        icfg = InputConfig()
    dec = InputDecoder(icfg)
    t, g, a, st, sp = [], [], [], [], []
    last_fix = None
    p = Path(path)
    if not p.is_file():
        raise CalibrationError(f"{path}: no such file")
    try:
        frames, _scan = read_log(p)
        for msg in frames:
            try:
                samples = dec.feed(msg)
            except DecodeError:
                continue
            for s_ in samples:
                if isinstance(s_, ImuSample):
                    gy = np.asarray(s_.gyro, float)
                    ac = np.asarray(s_.accel, float)
                    if int(s_.flags) & 0x7F or not (np.isfinite(gy).all() and np.isfinite(ac).all()):
                        continue
                    t.append(float(s_.t))
                    g.append(gy)
                    a.append(ac)
                elif isinstance(s_, GnssVelocity) and s_.sog is not None:
                    st.append(float(s_.t))
                    sp.append(float(s_.sog))
                elif isinstance(s_, GnssFix):
                    tm = float(s_.t_meas if s_.t_meas is not None else s_.t)
                    if last_fix is not None and 0.0 < tm - last_fix[0] <= 2.0:
                        d = earth.geodetic_difference_ned(s_.lat, s_.lon, 0.0, last_fix[1], last_fix[2], 0.0)
                        st.append(tm)
                        sp.append(math.hypot(d[0], d[1]) / (tm - last_fix[0]))
                    last_fix = (tm, s_.lat, s_.lon)
    except (OSError, ValueError, LogError, can.CanError) as exc:
        raise CalibrationError(f"{path}: cannot read as a CAN log: {exc}") from None
    if len(t) < 20:
        raise CalibrationError(f"{path}: {len(t)} complete IMU samples (ARI + ACCS); nothing to calibrate")
    order = np.argsort(np.asarray(t), kind="stable")
    so = np.argsort(np.asarray(st), kind="stable") if st else np.zeros(0, int)
    return dict(t=np.asarray(t)[order], gyro=np.asarray(g)[order], accel=np.asarray(a)[order],
                speed_t=np.asarray(st, float)[so], speed=np.asarray(sp, float)[so])


def _resolutions() -> tuple[float, float]:
    """ARI and ACCS resolution [rad/s, m/s^2] from the DBC."""
    from canav.bus import j1939 as J
    from canav.bus.dbc import default_index
    ix = default_index()
    gs = ix.codec(J.PGN_ARI).signal("PitchRate")
    as_ = ix.codec(J.PGN_ACCS).signal("LateralAcc")
    return float(gs.scale) * gs.si_factor, float(as_.scale) * as_.si_factor


# ---------------------------------------------------------------------------- noise

def noise_report(data: dict, min_stand: float = 10.0) -> dict:
    """Per-axis noise of the stationary stretches of `data` (read_imu_log)."""
    from canav.nav.noise_estimate import (allan_deviation, block_density, fit_allan, quantisation_variance,
                                          stationary_segments)
    t, g, a = data["t"], data["gyro"], data["accel"]
    segs = stationary_segments(t, g, a, min_length=min_stand, speed_t=data["speed_t"], speed=data["speed"])
    if not segs:
        raise CalibrationError(f"no stationary stretch of at least {min_stand:g} s in the log "
                               "(stand still with the engine running)")
    rg, ra = _resolutions()
    vg, va, n_tot, dofs, dts = np.zeros(3), np.zeros(3), 0, 0, []
    bg2, ba2, nb = np.zeros(3), np.zeros(3), 0
    for i0, i1 in segs:
        b_g = block_density(t[i0:i1], g[i0:i1])
        b_a = block_density(t[i0:i1], a[i0:i1])
        if b_g is not None and b_a is not None:
            bg2 += b_g ** 2 * (i1 - i0)
            ba2 += b_a ** 2 * (i1 - i0)
            nb += i1 - i0
        vg += np.var(g[i0:i1], axis=0, ddof=1) * (i1 - i0 - 1)
        va += np.var(a[i0:i1], axis=0, ddof=1) * (i1 - i0 - 1)
        dofs += i1 - i0 - 1
        n_tot += i1 - i0
        dts.append(np.diff(t[i0:i1]))
    dt = float(np.median(np.concatenate(dts)))
    vg = np.maximum(vg / dofs - quantisation_variance(rg), 0.0)
    va = np.maximum(va / dofs - quantisation_variance(ra), 0.0)
    i0, i1 = max(segs, key=lambda s: s[1] - s[0])
    tau_g, ad_g = allan_deviation(g[i0:i1] - g[i0:i1].mean(axis=0), dt)
    tau_a, ad_a = allan_deviation(a[i0:i1] - a[i0:i1].mean(axis=0), dt)
    fits_g = [fit_allan(tau_g, ad_g[:, k]) for k in range(3)]
    fits_a = [fit_allan(tau_a, ad_a[:, k]) for k in range(3)]
    if nb == 0:
        raise CalibrationError("the stationary stretches are too short for the low-frequency noise "
                               "(20 blocks of 0.1 s at least)")
    return dict(segments=[(float(t[s0]), float(t[s1 - 1])) for s0, s1 in segs], samples=n_tot, dt=dt,
                gyro_std=np.sqrt(vg), accel_std=np.sqrt(va),
                gyro_density=np.sqrt(vg * dt), accel_density=np.sqrt(va * dt),
                gyro_block=np.sqrt(bg2 / nb), accel_block=np.sqrt(ba2 / nb),
                allan=dict(tau_g=tau_g, adev_g=ad_g, tau_a=tau_a, adev_a=ad_a),
                fits_g=fits_g, fits_a=fits_a)


def format_noise(rep: dict) -> str:
    axes = "xyz"
    lines = [f"stationary stretches: {len(rep['segments'])} "
             + ", ".join(f"{a:.1f}-{b:.1f} s" for a, b in rep["segments"])
             + f"; {rep['samples']} samples at {1.0 / rep['dt']:.1f} Hz"]
    lines.append("std: per sample (vibration included); sample density: std sqrt(dt); filter density: from "
                 "0.1/0.5 s block means (what integrates)")
    lines.append("axis  gyro std [deg/s]  sample dens.  filter dens. [deg/s/rtHz]  ARW (Allan)  bias inst. [deg/s]")
    for k in range(3):
        f = rep["fits_g"][k]
        lines.append(f"  {axes[k]}   {rep['gyro_std'][k] / _DEG:12.4f}  {rep['gyro_density'][k] / _DEG:12.5f}"
                     f"  {rep['gyro_block'][k] / _DEG:12.5f}  {f.random_walk / _DEG:23.5f}"
                     f"  {f.bias_instability / _DEG:12.5f}")
    lines.append("axis  accel std [m/s^2] sample dens.  filter dens. [m/s^2/rtHz] VRW (Allan)  bias inst. [m/s^2]")
    for k in range(3):
        f = rep["fits_a"][k]
        lines.append(f"  {axes[k]}   {rep['accel_std'][k]:12.5f}  {rep['accel_density'][k]:12.6f}"
                     f"  {rep['accel_block'][k]:12.6f}  {f.random_walk:23.6f}  {f.bias_instability:12.6f}")
    gn = float(np.max(rep["gyro_block"]))
    an = float(np.max(rep["accel_block"]))
    lines += ["",
              "# paste into the configuration (the largest axis: the filter's model is isotropic; the",
              "# filter density: the noise that integrates, engine harmonics above ~2 Hz excluded; the",
              "# navigator measures it again at every stand and uses the larger of the two)",
              "navigation:",
              "  imu:",
              f"    gyro_noise: {gn:.6g}      # rad/s/sqrt(Hz) = {gn / _DEG:.4f} deg/s/sqrt(Hz)",
              f"    accel_noise: {an:.6g}     # m/s^2/sqrt(Hz)"]
    return "\n".join(lines)


def plot_allan(rep: dict, path: str | Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    al = rep["allan"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    for k, name in enumerate("xyz"):
        ax1.loglog(al["tau_g"], al["adev_g"][:, k] / _DEG, label=f"gyro {name}")
        ax2.loglog(al["tau_a"], al["adev_a"][:, k], label=f"accel {name}")
    ax1.set_xlabel("tau [s]")
    ax1.set_ylabel("Allan deviation [deg/s]")
    ax2.set_xlabel("tau [s]")
    ax2.set_ylabel("Allan deviation [m/s^2]")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.suptitle("canav calibrate: Allan deviation of the longest stationary stretch")
    fig.tight_layout()
    fig.savefig(str(path), dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------- roll

def roll_report(data: dict, yaw_mount: float = 0.0, min_stand: float = 10.0) -> dict:
    """Mount roll/pitch from the first pair of stationary stretches turned ~180 deg apart."""
    from canav.nav.noise_estimate import mount_from_two_stands, stationary_segments
    t, g, a = data["t"], data["gyro"], data["accel"]
    segs = stationary_segments(t, g, a, min_length=min_stand, speed_t=data["speed_t"], speed=data["speed"])
    if len(segs) < 2:
        raise CalibrationError(f"found {len(segs)} stationary stretch(es) of at least {min_stand:g} s; "
                               "--roll needs two: stand, turn on the spot by 180 deg, stand")
    best = None
    for (a0, a1), (b0, b1) in zip(segs[:-1], segs[1:]):
        # heading change between the stands: the bias-corrected vertical rate integrated
        bias = 0.5 * (g[a0:a1].mean(axis=0) + g[b0:b1].mean(axis=0))
        f = a[a0:a1].mean(axis=0)
        down = -f / np.linalg.norm(f)                     # the vertical in IMU axes
        w = (g[a1 - 1:b0 + 1] - bias) @ down
        dpsi = float(np.sum(0.5 * (w[1:] + w[:-1]) * np.diff(t[a1 - 1:b0 + 1])))
        err = abs(abs(dpsi) - math.pi)
        if best is None or err < best[0]:
            best = (err, (a0, a1), (b0, b1), dpsi)
    err, (a0, a1), (b0, b1), dpsi = best
    if err > 30.0 * _DEG:
        raise CalibrationError(f"the turn between the stands was {math.degrees(abs(dpsi)):.0f} deg; "
                               "--roll needs 180 +- 30 deg")
    cal = mount_from_two_stands(a[a0:a1].mean(axis=0), a[b0:b1].mean(axis=0), yaw_mount)
    cal.heading_change = dpsi
    # 1-sigma of the mount angles from the noise of the two means (each angle is a mean of two levellings)
    n1, n2 = a1 - a0, b1 - b0
    s = math.sqrt(np.mean(np.var(a[a0:a1], axis=0)) / n1 + np.mean(np.var(a[b0:b1], axis=0)) / n2)
    return dict(cal=cal, stands=((float(t[a0]), float(t[a1 - 1])), (float(t[b0]), float(t[b1 - 1]))),
                sigma=0.5 * s / 9.81)


def format_roll(rep: dict, yaw_mount: float) -> str:
    c = rep["cal"]
    (s0, e0), (s1, e1) = rep["stands"]
    return "\n".join([
        f"stands {s0:.1f}-{e0:.1f} s and {s1:.1f}-{e1:.1f} s, turned {math.degrees(c.heading_change):.1f} deg "
        f"between them",
        f"mount roll {math.degrees(c.mount_roll):+.3f} deg, pitch {math.degrees(c.mount_pitch):+.3f} deg "
        f"(+- {math.degrees(rep['sigma']):.3f} deg from the noise; an accelerometer bias turns with the "
        f"IMU like the mount: 0.01 m/s^2 adds 0.06 deg)",
        f"ground slope in the first stand: roll {math.degrees(c.ground_roll):+.2f} deg, "
        f"pitch {math.degrees(c.ground_pitch):+.2f} deg (misfit {math.degrees(c.residual):.3f} deg)",
        "",
        "# paste into the configuration (roll, pitch, yaw of the IMU axes in the vehicle frame, deg)",
        "vehicle:",
        f"  imu_rotation: [{math.degrees(c.mount_roll):.3f}, {math.degrees(c.mount_pitch):.3f}, "
        f"{math.degrees(yaw_mount):.3f}]",
    ])


def _main(args) -> int:
    cfg = None
    yaw_mount = 0.0
    if args.config:
        from canav.service.config import ConfigError, load_config
        try:
            cfg = load_config(args.config)
        except ConfigError as exc:
            print(f"canav calibrate: configuration {args.config}: {exc}", file=sys.stderr)
            return 2
        yaw_mount = math.radians(float(getattr(cfg.vehicle, "imu_rotation", [0.0, 0.0, 0.0])[2]))
    if args.min_stand <= 0:
        print("canav calibrate: --min-stand must be > 0", file=sys.stderr)
        return 2
    try:
        data = read_imu_log(args.log, cfg)
        if args.roll:
            rep = roll_report(data, yaw_mount, args.min_stand)
            print(format_roll(rep, yaw_mount))
            return 0
        rep = noise_report(data, args.min_stand)
    except CalibrationError as exc:
        print(f"canav calibrate: {exc}", file=sys.stderr)
        return 2
    if args.plot:
        try:
            plot_allan(rep, args.plot)
        except OSError as exc:
            print(f"canav calibrate: cannot write {args.plot}: {exc.strerror or exc}", file=sys.stderr)
            return 2
    print(format_noise(rep))
    if args.plot:
        print(f"# Allan deviation plot: {args.plot}")
    return 0
