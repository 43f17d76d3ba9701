"""Closed-loop guidance run: the simulator's tractor steered by canav.

The kinematic bicycle model (canav.sim.vehicle, steering-actuator lag and
limits) drives on rolling terrain; its truth feeds the sensor models
(canav.sim.sensors: the paper-grade MEMS IMU, RTK GNSS); the samples go
through canav's Navigator; each navigation solution goes through canav's
Guidance, whose curvature command steers the vehicle in the next control
step. The navigator and guidance never see the truth; the truth is used only
to score the run.

The run: a stationary alignment, a straight run-up parallel to the line at
`start_offset` (2 m) to its side, engagement as soon as guidance is ready
(line acquisition), then `passes` parallel passes of an AB line. Headland
turns are scripted (open-loop constant-curvature half circles driven by the
estimated heading, guidance disengaged) and guidance is re-engaged on the
next swath; to keep the turn radius above the vehicle's minimum with 6 m
swaths, the passes are worked in the order 0, 2, 4, 1, 3, 5 (every turn
spans two or three swaths).

Scores: true cross-track error of the control point on the straight parts
(from `settle_distance` after each engagement to the pass end), acquisition
distance and overshoot from the start offset, and the control point's
cross-track *estimation* error, terrain-compensated and uncompensated
(antenna projected vertically), against the truth.

    python -m canav.sim.closed_loop --out report/closed-loop [--quick]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from canav.guidance.control_point import antenna_projection
from canav.guidance.guidance import Guidance, GuidanceConfig
from canav.guidance.lines import ABLine, Swaths, SwathTracker
from canav.guidance.solution import Disengage
from canav.nav.attitude import wrap_pi
from canav.nav.config import NavConfig
from canav.nav.navigator import Navigator
from canav.samples import GnssFix, ImuSample, SpeedSample
from canav.sim.kinematics import Terrain
from canav.sim.sensors import GnssConfig, GnssModel, ImuConfig, ImuModel, SpeedConfig, SpeedModel
from canav.sim.vehicle import BicycleVehicle, VehicleConfig


@dataclass
class ClosedLoopConfig:
    seed: int = 1
    lat0: float = math.radians(-33.9)          # point A
    lon0: float = math.radians(151.2)
    h0: float = 40.0
    heading: float = math.radians(30.0)        # line A -> B
    passes: int = 6
    pass_length: float = 150.0                 # [m]
    swath_width: float = 6.0
    pass_order: tuple | None = None            # default: even swaths, then odd (see module doc)
    pass_speeds: tuple = (3.0, 2.0, 4.0, 2.5, 3.5, 3.0)   # [m/s], cycled
    turn_speed: float = 2.0
    terrain_slope_deg: float = 5.0
    terrain_seed: int = 7
    stationary_time: float = 30.0
    start_offset: float = 2.0                  # [m] right of the line at the start
    run_up: float = 80.0                       # [m] start before A
    first_engage_delay: float = 15.0           # [s] of valid navigation at speed before the first engagement
    settle_distance: float = 20.0              # [m] after engagement, excluded from the straight statistics
    control_rate: float = 10.0                 # [Hz] steering command rate (PGN 44288 at 100 ms)
    imu_rate: float = 10.0
    gnss_rate: float = 10.0
    imu_lever: tuple = (0.5, 0.0, -1.0)        # control point -> IMU, body FRD [m]
    antenna_lever: tuple = (1.5, 0.0, -3.0)    # control point -> antenna, body FRD [m]
    wheel_speed: bool = False
    max_time: float = 3600.0
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    gnss: GnssConfig = field(default_factory=GnssConfig)


@dataclass
class ClosedLoopResult:
    config: ClosedLoopConfig
    log: dict                 # arrays over control steps
    metrics: dict


def _order(cfg: ClosedLoopConfig) -> list[int]:
    if cfg.pass_order is not None:
        return [int(k) for k in cfg.pass_order]
    return list(range(0, cfg.passes, 2)) + list(range(1, cfg.passes, 2))


class _Run:
    def __init__(self, cfg: ClosedLoopConfig):
        self.cfg = cfg
        c = cfg
        self.terrain = Terrain.rolling(c.terrain_slope_deg, seed=c.terrain_seed, h0=c.h0)
        h_a = float(self.terrain.height(0.0, 0.0))
        b_dir = np.array([math.cos(c.heading), math.sin(c.heading)])
        self.line = ABLine((c.lat0, c.lon0, h_a), _far(c.lat0, c.lon0, h_a, c.heading, c.pass_length),
                           name="field")
        self.b_dir = b_dir
        gcfg = dataclasses.replace(c.guidance, swath_width=c.swath_width)
        self.l_cp = -np.asarray(c.imu_lever, dtype=float)
        self.l_ant = np.asarray(c.antenna_lever, dtype=float) - np.asarray(c.imu_lever, dtype=float)
        self.guidance = Guidance(gcfg, self.l_cp)
        self.guidance.set_line(self.line)
        self.nav = Navigator(NavConfig.from_control_point_levers(c.imu_lever, c.antenna_lever))
        rng = np.random.default_rng(c.seed)
        self.imu = ImuModel(dataclasses.replace(c.imu, rate=c.imu_rate), np.random.default_rng(rng.integers(2**63)))
        self.gnss = GnssModel(dataclasses.replace(c.gnss, rate=c.gnss_rate), np.random.default_rng(rng.integers(2**63)))
        self.spd = SpeedModel(SpeedConfig(enabled=c.wheel_speed), np.random.default_rng(rng.integers(2**63)))
        # start: run_up before A, start_offset to the right of the line
        right = np.array([-b_dir[1], b_dir[0]])
        p0 = -c.run_up * b_dir + c.start_offset * right
        lat_s, lon_s, _ = self.line.to_geodetic(p0)
        self.vehicle = BicycleVehicle(c.vehicle, self.terrain, lat_s, lon_s, c.imu_lever, c.antenna_lever,
                                      north=float(p0[0]), east=float(p0[1]), yaw=c.heading)
        sw = Swaths(c.swath_width)
        self.true_trk = SwathTracker(self.line, sw)
        self.unc_trk = SwathTracker(self.line, sw)
        self.kappa = 0.0
        self.sol = None
        self.g = None
        self.rows: list[tuple] = []

    def step(self, speed_cmd: float, phase: int, pass_no: int, engaged_wanted: bool) -> None:
        c = self.cfg
        truth = self.vehicle.step(self.kappa, 1.0 / c.control_rate, speed_cmd)
        samples = [*self.imu.process(truth), *self.gnss.process(truth)]
        if c.wheel_speed:
            samples += self.spd.process(truth)
        samples.sort(key=lambda s: s.t)
        for s in samples:
            if isinstance(s, ImuSample):
                self.sol = self.nav.imu(s)
                self.g = self.guidance.update(self.sol)
            elif isinstance(s, GnssFix):
                self.nav.gnss(s)
            elif isinstance(s, SpeedSample):
                self.nav.speed(s)
        g = self.guidance
        if engaged_wanted and not g.engaged and self.g is not None and self.g.disengage == Disengage.NOT_ENGAGED:
            g.engage(True)
            self.g = g.update(self.sol)
        if not engaged_wanted and g.engaged:
            g.engage(False)
        if phase != 1:   # not turning: the guidance command steers
            self.kappa = self.g.curvature_cmd if (self.g is not None and self.g.steer_intended) else 0.0
        # score against the truth at the end of the step
        i = -1
        k = g.tracker.active if g.tracker.locked is None else g.tracker.locked
        self.true_trk.pick(k)
        tt = self.true_trk.locate(float(truth.cp_lat[i]), float(truth.cp_lon[i]), float(truth.yaw[i]))
        est_xte = unc_xte = math.nan
        if self.g is not None and self.g.valid and self.sol is not None:
            est_xte = self.g.xte
            self.unc_trk.pick(k)
            up = antenna_projection(self.sol, self.l_ant, self.l_cp)
            travel = self.sol.yaw
            unc_xte = self.unc_trk.locate(up.lat, up.lon, travel).xte
        p = self.line.to_plane(float(truth.cp_lat[i]), float(truth.cp_lon[i]))
        self.rows.append((float(truth.t[i]), float(p[0]), float(p[1]), tt.xte, tt.along_track,
                          est_xte, unc_xte, float(truth.roll[i]), float(truth.speed[i]),
                          self.kappa, self.vehicle.curvature, phase, pass_no, k,
                          bool(self.g.steer_intended) if self.g else False,
                          int(self.g.disengage) if self.g else -1))


def _far(lat, lon, h, heading, dist):
    from canav.nav.earth import LocalFrame
    f = LocalFrame(lat, lon, h)
    return f.to_geodetic([dist * math.cos(heading), dist * math.sin(heading), 0.0])


COLUMNS = ("t", "north", "east", "xte_true", "along", "xte_est", "xte_unc", "roll", "speed",
           "kappa_cmd", "kappa", "phase", "pass_no", "swath", "intended", "disengage")
# phase: 0 stationary / run-up / straight, 1 headland turn


def run_closed_loop(cfg: ClosedLoopConfig | None = None) -> ClosedLoopResult:
    cfg = cfg or ClosedLoopConfig()
    r = _Run(cfg)
    order = _order(cfg)
    if sorted(order) != sorted(set(order)) or len(order) < 1:
        raise ValueError(f"pass order {order} must list distinct swaths")
    # alignment at standstill
    while r.vehicle.t < cfg.stationary_time:
        r.step(0.0, 0, -1, False)
    direction = 1   # +1 along the line's direction, -1 against
    events = []
    for n, k in enumerate(order):
        speed = cfg.pass_speeds[n % len(cfg.pass_speeds)]
        r.guidance.pick_swath(k)
        t_engage = None
        t_ready = None
        while True:
            want = True
            if n == 0:
                # the operator engages the first pass once the solution has
                # settled at working speed (the acquisition test starts there)
                ok = r.sol is not None and r.sol.valid and abs(r.vehicle.speed - speed) < 0.05 * speed
                t_ready = (t_ready or r.vehicle.t) if ok else None
                want = t_ready is not None and r.vehicle.t - t_ready >= cfg.first_engage_delay
                want = want or r.guidance.engaged
            r.step(speed, 0, n, want)
            if t_engage is None and r.guidance.engaged:
                t_engage = r.vehicle.t
                events.append({"pass": n, "swath": k, "t_engage": t_engage})
            g = r.g
            if t_engage is not None and g is not None and g.valid and g.distance_to_end <= 0.0:
                break
            if r.vehicle.t > cfg.max_time:
                raise RuntimeError("closed loop did not finish within max_time (guidance never engaged?)")
        events[-1]["t_end"] = r.vehicle.t
        if n == len(order) - 1:
            break
        # headland turn: a half circle to the next swath, open loop
        k_next = order[n + 1]
        lateral = (k_next - k) * cfg.swath_width * direction   # + right of the travel direction
        kappa_turn = 2.0 / lateral
        r.guidance.engage(False)
        r.kappa = kappa_turn
        target = wrap_pi(cfg.heading + (0.0 if direction < 0 else math.pi))
        lag_turn = abs(kappa_turn) * cfg.turn_speed * cfg.vehicle.steer_tau   # heading still to come
        while True:
            r.step(cfg.turn_speed, 1, n, False)
            if r.sol is not None and r.sol.valid and abs(wrap_pi(r.sol.yaw - target)) <= lag_turn:
                break
            if r.vehicle.t > cfg.max_time:
                raise RuntimeError("headland turn did not finish")
        r.kappa = 0.0
        direction = -direction
    log = {name: np.array([row[i] for row in r.rows]) for i, name in enumerate(COLUMNS)}
    metrics = _score(cfg, log, events)
    return ClosedLoopResult(cfg, log, metrics)


def _distance(log, i0, i1):
    n, e = log["north"][i0:i1 + 1], log["east"][i0:i1 + 1]
    return np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(n), np.diff(e)))])


def _score(cfg: ClosedLoopConfig, log: dict, events: list) -> dict:
    t = log["t"]
    straight = np.zeros(len(t), bool)
    per_pass = []
    for ev in events:
        i0 = int(np.searchsorted(t, ev["t_engage"]))
        i1 = int(np.searchsorted(t, ev["t_end"]))
        d = _distance(log, i0, i1)
        sel = np.arange(i0, i1 + 1)[d >= cfg.settle_distance]
        straight[sel] = True
        x = log["xte_true"][sel]
        per_pass.append({"pass": ev["pass"], "swath": ev["swath"],
                         "speed": float(np.mean(log["speed"][sel])) if len(sel) else math.nan,
                         "mean_cm": 100 * float(np.mean(x)) if len(x) else math.nan,
                         "std_cm": 100 * float(np.std(x)) if len(x) else math.nan,
                         "n": int(len(x))})
    x = log["xte_true"][straight]
    est_err = (log["xte_est"] - log["xte_true"])[straight]
    unc_err = (log["xte_unc"] - log["xte_true"])[straight]
    h_ant = -cfg.antenna_lever[2]
    roll_off = h_ant * np.sin(log["roll"][straight])
    # acquisition of the first pass from the start offset
    ev = events[0]
    i0 = int(np.searchsorted(t, ev["t_engage"]))
    i1 = int(np.searchsorted(t, ev["t_end"]))
    d = _distance(log, i0, i1)
    e = log["xte_true"][i0:i1 + 1]
    e0 = e[0]
    inside = np.abs(e) < 0.10
    first_in = float(d[np.argmax(inside)]) if inside.any() else math.inf
    outside = np.nonzero(~inside)[0]
    settled = float(d[outside[-1] + 1]) if len(outside) and outside[-1] + 1 < len(d) else (
        0.0 if not len(outside) else math.inf)
    overshoot = float(max(0.0, np.max(-np.sign(e0) * e)))
    return {
        "straight": {"n": int(len(x)), "mean_cm": 100 * float(np.mean(x)), "std_cm": 100 * float(np.std(x)),
                     "p95_abs_cm": 100 * float(np.percentile(np.abs(x), 95)),
                     "max_abs_cm": 100 * float(np.max(np.abs(x)))},
        "acquisition": {"start_offset_m": float(e0), "first_within_10cm_m": first_in,
                        "settled_within_10cm_m": settled, "overshoot_cm": 100 * overshoot},
        "estimation": {"compensated_mean_cm": 100 * float(np.nanmean(est_err)),
                       "compensated_std_cm": 100 * float(np.nanstd(est_err)),
                       "uncompensated_mean_cm": 100 * float(np.nanmean(unc_err)),
                       "uncompensated_std_cm": 100 * float(np.nanstd(unc_err)),
                       "uncompensated_rms_cm": 100 * float(np.sqrt(np.nanmean(unc_err ** 2))),
                       "roll_offset_rms_cm": 100 * float(np.sqrt(np.mean(roll_off ** 2))),
                       "uncompensated_minus_roll_offset_std_cm": 100 * float(np.nanstd(unc_err - roll_off)),
                       "max_roll_deg": float(np.degrees(np.max(np.abs(log["roll"][straight]))))},
        "passes": per_pass,
        "duration_s": float(t[-1]),
    }


def plot(result: ClosedLoopResult, out: Path) -> list[Path]:
    """PNG plots of the run (needs matplotlib; returns the files written)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    log, cfg = result.log, result.config
    out.mkdir(parents=True, exist_ok=True)
    files = []
    fig, ax = plt.subplots(figsize=(7, 7))
    ax.plot(log["east"], log["north"], lw=0.8, label="control point (truth)")
    for k in range(cfg.passes):
        a = k * cfg.swath_width * np.array([-math.sin(cfg.heading), math.cos(cfg.heading)])
        b = a + cfg.pass_length * np.array([math.cos(cfg.heading), math.sin(cfg.heading)])
        ax.plot([a[1], b[1]], [a[0], b[0]], "k--", lw=0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title("closed loop: path and swath lines")
    ax.legend(loc="best")
    files.append(out / "closed_loop_map.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)

    fig, axs = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    m = log["phase"] == 0
    x = np.where(m, log["xte_true"], np.nan)
    axs[0].plot(log["t"], 100 * x, lw=0.7)
    axs[0].set_ylabel("true xte [cm]")
    axs[0].set_ylim(-15, 15)
    axs[0].grid(True)
    axs[1].plot(log["t"], 100 * np.where(m, log["xte_est"] - log["xte_true"], np.nan), lw=0.7,
                label="compensated")
    axs[1].plot(log["t"], 100 * np.where(m, log["xte_unc"] - log["xte_true"], np.nan), lw=0.7,
                label="antenna projection")
    axs[1].set_ylabel("xte estimation error [cm]")
    axs[1].legend(loc="best")
    axs[1].grid(True)
    axs[2].plot(log["t"], np.degrees(log["roll"]), lw=0.7, label="roll [deg]")
    axs[2].plot(log["t"], 10 * log["kappa"], lw=0.7, label="curvature x10 [1/m]")
    axs[2].legend(loc="best")
    axs[2].set_xlabel("t [s]")
    axs[2].grid(True)
    fig.tight_layout()
    files.append(out / "closed_loop_xte.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)

    t = log["t"]
    i0 = int(np.argmax(log["intended"] > 0))
    i1 = min(len(t) - 1, i0 + int(40.0 * cfg.control_rate))
    d = _distance(log, i0, i1)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(d, 100 * log["xte_true"][i0:i1 + 1])
    ax.axhline(10, color="r", lw=0.5)
    ax.axhline(-10, color="r", lw=0.5)
    ax.axvline(15, color="k", lw=0.5, ls="--")
    ax.set_xlabel("distance since engagement [m]")
    ax.set_ylabel("true xte [cm]")
    ax.set_title("line acquisition from a %.1f m offset" % cfg.start_offset)
    ax.grid(True)
    files.append(out / "closed_loop_acquisition.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    return files


def quick_config(cfg: ClosedLoopConfig | None = None) -> ClosedLoopConfig:
    """Two short passes (swaths 0 and 2) with one headland turn: the test's run."""
    return dataclasses.replace(cfg or ClosedLoopConfig(), passes=2, pass_order=(0, 2), pass_length=60.0,
                               stationary_time=20.0, run_up=70.0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m canav.sim.closed_loop", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=None, help="directory for closed_loop_metrics.json and the PNG plots")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--imu-rate", type=float, default=10.0)
    ap.add_argument("--pass-length", type=float, default=150.0)
    ap.add_argument("--terrain-slope", type=float, default=5.0, help="largest terrain slope [deg]")
    ap.add_argument("--quick", action="store_true", help="two short passes")
    a = ap.parse_args(argv)
    cfg = ClosedLoopConfig(seed=a.seed, imu_rate=a.imu_rate, pass_length=a.pass_length,
                           terrain_slope_deg=a.terrain_slope)
    if a.quick:
        cfg = quick_config(cfg)
    res = run_closed_loop(cfg)
    print(json.dumps(res.metrics, indent=2))
    if a.out is not None:
        a.out.mkdir(parents=True, exist_ok=True)
        (a.out / "closed_loop_metrics.json").write_text(json.dumps(res.metrics, indent=2))
        try:
            files = plot(res, a.out)
        except ImportError:
            print("matplotlib not installed: no plots", file=sys.stderr)
        else:
            for f in files:
                print(f"wrote {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
