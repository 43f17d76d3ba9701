"""`canav postprocess IN.log --config FILE --out OUT`: the smoothed track of a log.

1. Forward: the log through the daemon's Pipeline (canav.post.logrun.run_log,
   exactly `canav replay`), with a FilterRecorder on its navigator and the GNSS
   latency mapped with the whole log's minimum delay (canav.post.latency).
2. Backward: the Rauch-Tung-Striebel smoother over the recorded error-state
   filter (canav.post.smoother), applied to every forward solution at the IMU
   rate (canav.post.smoothing). Derivation: docs/derivations/smoother.md.
3. Output, from the smoothed solutions:
   * OUT.log: candump -L with the navigation PGNs canav sends (position rapid,
     COG/SOG, GNSS position, heading, rate of turn, attitude, cross-track,
     vehicle position / direction-speed) at the configured rates, from the
     configured source address, so every decoder of canav's output reads it.
     Not written: the Guidance System Command (a steering command of the past
     must never reach a bus) and the status PGN (it describes the live daemon);
   * OUT.csv: every IMU epoch: smoothed position, velocity, attitude, sensor
     errors (every named block of the error state) with their 1-sigma, and the
     forward position and heading beside them;
   * OUT.geojson: the smoothed track (LineString) and one Point per
     `geojson_interval` seconds with its sigmas.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from canav.bus.outputs import OutputEncoder
from canav.nav.solution import NavState
from canav.post.latency import seed_whole_log_latency
from canav.post.logrun import LogRun, run_log
from canav.post.recorder import FilterRecorder
from canav.post.smoothing import NAV_BLOCKS, SmoothedTrack, smooth_solutions
from canav.service.config import Config, load_line
from canav.bus.candump import CandumpWriter
from canav.userfiles import AtomicOutput

# outputs written from the smoothed solution (config.outputs.rates names)
OUTPUTS = ("position_rapid", "cog_sog", "gnss_position", "heading", "rate_of_turn", "attitude",
           "cross_track", "vehicle_direction_speed", "vehicle_position")
_DEG = 180.0 / math.pi


def output_paths(stem: str | Path) -> list[Path]:
    stem = Path(stem)
    return [stem.with_name(stem.name + ext) for ext in (".log", ".csv", ".geojson")]


@dataclass
class PostResult:
    forward: LogRun
    track: SmoothedTrack
    forward_solutions: list
    outputs: list = field(default_factory=list)
    frames_out: int = 0
    fix_delay_min: float | None = None   # whole-log minimum of t_receive - time of fix (None: online)

    def report(self) -> str:
        tr = self.track
        n_s = int(np.sum(tr.smoothed))
        f = self.forward
        return (f"{f.frames_in} frames ({f.log_seconds:.1f} s of log), {len(self.forward_solutions)} solutions, "
                f"{n_s} smoothed over {tr.n_steps} covariance steps ({tr.n_unlinked} not linked: filter "
                f"restarts, resets); GNSS latency from "
                + ("the whole log" if self.fix_delay_min is not None else "the online estimate")
                + f"; forward in {f.wall_seconds:.1f} s; wrote "
                + ", ".join(str(p) for p in self.outputs))


class _Rate:
    """Due times of one output at `rate` on the solutions' time (taken at the
    first epoch at most `early` before the due time, as the pipeline does)."""

    def __init__(self, rate: float, early: float) -> None:
        self.period = 1.0 / rate
        self.early = min(early, 0.5 * self.period)
        self.due: float | None = None

    def take(self, t: float) -> bool:
        if self.due is None or t >= self.due - self.early or self.due - t > 2.0 * self.period:
            nxt = self.due + self.period if self.due is not None and t >= self.due - self.early else t + self.period
            self.due = nxt if nxt > t else t + self.period
            return True
        return False


def encode_solutions(sols: list, config: Config) -> list:
    """The navigation frames of the smoothed solutions (see the module doc)."""
    from canav.guidance.guidance import Guidance
    rates = config.outputs.rates
    t = np.array([s.t for s in sols], dtype=float)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.1
    sched = {n: _Rate(getattr(rates, n), 0.5 * dt) for n in OUTPUTS if getattr(rates, n) > 0}
    prio = {int(k): int(v) for k, v in config.outputs.priorities.items()}
    enc = OutputEncoder(config.node.preferred_address, priorities=prio)
    guidance = Guidance(config.guidance_config, np.asarray(config.nav_config.imu_to_control_b, float))
    line = load_line(config)
    if line is not None:
        guidance.set_line(line)
    g = None
    out = []
    for sol in sols:
        due = [n for n, s in sched.items() if s.take(sol.t)]
        if not due:
            continue
        frames = []
        for name in due:
            if name == "cross_track":
                g = guidance.update(sol)
                frames += enc.cross_track(g, sol)
            elif name == "gnss_position":
                frames += enc.gnss_position(sol, utc_seconds=sol.t)
            else:
                frames += getattr(enc, name)(sol)
        for m in frames:
            m.timestamp = sol.t
        out += frames
    return out


def _fmt(x: float, nd: int) -> str:
    return "" if x is None or not math.isfinite(x) else f"{x:.{nd}f}"


def write_csv(path: Path, fwd: list, track: SmoothedTrack) -> None:
    b = track.blocks
    extra = [k for k in b if k not in NAV_BLOCKS]
    head = ["t", "state", "smoothed", "lat_deg", "lon_deg", "height_m", "vel_n", "vel_e", "vel_d",
            "roll_deg", "pitch_deg", "yaw_deg", "sigma_n_m", "sigma_e_m", "sigma_d_m", "sigma_vel_n", "sigma_vel_e",
            "sigma_vel_d", "sigma_roll_deg", "sigma_pitch_deg", "sigma_yaw_deg",
            "gyro_bias_x_dps", "gyro_bias_y_dps", "gyro_bias_z_dps", "sigma_gyro_bias_x_dps",
            "sigma_gyro_bias_y_dps", "sigma_gyro_bias_z_dps", "accel_bias_x", "accel_bias_y", "accel_bias_z",
            "sigma_accel_bias_x", "sigma_accel_bias_y", "sigma_accel_bias_z"]
    for k in extra:
        w = b[k].stop - b[k].start
        head += [f"err_{k}_{i}" for i in range(w)] + [f"sigma_{k}_{i}" for i in range(w)]
    head += ["fwd_lat_deg", "fwd_lon_deg", "fwd_height_m", "fwd_yaw_deg", "fwd_sigma_n_m", "fwd_sigma_e_m"]
    sig = track.sigma
    with open(path, "w", encoding="ascii", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(head)
        for j, (f, s) in enumerate(zip(fwd, track.solutions)):
            sm = bool(track.smoothed[j])
            pc = np.asarray(s.pos_cov_ned, dtype=float)
            vs = np.asarray(s.vel_std, dtype=float)
            es = np.asarray(s.euler_std, dtype=float)
            gb = np.asarray(s.gyro_bias, dtype=float)
            ab = np.asarray(s.accel_bias, dtype=float)
            sg = track.gyro_bias_sigma[j] if sm else np.full(3, np.nan)
            sa = sig[j, b["accel_bias"]] if sm else np.full(3, np.nan)
            row = [f"{s.t:.6f}", NavState(int(s.state)).name, "1" if sm else "0",
                   _fmt(math.degrees(s.lat), 9), _fmt(math.degrees(s.lon), 9), _fmt(s.height, 4)]
            row += [_fmt(float(v), 4) for v in s.vel_ned]
            row += [_fmt(math.degrees(a), 4) for a in (s.roll, s.pitch, s.yaw)]
            row += [_fmt(math.sqrt(max(float(pc[i, i]), 0.0)), 4) for i in range(3)]
            row += [_fmt(float(v), 4) for v in vs] + [_fmt(math.degrees(float(v)), 4) for v in es]
            row += [_fmt(math.degrees(float(v)), 5) for v in gb] + [_fmt(math.degrees(float(v)), 5) for v in sg]
            row += [_fmt(float(v), 5) for v in ab] + [_fmt(float(v), 5) for v in sa]
            for k in extra:
                sl = b[k]
                width = sl.stop - sl.start
                if sm:
                    row += [f"{float(v):.6g}" for v in track.err[j, sl]] + [f"{float(v):.6g}" for v in sig[j, sl]]
                else:
                    row += [""] * (2 * width)
            fpc = np.asarray(f.pos_cov_ned, dtype=float)
            row += [_fmt(math.degrees(f.lat), 9), _fmt(math.degrees(f.lon), 9), _fmt(f.height, 4),
                    _fmt(math.degrees(f.yaw), 4), _fmt(math.sqrt(max(float(fpc[0, 0]), 0.0)), 4),
                    _fmt(math.sqrt(max(float(fpc[1, 1]), 0.0)), 4)]
            w.writerow(row)


def write_geojson(path: Path, track: SmoothedTrack, interval: float = 1.0) -> None:
    line, points = [], []
    t_next = -math.inf
    for j, s in enumerate(track.solutions):
        if not (track.smoothed[j] and s.valid):
            continue
        if s.t < t_next - 1e-9:
            continue
        t_next = s.t + interval
        pc = np.asarray(s.pos_cov_ned, dtype=float)
        a, bb, d = float(pc[0, 0]), float(pc[0, 1]), float(pc[1, 1])
        semi = math.sqrt(max(0.5 * (a + d) + math.sqrt(0.25 * (a - d) ** 2 + bb * bb), 0.0))
        xyz = [round(math.degrees(s.lon), 9), round(math.degrees(s.lat), 9), round(s.height, 4)]
        line.append(xyz)
        points.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": xyz},
                       "properties": {"t": round(s.t, 3), "state": NavState(int(s.state)).name,
                                      "sigma_h_m": round(semi, 4),
                                      "sigma_n_m": round(math.sqrt(max(a, 0.0)), 4),
                                      "sigma_e_m": round(math.sqrt(max(d, 0.0)), 4),
                                      "sigma_up_m": round(math.sqrt(max(float(pc[2, 2]), 0.0)), 4),
                                      "heading_deg": round(math.degrees(s.yaw), 4),
                                      "sigma_heading_deg": round(math.degrees(float(s.euler_std[2])), 4)}})
    feats = []
    if len(line) >= 2:
        feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": line},
                      "properties": {"name": "canav smoothed track", "interval_s": interval}})
    doc = {"type": "FeatureCollection", "features": feats + points}
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, separators=(",", ":"))
        fh.write("\n")


def postprocess(input_path: str | Path, config: Config, out_stem: str | Path,
                geojson_interval: float = 1.0, channel: str | None = None) -> PostResult:
    """Forward pipeline, smoother, and the three outputs (see the module doc)."""
    rec = FilterRecorder()
    sols: list = []

    def hook(nav):
        rec.attach(nav)
        imu = nav.imu

        def imu_rec(s):
            sol = imu(s)
            sols.append(sol)
            rec.count_solution()
            return sol
        nav.imu = imu_rec

    d_min = []
    fwd = run_log(input_path, config, None, channel=channel, navigator_hook=hook,
                  pipeline_hook=lambda pipe: d_min.append(seed_whole_log_latency(pipe, input_path)))
    if fwd.frames_in == 0:
        raise ValueError("no CAN frames in the log")
    nav = fwd.pipeline.navigator
    nav.settle()
    track = smooth_solutions(sols, rec, nav.layout)
    log_p, csv_p, geo_p = output_paths(out_stem)
    frames = encode_solutions(track.solutions, config)
    ch = channel or config.bus.channel
    with AtomicOutput(log_p) as out:          # renamed into place when complete
        writer = CandumpWriter(out.fh, channel=ch)
        for m in frames:
            writer.on_message_received(m)
    write_csv(csv_p, sols, track)
    write_geojson(geo_p, track, geojson_interval)
    fwd.pipeline = None            # the result travels between processes in a batch
    return PostResult(fwd, track, sols, [log_p, csv_p, geo_p], len(frames), d_min[0] if d_min else None)
