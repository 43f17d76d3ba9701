"""Run the navigator over a simulated run and compare it with truth.

The navigator sees only run.samples (what the CAN layer would give it); the
truth is used here, afterwards, to compute errors:

* cross-track estimation error of the control point: canav's cross-track
  error of the control point (canav.guidance: the terrain-compensated control
  point from the navigator's full attitude, against the field's AB line and
  its swaths) minus the true cross-track error of the true control point
  against the same line, i.e. the error of what the guidance would steer on;
  also the same for the uncompensated antenna projection (no roll/pitch);
* along-track error of the control point, horizontal position errors of the
  navigator's position (the IMU) and of the control point;
* heading, roll and pitch errors (wrapped), yaw-rate error (body z rate w_nb);
* the gyro bias estimate against the true bias (constant + Gauss-Markov) at
  the end of the first pass;
* consistency: NEES of the horizontal position, normalised innovations (NIS)
  of each measurement kind, each with a chi-square verdict (metrics.consistency).

The navigator is fed the run's samples as simulated (`run_navigator`), or,
with `EvalOptions(bus=True)` (`canav evaluate --bus`), the sensors' CAN frames
through the daemon's own Pipeline, as `canav demo` does (`run_through_bus`):
the frames quantise the IMU (ARI 1/128 deg/s, ACCS 0.01 m/s^2) and the GNSS
fix's time is its receive time unless the configuration maps the time of fix.

Statistics are taken "while GNSS is available after convergence": from
`settle` seconds after the tractor starts moving, excluding each outage and
the `after_outage` seconds after it, which are reported separately.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from canav.eval import metrics as M
from canav.eval.progress import bar
from canav.guidance.guidance import Guidance, GuidanceConfig
from canav.guidance.lines import ABLine
from canav.nav import earth
from canav.nav.config import NavConfig
from canav.nav.lever_arm import point_position
from canav.nav.navigator import Navigator
from canav.nav.solution import NavState
from canav.samples import GnssFix
from canav.sim.scenario import SimRun, scenario, simulate

DEG = 180.0 / math.pi

# Geng et al. 2007, Table 2 (their tractor test)
PAPER_TABLE2 = {
    "xtrack_m": {"mean": -0.078, "std": 0.054821},
    "heading_deg": {"mean": -0.143851, "std": 0.522923},
    "yaw_rate_dps": {"mean": 0.192811, "std": 0.232130},
}


@dataclass
class EvalOptions:
    settle: float = 30.0             # s after the start of motion before statistics count
    after_outage: float = 10.0       # s after each outage reported separately
    recovery_threshold: float = 0.03  # m, "back under 3 cm"
    turn_rate: float = math.radians(5.0)  # |yaw rate| above: headland turn
    nhc: bool = True
    nav_overrides: dict = field(default_factory=dict)
    bus: bool = False                # through the sensors' CAN frames and the daemon's Pipeline


def nav_config_for(run: SimRun, nhc: bool = True, **overrides) -> NavConfig:
    """The navigator's configuration for a run: the lever arms as an operator
    would configure them (measured on the tractor) and canav's defaults."""
    cfg = run.config
    return NavConfig.from_control_point_levers(cfg.imu_lever, cfg.antenna_lever, nhc=nhc,
                                               record_innovations=True, **overrides)


@dataclass
class NavTrack:
    """The navigator's outputs after every IMU sample, as arrays."""

    t: np.ndarray
    state: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    h: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray
    rates: np.ndarray
    pos_cov: np.ndarray
    euler_std: np.ndarray
    gyro_bias: np.ndarray
    cp_lat: np.ndarray           # control point from canav.guidance
    cp_lon: np.ndarray
    cp_h: np.ndarray
    xte: np.ndarray              # canav's cross-track error (GuidanceSolution.xte)
    swath: np.ndarray            # the swath it refers to
    along: np.ndarray            # along-track distance on the line (line direction)
    reverse: np.ndarray          # 1.0 while guidance travels against the line's direction
    xte_uncompensated: np.ndarray  # the same from the antenna projection (no roll/pitch)
    swath_uncompensated: np.ndarray
    reverse_uncompensated: np.ndarray
    innovations: list
    gyro_bias_std: np.ndarray = None   # (n, 3) reported 1-sigma of gyro_bias [rad/s], NaN if unknown
    xte_std: np.ndarray = None         # guidance's lateral 1-sigma of the control point [m]
    ant_lat: np.ndarray = None         # the antenna from the solution (lever arm)
    ant_lon: np.ndarray = None
    ant_h: np.ndarray = None
    flags: np.ndarray = None


def _guidance(run: SimRun, nav_cfg: NavConfig, compensated: bool) -> Guidance:
    ln = run.line
    gcfg = GuidanceConfig(swath_width=ln.swath_width, terrain_compensation=compensated,
                          antenna_lever_from_imu=tuple(nav_cfg.imu_to_antenna_b))
    g = Guidance(gcfg, np.asarray(nav_cfg.imu_to_control_b, dtype=float))
    g.set_line(field_line(run))
    return g


def field_line(run: SimRun) -> ABLine:
    """The run's guidance line (first pass, A -> B) as a canav.guidance line."""
    ln = run.line
    return ABLine((ln.lat_a, ln.lon_a, ln.height), (ln.lat_b, ln.lon_b, ln.height), name="field")


def gyro_bias_std(nav: Navigator) -> np.ndarray:
    """The reported 1-sigma of the navigator's gyro bias estimate (constant +
    Gauss-Markov part, with their cross-covariance), NaN while no INS runs."""
    kf = getattr(nav, "kf", None)
    if kf is None:
        return np.full(3, np.nan)
    P, L = kf.P, nav.layout
    bg, gm = L.gyro_bias, L.gyro_markov
    var = np.diag(P[bg, bg]) + np.diag(P[gm, gm]) + 2.0 * np.diag(P[bg, gm])
    return np.sqrt(np.maximum(var, 0.0))


def run_navigator(run: SimRun, nav_cfg: NavConfig | None = None, samples=None) -> NavTrack:
    """Feed the run's samples (or replacements; never its truth) to a fresh
    Navigator in time order, then each solution to canav's guidance on the
    field's line."""
    nav_cfg = nav_cfg or nav_config_for(run)
    nav = Navigator(nav_cfg)
    sols, bstd = [], []
    for smp in (run.samples if samples is None else samples):
        sol = nav.feed(smp)
        if sol is not None:
            sols.append(sol)
            bstd.append(gyro_bias_std(nav))
    return track_from_solutions(run, sols, nav_cfg, list(nav.innovations), np.array(bstd).reshape(-1, 3))


def bus_config_for(run: SimRun, navigation: dict | None = None):
    """The daemon's configuration (canav.service.config) for a simulated run:
    its lever arms, its field line, the simulated sensors' source addresses,
    `navigation` as the YAML section of that name."""
    from canav.service.config import config_from_dict
    from canav.sim.runconfig import run_config_dict
    d = run_config_dict(run, channel="canav-eval")
    if navigation:
        d["navigation"] = dict(navigation)
    return config_from_dict(d)


def run_through_bus(run: SimRun, navigation: dict | None = None) -> NavTrack:
    """The run's samples as the sensors' CAN frames (canav.bus.sensors_out),
    through the daemon's Pipeline (canav.service.pipeline, driven as `canav
    replay` drives it); the solution of every IMU epoch, as `canav demo`
    evaluates it."""
    from canav.bus.sensors_out import SensorEncoder
    from canav.service.pipeline import Pipeline
    from canav.service.replay import run_frames
    cfg = bus_config_for(run, navigation)
    pipe = Pipeline(cfg)
    enc = SensorEncoder()
    sols, bstd = [], []

    def frames():
        epochs = 0
        for smp in run.samples:
            for m in enc.encode(smp):
                yield m
                if pipe.stats.imu_epochs != epochs:
                    epochs = pipe.stats.imu_epochs
                    sols.append(pipe.last_solution)
                    bstd.append(gyro_bias_std(pipe.navigator))

    for _ in run_frames(pipe, frames()):
        pass
    return track_from_solutions(run, sols, cfg.nav_config, list(pipe.navigator.innovations),
                                np.array(bstd).reshape(-1, 3))


def track_from_solutions(run: SimRun, sols: list, nav_cfg: NavConfig, innovations=(),
                         gyro_bias_std=None) -> NavTrack:
    """Arrays of the solutions, with canav's guidance (terrain-compensated,
    and uncompensated for comparison) evaluated on each valid solution."""
    g_comp = _guidance(run, nav_cfg, True)
    g_unc = _guidance(run, nav_cfg, False)
    lever_ant = np.asarray(nav_cfg.imu_to_antenna_b, dtype=float)
    nan8 = (math.nan,) * 8
    nan3 = (math.nan,) * 3
    rows = []
    for sol in sols:
        if sol.valid:
            g = g_comp.update(sol)
            u = g_unc.update(sol)
            extra = ((g.control_lat, g.control_lon, g.control_height, g.xte, float(g.swath),
                      g.along_track, float(g.reverse), g.xte_std) if g.valid else nan8) + (
                (u.xte, float(u.swath), float(u.reverse)) if u.valid else nan3) + point_position(sol, lever_ant)
        else:
            extra = nan8 + nan3 + nan3
        rows.append(extra)
    ex = np.array(rows, dtype=float).reshape(-1, 14)
    bstd = (np.full((len(sols), 3), np.nan) if gyro_bias_std is None
            else np.asarray(gyro_bias_std, dtype=float).reshape(-1, 3))
    return NavTrack(
        t=np.array([s.t for s in sols]), state=np.array([int(s.state) for s in sols]),
        lat=np.array([s.lat for s in sols]), lon=np.array([s.lon for s in sols]),
        h=np.array([s.height for s in sols]), roll=np.array([s.roll for s in sols]),
        pitch=np.array([s.pitch for s in sols]), yaw=np.array([s.yaw for s in sols]),
        rates=np.array([s.rates for s in sols]).reshape(-1, 3),
        pos_cov=np.array([s.pos_cov_ned for s in sols]).reshape(-1, 3, 3),
        euler_std=np.array([s.euler_std for s in sols]).reshape(-1, 3),
        gyro_bias=np.array([s.gyro_bias for s in sols]).reshape(-1, 3),
        cp_lat=ex[:, 0], cp_lon=ex[:, 1], cp_h=ex[:, 2], xte=ex[:, 3], swath=ex[:, 4],
        along=ex[:, 5], reverse=ex[:, 6], xte_uncompensated=ex[:, 8],
        swath_uncompensated=ex[:, 9], reverse_uncompensated=ex[:, 10], innovations=list(innovations),
        gyro_bias_std=bstd, xte_std=ex[:, 7], ant_lat=ex[:, 11], ant_lon=ex[:, 12], ant_h=ex[:, 13],
        flags=np.array([int(s.flags) for s in sols], dtype=np.int64))


@dataclass
class RunErrors:
    """Errors (estimate minus truth) at every navigator solution, and masks."""

    seed: int
    t: np.ndarray
    valid: np.ndarray
    xte: np.ndarray              # cross-track estimation error of the control point [m]
    xte_uncompensated: np.ndarray
    xte_true: np.ndarray         # true cross-track error against the nearest swath [m]
    along: np.ndarray            # along-track error of the control point (travel direction) [m]
    heading: np.ndarray          # [rad]
    roll: np.ndarray
    pitch: np.ndarray
    yaw_rate: np.ndarray         # [rad/s]
    yaw_rate_true: np.ndarray
    horizontal: np.ndarray       # navigator position (IMU) [m]
    horizontal_cp: np.ndarray    # control point [m]
    nees_h: np.ndarray           # horizontal position NEES (2 dof)
    gnss_mask: np.ndarray        # after convergence, GNSS available, not just after an outage
    turn_mask: np.ndarray        # headland turns
    outages: list                # OutageResult of the navigator position
    outages_cp: list             # OutageResult of the control point
    gyro_bias_error: np.ndarray  # at the end of the first pass [rad/s]
    gyro_bias_true: np.ndarray
    innovations: list
    first_valid: float
    traj_north: np.ndarray = None   # for plots: true control point on the line's plane
    traj_east: np.ndarray = None
    est_north: np.ndarray = None
    est_east: np.ndarray = None
    events: dict = None             # the run's resolved outages, outliers, float spells
    # the reported 1-sigma of each error (for the plots' bands; NaN where not reported)
    state: np.ndarray = None        # NavState of every solution
    xte_std: np.ndarray = None      # lateral sigma of the control point (guidance)
    heading_std: np.ndarray = None
    roll_std: np.ndarray = None
    pitch_std: np.ndarray = None
    yaw_rate_std: np.ndarray = None  # gyro-bias sigma (z) and the configured gyro white noise
    horizontal_std: np.ndarray = None  # sqrt(trace) of the horizontal position covariance
    gyro_bias_est: np.ndarray = None  # (n, 3) [rad/s]
    gyro_bias_ref: np.ndarray = None  # (n, 3) the true bias
    gyro_bias_std: np.ndarray = None  # (n, 3) reported sigma
    pass_times: list = None
    zoom: dict = None               # a stretch of one pass on the line's frame (plots.plot_zoom)


def compare(run: SimRun, track: NavTrack, opt: EvalOptions | None = None) -> RunErrors:
    opt = opt or EvalOptions()
    tr = run.truth.at(track.t)
    n = len(track.t)
    valid = np.isin(track.state, (int(NavState.NAVIGATING), int(NavState.COASTING)))
    ln = run.line
    line = field_line(run)
    y_true = np.empty(n); s_true = np.empty(n)
    pe = np.full((n, 2), np.nan); pt = np.empty((n, 2))
    for i in range(n):
        p = line.to_plane(float(tr.cp_lat[i]), float(tr.cp_lon[i]), float(tr.cp_h[i]))
        ref = line.reference(p)
        y_true[i], s_true[i] = ref.y, ref.s
        pt[i] = p
        if math.isfinite(track.cp_lat[i]):
            pe[i] = line.to_plane(float(track.cp_lat[i]), float(track.cp_lon[i]), float(track.cp_h[i]))
    # the true cross-track error against the swath and in the travel direction
    # canav's guidance uses (so that both refer to the same line and sign; a
    # wrong direction would need a heading error near 90 deg, which shows in
    # the heading error); where guidance has no solution, the true direction
    travel = tr.yaw + np.where(tr.speed < 0.0, math.pi, 0.0)
    against_true = np.abs(M.wrap_angle(travel - line.heading)) > math.pi / 2
    against = np.where(np.isfinite(track.reverse), track.reverse > 0.5, against_true)
    def true_xte(swath, reverse):
        k = np.where(np.isfinite(swath), swath, np.floor(y_true / ln.swath_width + 0.5))
        ag = np.where(np.isfinite(reverse), reverse > 0.5, against_true)
        return np.where(ag, -1.0, 1.0) * (y_true - k * ln.swath_width)

    xte_true = true_xte(track.swath, track.reverse)
    xte = track.xte - xte_true
    xte_ua = track.xte_uncompensated - true_xte(track.swath_uncompensated, track.reverse_uncompensated)
    along = np.where(against, -1.0, 1.0) * (track.along - s_true)

    def horiz(lat, lon, h, tlat, tlon, th):
        out = np.full(n, np.nan)
        for i in np.nonzero(valid & np.isfinite(lat))[0]:
            d = earth.geodetic_difference_ned(float(lat[i]), float(lon[i]), float(h[i]),
                                              float(tlat[i]), float(tlon[i]), float(th[i]))
            out[i] = math.hypot(d[0], d[1])
        return out

    d_ned = np.full((n, 3), np.nan)
    for i in np.nonzero(valid)[0]:
        d_ned[i] = earth.geodetic_difference_ned(float(track.lat[i]), float(track.lon[i]), float(track.h[i]),
                                                 float(tr.lat[i]), float(tr.lon[i]), float(tr.h[i]))
    horizontal = M.horizontal_error(d_ned)
    horizontal_cp = horiz(track.cp_lat, track.cp_lon, track.cp_h, tr.cp_lat, tr.cp_lon, tr.cp_h)
    nees_h = M.nees(d_ned[:, :2], track.pos_cov[:, :2, :2])

    def masked(x):
        return np.where(valid, x, np.nan)

    heading = masked(M.angle_error(track.yaw, tr.yaw))
    roll = masked(M.angle_error(track.roll, tr.roll))
    pitch = masked(M.angle_error(track.pitch, tr.pitch))
    yaw_rate = masked(track.rates[:, 2] - tr.w_nb[:, 2])

    t_motion = run.pass_times[0][0]
    gnss_mask = valid & (track.t >= t_motion + opt.settle)
    for t0, d in run.outages:
        gnss_mask &= ~((track.t >= t0) & (track.t < t0 + d + opt.after_outage))
    turn_mask = np.abs(tr.w_nb[:, 2]) > opt.turn_rate

    t_end1 = run.pass_times[0][1]
    i1 = min(int(np.searchsorted(track.t, t_end1)), n - 1)
    gb_true = run.truth.at(track.t[i1]).gyro_bias
    gb_err = track.gyro_bias[i1] - gb_true if valid[i1] else np.full(3, np.nan)
    first_valid = float(track.t[valid][0]) if valid.any() else math.nan
    eul = np.where(valid[:, None], track.euler_std, np.nan)
    gb_std = track.gyro_bias_std if track.gyro_bias_std is not None else np.full((n, 3), np.nan)
    dt_imu = 1.0 / float(run.config.imu_rate)
    n_cfg = float(getattr(getattr(nav_config_for(run), "imu", None), "gyro_noise", math.nan))
    yaw_rate_std = np.where(valid, np.sqrt(gb_std[:, 2] ** 2 + n_cfg ** 2 / dt_imu), np.nan)
    horizontal_std = np.where(valid, np.sqrt(track.pos_cov[:, 0, 0] + track.pos_cov[:, 1, 1]), np.nan)
    return RunErrors(
        seed=run.config.seed, t=track.t, valid=valid, xte=xte, xte_uncompensated=xte_ua,
        xte_true=xte_true, along=along, heading=heading, roll=roll, pitch=pitch,
        yaw_rate=yaw_rate, yaw_rate_true=tr.w_nb[:, 2], horizontal=horizontal,
        horizontal_cp=horizontal_cp, nees_h=nees_h, gnss_mask=gnss_mask, turn_mask=turn_mask,
        outages=M.outage_errors(track.t, horizontal, run.outages, opt.after_outage, opt.recovery_threshold),
        outages_cp=M.outage_errors(track.t, horizontal_cp, run.outages, opt.after_outage,
                                   opt.recovery_threshold),
        gyro_bias_error=np.asarray(gb_err, dtype=float), gyro_bias_true=np.asarray(gb_true, dtype=float),
        innovations=track.innovations, first_valid=first_valid,
        traj_north=pt[:, 0], traj_east=pt[:, 1], est_north=pe[:, 0], est_east=pe[:, 1],
        events={"outages": list(run.outages), "outliers": list(run.outliers),
                "float_spells": list(run.float_spells)},
        state=track.state, xte_std=track.xte_std, heading_std=eul[:, 2], roll_std=eul[:, 0],
        pitch_std=eul[:, 1], yaw_rate_std=yaw_rate_std, horizontal_std=horizontal_std,
        gyro_bias_est=track.gyro_bias, gyro_bias_ref=tr.gyro_bias, gyro_bias_std=gb_std,
        pass_times=list(run.pass_times), zoom=_zoom(run, track, tr, line))


def _zoom(run: SimRun, track: NavTrack, tr, line: ABLine, half: float = 10.0) -> dict:
    """A stretch of `2 half` seconds in the middle of the second pass (the first
    when there is one) on the line's frame (s along the line, y right of it
    [m]): the true and estimated control point and antenna, the GNSS fixes the
    navigator got, and the swath line nearest to the truth there."""
    k = 1 if len(run.pass_times) > 1 else 0
    t0, t1 = run.pass_times[k]
    tc = 0.5 * (t0 + t1)
    m = (track.t >= tc - half) & (track.t <= tc + half)

    def sy(lat, lon, h):
        out = np.full((len(lat), 2), np.nan)
        for i in range(len(lat)):
            if math.isfinite(lat[i]):
                r = line.reference(line.to_plane(float(lat[i]), float(lon[i]), float(h[i])))
                out[i] = (r.s, r.y)
        return out

    fixes = [f for f in run.samples if isinstance(f, GnssFix) and tc - half <= f.t <= tc + half]
    cp_true = sy(tr.cp_lat[m], tr.cp_lon[m], tr.cp_h[m])
    k_swath = float(np.round(np.nanmedian(cp_true[:, 1]) / run.line.swath_width)) if m.any() else 0.0
    return {"t": track.t[m], "pass": k, "swath_y": k_swath * run.line.swath_width,
            "cp_true": cp_true, "cp_est": sy(track.cp_lat[m], track.cp_lon[m], track.cp_h[m]),
            "ant_true": sy(tr.ant_lat[m], tr.ant_lon[m], tr.ant_h[m]),
            "ant_est": sy(track.ant_lat[m], track.ant_lon[m], track.ant_h[m]),
            "fixes": sy(np.array([f.lat for f in fixes]), np.array([f.lon for f in fixes]),
                        np.array([f.height for f in fixes])),
            "fix_t": np.array([f.t for f in fixes])}


# --------------------------------------------------------------------------- summary
def _pool(errs: list[RunErrors], name: str, mask_name: str | None = "gnss_mask", extra=None):
    parts = []
    for e in errs:
        x = getattr(e, name)
        m = np.ones(len(x), dtype=bool) if mask_name is None else getattr(e, mask_name).copy()
        if extra is not None:
            m &= extra(e)
        parts.append(x[m])
    return np.concatenate(parts) if parts else np.empty(0)


def summarise(errs: list[RunErrors]) -> dict:
    """Pooled statistics over runs (one run per seed), in report units:
    metres, degrees, degrees per second."""
    s = {}
    s["seeds"] = [e.seed for e in errs]
    s["samples"] = int(sum(int(np.sum(e.gnss_mask)) for e in errs))
    s["xtrack_m"] = M.error_stats(_pool(errs, "xte")).to_dict()
    s["xtrack_straight_m"] = M.error_stats(_pool(errs, "xte", extra=lambda e: ~e.turn_mask)).to_dict()
    s["xtrack_turns_m"] = M.error_stats(_pool(errs, "xte", extra=lambda e: e.turn_mask)).to_dict()
    s["xtrack_uncompensated_m"] = M.error_stats(_pool(errs, "xte_uncompensated")).to_dict()
    s["along_turns_m"] = M.error_stats(_pool(errs, "along", extra=lambda e: e.turn_mask)).to_dict()
    s["heading_deg"] = M.error_stats(_pool(errs, "heading")).scaled(DEG).to_dict()
    s["roll_deg"] = M.error_stats(_pool(errs, "roll")).scaled(DEG).to_dict()
    s["pitch_deg"] = M.error_stats(_pool(errs, "pitch")).scaled(DEG).to_dict()
    s["yaw_rate_dps"] = M.error_stats(_pool(errs, "yaw_rate")).scaled(DEG).to_dict()
    s["horizontal_m"] = M.error_stats(_pool(errs, "horizontal")).to_dict()
    s["horizontal_cp_m"] = M.error_stats(_pool(errs, "horizontal_cp")).to_dict()
    outs = [o for e in errs for o in e.outages]
    outs_cp = [o for e in errs for o in e.outages_cp]
    s["outages"] = [dict(seed=e.seed, **o.to_dict()) for e in errs for o in e.outages]
    if outs:
        s["outage_max_during_m"] = float(np.nanmax([o.max_during for o in outs]))
        s["outage_max_after_m"] = float(np.nanmax([o.max_after for o in outs]))
        s["outage_recovery_s"] = float(np.max([o.recovery_time for o in outs]))
        s["outage_cp_max_during_m"] = float(np.nanmax([o.max_during for o in outs_cp]))
        s["outage_cp_recovery_s"] = float(np.max([o.recovery_time for o in outs_cp]))
        # heading during outages and the time after them
        def in_out(e):
            m = np.zeros(len(e.t), dtype=bool)
            for o in e.outages:
                m |= (e.t >= o.t_start) & (e.t < o.t_start + o.duration)
            return m
        s["outage_heading_deg"] = M.error_stats(_pool(errs, "heading", None, in_out)).scaled(DEG).to_dict()
        s["outage_xtrack_m"] = M.error_stats(_pool(errs, "xte", None, in_out)).to_dict()
        s["outage_along_m"] = M.error_stats(_pool(errs, "along", None, in_out)).to_dict()
        n_eff = sum(M.effective_samples(e.nees_h[e.valid & in_out(e)]) for e in errs)
        s["outage_nees_h"] = M.consistency(_pool(errs, "nees_h", "valid", in_out), 2, n_eff=n_eff).to_dict()
    gb = np.array([e.gyro_bias_error for e in errs]) * DEG
    s["gyro_bias_error_dps"] = {"max_abs": float(np.nanmax(np.abs(gb))) if gb.size else math.nan,
                                "per_seed": gb.tolist()}
    # errors are correlated in time: the NEES mean is judged on the independent
    # draws the series are worth (metrics.effective_samples, per run)
    n_eff = sum(M.effective_samples(e.nees_h[e.gnss_mask]) for e in errs)
    s["nees_h"] = M.consistency(_pool(errs, "nees_h"), 2, n_eff=n_eff).to_dict()
    kinds: dict[str, list] = {}
    for e in errs:
        for row in e.innovations:
            kind, nis, dof = row[1], row[2], row[3]
            if nis is not None and math.isfinite(nis) and dof:
                kinds.setdefault((kind, int(dof)), []).append(float(nis))
    s["nis"] = {f"{k}({d})": M.consistency(v, d).to_dict() for (k, d), v in sorted(kinds.items())}
    s["first_valid_s"] = [e.first_valid for e in errs]
    return s


@dataclass
class Evaluation:
    scenario: str
    nhc: bool
    imu_rate: float
    summary: dict
    runs: list                       # RunErrors per seed
    sim_runs: list = field(default_factory=list)   # SimRun per seed (kept for plots)
    bus: bool = False                # through the CAN frames and the daemon's Pipeline


def parse_seeds(text: str) -> list[int]:
    """'1-10' or '1,3,5' or '4' -> list of seeds."""
    out: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        if "-" in part[1:]:
            a, b = part.split("-", 1) if not part.startswith("-") else part[1:].split("-", 1)
            a, b = int(a), int(b)
            if b < a:
                raise ValueError(f"seed range {part!r} is empty")
            out.extend(range(a, b + 1))
        else:
            out.append(int(part))
    if not out:
        raise ValueError("no seeds given")
    return out


def evaluate_run(run: SimRun, opt: EvalOptions | None = None) -> RunErrors:
    """Navigate one simulated run (samples or, with opt.bus, its CAN frames) and
    compare with its truth."""
    opt = opt or EvalOptions()
    if opt.bus:
        track = run_through_bus(run, {"nhc": opt.nhc, **opt.nav_overrides})
    else:
        track = run_navigator(run, nav_config_for(run, nhc=opt.nhc, **opt.nav_overrides))
    return compare(run, track, opt)


def evaluate(name: str, seeds, opt: EvalOptions | None = None, keep_runs: bool = False,
             **scenario_overrides) -> Evaluation:
    """Simulate the named scenario for each seed, run the navigator, compare
    (a progress bar per seed on a terminal: canav.eval.progress)."""
    opt = opt or EvalOptions()
    errs, sims = [], []
    cfg = None
    seeds = [int(x) for x in seeds]
    for seed in bar(seeds, f"{name}{' (bus)' if opt.bus else ''}"):
        cfg = scenario(name, seed=seed, **scenario_overrides)
        run = simulate(cfg)
        errs.append(evaluate_run(run, opt))
        if keep_runs:
            sims.append(run)
    return Evaluation(scenario=name, nhc=opt.nhc, imu_rate=cfg.imu_rate if cfg else math.nan,
                      summary=summarise(errs), runs=errs, sim_runs=sims, bus=opt.bus)
