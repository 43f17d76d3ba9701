"""Issue 10's acceptance evaluation: canav at its DEFAULT configuration in a
world that disagrees with its filter (canav.sim.world).

    canav evaluate-real                        # 10 seeds, every case
    canav evaluate-real --seeds 1-3 --jobs 2 --only tractor,road
    canav evaluate-real --short --seeds 1      # the CI-sized run of tests/eval
    python -m canav.eval.realworld --json

Every case simulates its scenario per seed, encodes the sensor samples as the
sensors' CAN frames (canav.demo.sensor_frames), optionally corrupts
frames (canav.sim.faults), and drives canav.service.pipeline.Pipeline with
them exactly as `canav replay` does (canav.service.replay.run_frames): GNSS
latency is a receive-time effect there, mapped by the pipeline's own fix-time
logic. The configuration handed over is what an operator knows: the lever
arms, the sensors' source addresses, the guidance line and, where the
configuration has the key, the roll mount as a calibrated value
(`vehicle.imu_rotation: [roll, 0, 0]` in degrees); nothing else drawn by the
simulator. The only diagnostic switched on is the navigator's innovation
record (NavConfig.record_innovations), which changes nothing it computes.

Figures (pooled over seeds; the largest values are the largest over seeds), each
printed with its threshold and PASS / FAIL; `n/a` where the code does not
expose what is needed (never a made-up value):

tractor   (scenario "tractor": paper field, 100 Hz IMU, vibration, mount,
          noise 3-10 x, unknown 20-120 ms latency, GNSS 10/5/4/1 Hz by seed)
  cross-track estimation error beyond the GNSS's own lateral error: std <= 1.5 cm,
  p95 |e| <= 3 cm, |mean| <= 0.5 cm. "Beyond": from canav's cross-track error of
  the control point minus the true one (canav.eval.evaluate.compare), the
  simulated time-correlated (Gauss-Markov) part of the GNSS error, interpolated
  to the solution's time and projected on the normal of the line to the right of
  the direction of travel, is subtracted (a rigid shift of every fix moves the
  control point by the same vector; no filter can remove it);
  heading error std <= 0.15 deg; along-track error beyond the GNSS's own
  along-track error |mean| <= 1 cm; |horizontal error| <= 3 sqrt(var_N + var_E)
  (the status frame's PositionStd) and |heading error| <= 3 HeadingStd at
  >= 95 % of the epochs. Epochs: valid solutions from 30 s after the start of
  motion (canav.eval.evaluate's GNSS-available mask).
road      ("road": 100 Hz IMU, 4 Hz RTK, 30 ms latency, ten 15 s gaps, sideslip)
  median over all gaps of the largest horizontal error in the gap <= 2 m; mean
  horizontal error while RTK is available (after the 30 s settle, not from a
  gap's start until the first fix after it is received: coast_windows) <= 5 cm;
  longest run of good fixes rejected <= 1 s (a good fix: its simulated
  horizontal error is within 3 sigma of the simulated noise,
  sqrt(2 (white^2 + gm^2)); runs from the navigator's innovation records of
  rejected position fixes, matched to the simulated fixes by time, span
  last - first + one fix interval); inside 3 sigma >= 95 % (all valid epochs
  after the settle, gaps included).
burst     a 2 s burst of 0.5 m outliers, each fix in its own direction: the
  control point moves < 5 cm against the same run without the burst.
step      a genuine 0.3 m step of every fix: followed within 2 s (the control point
  stays within 5 cm of the same run's without the step plus the step from then
  on, for 20 s: as for the burst, the navigation's own error in this world is
  taken out; the time to be within 5 cm of the true control point plus the
  step is printed beside it).
imu-payload, foreign-id   1 % of the IMU's ARI/ACCS frames with a random payload;
  1 % of sensor frames with another sensor's identifier: horizontal error p95
  with RTK <= 5 cm; no output field out of its valid range (every frame canav
  sends decodes, with the DBC codecs, to finite in-range values or n/a); the
  faults reported in the status frame (PGN 65482 carries fault bits, not counts:
  the share of status frames with INPUT_ERRORS, IMU_DEGRADED or IMU_FAULT set
  must be > 0; the decoder's and navigator's counters are printed).
latency   the delay canav takes each fix to have (the pipeline's fix-time
  mapping, canav.service.fix_time, plus the navigator's latency estimate, its
  attribute `gnss_latency` [s]) against that fix's simulated latency, at the
  fixes of the first 2 s from 2 minutes after the start of motion (median):
  within 5 ms. (The mapping takes out the per-fix jitter; the navigator's
  estimate is of the latency floor left, not of the mean latency.) The latency
  sigma the navigator reports and the best any estimator could do on the run
  (canav.eval.latency_bound) are printed beside it; n/a while no estimate is
  exposed.
paper     the clean paper scenario (canav.eval.evaluate, navigator fed directly,
  as its reference figures were measured): cross-track std <= 0.89 cm x 1.1,
  heading std <= 0.085 deg x 1.1.
NEES/NIS  per case: horizontal-position NEES (2 dof) with the reported covariance
  and the NIS of the position fixes: the share above the chi-square 97.5 %
  bound <= 5 % (2.5 % expected; twice that allowed for the samples'
  correlation), the mean printed beside its dof.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from dataclasses import dataclass

import numpy as np

from canav.eval import latency_bound, metrics as M
from canav.eval.evaluate import EvalOptions, compare, parse_seeds, track_from_solutions

DEG = 180.0 / math.pi
LATENCY_ATTRS = ("gnss_latency",)         # the navigator's latency estimate [s] (nav10b)
PAPER_REFERENCE = {"xtrack_std_cm": 0.89, "heading_std_deg": 0.085}
CASES = ("tractor", "road", "burst", "step", "imu-payload", "foreign-id", "paper")
FAULT_FRACTION = 0.01
FAULT_P95 = 0.05          # m, the fault cases' horizontal error p95 target with RTK
NEES_ABOVE_MAX = 0.05


# ----------------------------------------------------------------------------- figures
@dataclass
class Check:
    """One figure beside its threshold: op '<=', '<', '>=', '>', 'info'; value
    None means not available (n/a, no verdict)."""

    case: str
    name: str
    value: float | None
    op: str
    threshold: float | None = None
    unit: str = ""
    note: str = ""

    @property
    def passed(self) -> bool | None:
        if self.op == "info" or self.value is None:
            return None
        v = self.value
        if not math.isfinite(v):
            return False
        return bool({"<=": v <= self.threshold, "<": v < self.threshold,
                     ">=": v >= self.threshold, ">": v > self.threshold}[self.op])

    def line(self) -> str:
        thr = "" if self.op == "info" else f"{self.op} {self.threshold:g}"
        verdict = {True: "PASS", False: "FAIL", None: "    "}[self.passed]
        if self.value is None:
            val = "" if self.op == "info" else "n/a"
        elif not math.isfinite(self.value):
            val = "-"
        else:
            val = f"{self.value:.4g}"
        return f"  {self.name:58s} {val:>10s} {self.unit:6s} {thr:10s} {verdict}  {self.note}"

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["passed"] = self.passed
        if d["value"] is not None:
            d["value"] = float(d["value"]) if math.isfinite(d["value"]) else None
        return d


# ----------------------------------------------------------------------------- the pipeline
def roll_handover_supported() -> bool:
    from canav.service.config import VehicleConfig
    return "imu_rotation" in {f.name for f in dataclasses.fields(VehicleConfig)}


def operator_config(run, navigation: dict | None = None):
    """What the operator configures: lever arms, sources, the line (canav.demo.
    config_for_run), the calibrated roll mount where the key exists, and the
    innovation record for the evaluation; `navigation`: further keys of the
    configuration's navigation section (diagnostics and tests, not the evaluation)."""
    from canav.demo import config_for_run
    sections = {"navigation": {"record_innovations": True, **(navigation or {})}}
    if run.world is not None and roll_handover_supported():
        sections["vehicle"] = {"imu_rotation": [math.degrees(run.world.mount[0]), 0.0, 0.0]}
    return config_for_run(run, **sections)


@dataclass
class PipeRun:
    run: object
    sols: list
    track: object
    errs: object
    out: list                 # frames canav sent
    decoder_stats: dict
    nav_stats: dict
    latency_at_2min: float | None
    gnss_latency_attr: str | None
    latency_error_at_2min: float | None = None   # [s] delay taken minus true, fixes from 2 min on
    latency_std_at_2min: float | None = None


def _latency_attr(nav):
    for name in LATENCY_ATTRS:
        v = getattr(nav, name, None)
        if v is not None:
            return name, v
    return None, None


def pipeline_run(run, frames=None, navigation: dict | None = None) -> PipeRun:
    """The run's frames through canav's pipeline, as `canav replay` drives it;
    the solution of every IMU epoch is kept, with canav's guidance on the line
    (`navigation`: see operator_config)."""
    from canav.demo import sensor_frames
    from canav.service.pipeline import Pipeline
    from canav.service.replay import run_frames
    if frames is None:
        frames = sensor_frames(run)
    cfg = operator_config(run, navigation)
    pipe = Pipeline(cfg)
    sols: list = []
    t_probe = run.pass_times[0][0] + 120.0
    probe = {"value": None, "attr": None}
    epochs = 0
    taken = []          # (t_receive, delay canav takes the fix to have) from t_probe on

    def feed():
        nonlocal epochs
        last = None
        for m in frames:
            yield m
            fl = pipe.fix_time.last
            if fl is not last:
                last = fl
                if fl is not None and fl[0] >= t_probe and fl[0] < t_probe + 2.0:
                    v = getattr(pipe.navigator, LATENCY_ATTRS[0], None)
                    if v is not None:
                        taken.append((fl[0], fl[1] + float(v)))
            if pipe.stats.imu_epochs != epochs:
                epochs = pipe.stats.imu_epochs
                sol = pipe.last_solution
                sols.append(sol)
                if probe["attr"] is None and sol.t >= t_probe:
                    name, v = _latency_attr(pipe.navigator)
                    probe["attr"] = name or ""
                    probe["value"] = None if v is None else float(v)
                    sd = getattr(pipe.navigator, "latency_std", None)
                    probe["std"] = None if sd is None else float(sd)

    out = list(run_frames(pipe, feed()))
    track = track_from_solutions(run, sols, cfg.nav_config, list(pipe.navigator.innovations))
    errs = compare(run, track, EvalOptions())
    return PipeRun(run, sols, track, errs, out, pipe.decoder.stats.summary(), dict(pipe.navigator.stats),
                   probe["value"], probe["attr"] or None, _latency_error(run, taken), probe.get("std"))


def _latency_error(run, taken) -> float | None:
    """Median over the fixes in `taken` of (delay canav takes the fix to have) -
    (its simulated latency); the fixes matched by receive time (simulated t_meas +
    latency, the frame's time)."""
    g = run.gnss_truth
    if not taken or len(g["t_meas"]) == 0:
        return None
    t_rx = g["t_meas"] + g["latency"]
    errs = []
    for t, d in taken:
        i = int(np.argmin(np.abs(t_rx - t)))
        if abs(t_rx[i] - t) < 0.02:       # the fast packet's last frame: within a few ms of the fix's time
            errs.append(d - float(g["latency"][i]))
    return float(np.median(errs)) if errs else None


# ----------------------------------------------------------------------------- truth helpers
def gnss_own_error(run, t) -> tuple[np.ndarray, np.ndarray]:
    """The simulated Gauss-Markov part of the GNSS error at times t, projected on
    the right-hand normal of the line in the direction of travel (lateral) and on
    the direction of travel (along) [m]."""
    g = run.gnss_truth
    tm, c = g["t_meas"], g["correlated"]
    if len(tm) == 0:
        z = np.zeros(len(t))
        return z, z
    dn = np.interp(t, tm, c[:, 0])
    de = np.interp(t, tm, c[:, 1])
    th = run.line.heading
    tr = run.truth.at(t)
    travel = tr.yaw + np.where(tr.speed < 0.0, math.pi, 0.0)
    sign = np.where(np.abs(M.wrap_angle(travel - th)) > math.pi / 2, -1.0, 1.0)
    lateral = sign * (-math.sin(th) * dn + math.cos(th) * de)
    along = sign * (math.cos(th) * dn + math.sin(th) * de)
    return lateral, along


def coast_windows(run) -> list[tuple[float, float]]:
    """(start, back) of each GNSS gap: from its start until the first fix measured
    after it is *received* (its t_meas plus its simulated latency). Until then no
    fix of after the gap exists for any causal filter: the epochs between the
    gap's end in the sky and that arrival are coasting, not "with RTK" (a gap
    with no fix after it runs to the end of the run)."""
    g = run.gnss_truth
    tm = np.asarray(g["t_meas"], dtype=float)
    rx = tm + np.asarray(g["latency"], dtype=float)
    out = []
    for a, d in run.outages:
        k = int(np.searchsorted(tm, a + d - 1e-9))
        out.append((float(a), float(rx[k]) if k < len(tm) else math.inf))
    return out


def inside_3sigma(pr: PipeRun, mask) -> tuple[float, float]:
    """Shares of epochs in mask with |horizontal error| <= 3 PositionStd and
    |heading error| <= 3 HeadingStd."""
    e, tr = pr.errs, pr.track
    pos_std = np.sqrt(tr.pos_cov[:, 0, 0] + tr.pos_cov[:, 1, 1])
    ok_p = mask & np.isfinite(e.horizontal) & np.isfinite(pos_std)
    ok_h = mask & np.isfinite(e.heading) & np.isfinite(tr.euler_std[:, 2])
    sp = float(np.mean(e.horizontal[ok_p] <= 3.0 * pos_std[ok_p])) if ok_p.any() else math.nan
    sh = float(np.mean(np.abs(e.heading[ok_h]) <= 3.0 * tr.euler_std[ok_h, 2])) if ok_h.any() else math.nan
    return sp, sh


def _chi2_hi(dof) -> float:
    return M.chi2_interval(int(dof), 0.95)[1]


def consistency(pr: PipeRun, mask) -> dict:
    """NEES(2) of the horizontal position in mask and NIS of the position fixes:
    the share of every fix above the chi-square 97.5 % bound, and the mean NIS per
    dof of the fixes taken (a rejected outlier's NIS says how bad the fix was, not
    how consistent the filter is: one foreign frame read as a fix made a mean of 1e9)."""
    ne = pr.errs.nees_h[mask]
    ne = ne[np.isfinite(ne)]
    hi2 = _chi2_hi(2)
    nis, above = [], []
    for row in pr.track.innovations:
        if row[1] == "position" and row[2] is not None and math.isfinite(row[2]):
            if row[4]:
                nis.append(row[2] / row[3])
            above.append(row[2] > _chi2_hi(row[3]))
    return {"nees": ne, "nees_above": (ne > hi2), "nis_per_dof": np.array(nis), "nis_above": np.array(above)}


def rejected_good_runs(pr: PipeRun) -> list[float]:
    """Spans [s] of consecutive rejected position fixes whose simulated error
    was good (within 3 sigma of the simulated noise): last - first + one fix
    interval, in the simulated fixes' own times (the records' times are the
    pipeline's, receive time less the latency estimate, which moves during a run:
    4 fixes at 4 Hz measured 1.00000015 s)."""
    run = pr.run
    g = run.gnss_truth
    tm_true, err = g["t_meas"], g["error"]
    if len(tm_true) == 0:
        return []
    w = run.world
    sig = math.sqrt(2.0 * (w.gnss_white_std ** 2 + w.gnss_correlated_std ** 2)) if w else 0.015
    good = np.hypot(err[:, 0], err[:, 1]) <= 3.0 * sig
    rec = [(r[0], r[4]) for r in pr.track.innovations if r[1] in ("position", "shift")]
    if not rec:
        return []
    tm = np.array([r[0] for r in rec])
    acc = np.array([bool(r[1]) for r in rec])

    def nearest(x):
        i = np.clip(np.searchsorted(tm_true, x), 1, len(tm_true) - 1)
        return np.where(np.abs(tm_true[i - 1] - x) <= np.abs(tm_true[i] - x), i - 1, i)

    j = nearest(tm)
    delta = float(np.median(tm - tm_true[j]))        # the pipeline's latency error, one offset
    j = nearest(tm - delta)
    interval = 1.0 / (w.gnss_rate if w else run.config.gnss_rate)
    runs, start, last = [], None, None
    for k in range(len(tm)):
        bad_reject = (not acc[k]) and good[j[k]]
        if bad_reject:
            if start is None:
                start = float(tm_true[j[k]])
            last = float(tm_true[j[k]])
        elif start is not None:
            runs.append(last - start + interval)
            start = None
    if start is not None:
        runs.append(last - start + interval)
    return runs


def output_problems(frames) -> int:
    """Signals of canav's output frames outside their valid range (not n/a, not
    finite in range), decoded with the DBC codecs (fast packets reassembled)."""
    from canav.eval.output_check import out_of_range
    return len(out_of_range(frames))


def status_fault_share(frames) -> float:
    """Share of canav status frames (65482) whose FaultBits carry INPUT_ERRORS,
    IMU_DEGRADED or IMU_FAULT."""
    from canav.bus import j1939 as J
    from canav.bus.dbc import default_index
    from canav.bus.outputs import StatusFault
    from canav.nav.solution import NavFlag
    codec = default_index().codec(J.PGN_CANAV_STATUS)
    bits = int(StatusFault.INPUT_ERRORS) | int(NavFlag.IMU_DEGRADED) | int(NavFlag.IMU_FAULT)
    st = [codec.decode(m.data, si=True) for m in frames if J.pgn_of(m.arbitration_id) == J.PGN_CANAV_STATUS]
    fb = [d.get("FaultBits") for d in st]
    fb = [int(x) for x in fb if x is not None]
    return float(np.mean([(x & bits) != 0 for x in fb])) if fb else math.nan


# ----------------------------------------------------------------------------- scenarios
def _scenario(name: str, seed: int, short: bool, **kw):
    from canav.sim.scenario import scenario
    if short:
        if name.startswith("tractor"):
            kw = {"passes": 2, "pass_length": 200.0, "stationary_time": 20.0, **kw}   # 2 min of driving: the latency probe
        elif name == "road":
            kw = {"outages": tuple((80.0 + 40.0 * k, 15.0) for k in range(4)), "duration": 260.0, **kw}
    return scenario(name, seed=seed, **kw)


def _cut_after(cfg, t_event_of, margin):
    """The scenario cut `margin` s after its event (nothing after it is judged)."""
    from canav.sim.scenario import simulate
    run = simulate(cfg)
    t_end = t_event_of(run) + margin
    if t_end < run.truth.t[-1]:
        return simulate(cfg.replace(duration=t_end))
    return run


def _follow_time(tr, ref, ref_t, t_s: float, d_s) -> float:
    """Seconds after t_s from which the control point of track `tr` stays
    within 5 cm of the reference's control point plus the step d_s (N, E) for
    20 s. ref: a control-point track at the times ref_t (cp_lat, cp_lon, cp_h):
    the same run without the step (the navigation's own error in that world
    taken out, as for the burst), or the truth sampled at tr.t. 0 when it never
    leaves, inf when it is not within 5 cm at the end of the 20 s."""
    from canav.nav import earth
    ref_t = np.asarray(ref_t, dtype=float)
    idx = np.nonzero((tr.t >= t_s) & (tr.t <= t_s + 20.0))[0]
    if len(idx) == 0:
        return math.nan
    dev = np.full(len(idx), np.inf)
    for k, i in enumerate(idx):
        j = int(np.searchsorted(ref_t, tr.t[i]))
        if j >= len(ref_t) or abs(ref_t[j] - tr.t[i]) > 1e-6:
            continue                              # no reference epoch at this time
        if math.isfinite(tr.cp_lat[i]) and math.isfinite(float(ref.cp_lat[j])):
            d = earth.geodetic_difference_ned(tr.cp_lat[i], tr.cp_lon[i], tr.cp_h[i],
                                              float(ref.cp_lat[j]), float(ref.cp_lon[j]), float(ref.cp_h[j]))
            dev[k] = math.hypot(d[0] - d_s[0], d[1] - d_s[1])
    bad = np.nonzero(~(dev < 0.05))[0]
    if len(bad) == 0:
        return 0.0
    if bad[-1] == len(idx) - 1:
        return math.inf
    return float(tr.t[idx[bad[-1] + 1]] - t_s)


def _tractor_figures(pr: PipeRun) -> dict:
    e = pr.errs
    m = e.gnss_mask
    lat, along = gnss_own_error(pr.run, e.t)
    sp, sh = inside_3sigma(pr, m)
    return {"xte_beyond": (e.xte - lat)[m], "xte_raw": e.xte[m], "along_beyond": (e.along - along)[m],
            "along_raw": e.along[m], "heading": e.heading[m], "inside_pos": sp, "inside_heading": sh,
            "cons": consistency(pr, m), "gnss_rate": pr.run.world.gnss_rate,
            "latency_true": float(np.mean(pr.run.gnss_truth["latency"])),
            "latency_est": pr.latency_at_2min, "latency_attr": pr.gnss_latency_attr,
            "latency_error": pr.latency_error_at_2min, "latency_std": pr.latency_std_at_2min,
            "latency_bound": latency_bound.run_bound(pr.run, 120.0),
            "roll_handed": roll_handover_supported()}


def task(args) -> tuple:
    """One (case, seed) evaluation: returns (case, seed, result dict)."""
    case, seed, short = args
    from canav.eval.evaluate import evaluate
    from canav.nav import earth
    from canav.demo import sensor_frames
    from canav.sim import faults
    from canav.sim.scenario import simulate
    t0 = time.process_time()
    res: dict = {}
    if case == "tractor":
        pr = pipeline_run(simulate(_scenario("tractor", seed, short)))
        res = _tractor_figures(pr)
    elif case in ("imu-payload", "foreign-id"):
        run = simulate(_scenario("tractor", seed, short))
        rng = np.random.default_rng([seed, 0xFA17])
        frames = sensor_frames(run)
        if case == "imu-payload":
            frames, hit = faults.random_imu_payloads(frames, FAULT_FRACTION, rng)
        else:
            frames, hit = faults.foreign_identifiers(frames, FAULT_FRACTION, rng)
        pr = pipeline_run(run, frames)
        e = pr.errs
        e0 = pipeline_run(run).errs          # the same run without the faults: their own cost
        res = {"horizontal": e.horizontal[e.gnss_mask], "horizontal_clean": e0.horizontal[e0.gnss_mask],
               "along_clean": e0.along[e0.gnss_mask], "problems": output_problems(pr.out),
               "status_share": status_fault_share(pr.out), "n_faults": len(hit),
               "decode_errors": sum(pr.decoder_stats.get("errors", {}).values())
               if isinstance(pr.decoder_stats.get("errors"), dict) else None,
               "foreign": sum(pr.decoder_stats.get("foreign", {}).values())
               if isinstance(pr.decoder_stats.get("foreign"), dict) else None,
               "imu_bad": pr.nav_stats.get("imu_bad"), "imu_bridged": pr.nav_stats.get("imu_bridged"),
               "cons": consistency(pr, e.gnss_mask),
               # any estimator's chance of |e| <= 5 cm at each of these epochs (canav.eval.latency_bound)
               "within_bound": latency_bound.share_bound(run, e.t[e.gnss_mask], FAULT_P95)}
    elif case == "road":
        pr = pipeline_run(simulate(_scenario("road", seed, short)))
        e = pr.errs
        t_settle = pr.run.pass_times[0][0] + 30.0
        gap = np.zeros(len(e.t), dtype=bool)
        for a, back in coast_windows(pr.run):
            gap |= (e.t >= a) & (e.t < back)
        after = e.valid & (e.t >= t_settle)
        sp, sh = inside_3sigma(pr, after)
        res = {"gap_max": [o.max_during for o in e.outages], "rtk": e.horizontal[after & ~gap],
               "reject_runs": rejected_good_runs(pr), "inside_pos": sp, "inside_heading": sh,
               "cons": consistency(pr, after & ~gap), "rejected": pr.nav_stats.get("gnss_rejected")}
    elif case == "burst":
        cfg = _scenario("tractor-burst", seed, short)
        bad_run = _cut_after(cfg, lambda r: r.bursts[0][0] + r.bursts[0][1], 30.0)
        ref_run = simulate(bad_run.config.replace(gnss_bursts=()))
        a, b = pipeline_run(bad_run), pipeline_run(ref_run)
        t_b = bad_run.bursts[0][0]
        n = min(len(a.track.t), len(b.track.t))
        moves = []
        for i in range(n):
            if a.track.t[i] < t_b - 5.0 or not (math.isfinite(a.track.cp_lat[i]) and math.isfinite(b.track.cp_lat[i])):
                continue
            d = earth.geodetic_difference_ned(a.track.cp_lat[i], a.track.cp_lon[i], a.track.cp_h[i],
                                              b.track.cp_lat[i], b.track.cp_lon[i], b.track.cp_h[i])
            moves.append(math.hypot(d[0], d[1]))
        res = {"move": max(moves) if moves else math.nan, "rejected": a.nav_stats.get("gnss_rejected"),
               "shifts": a.nav_stats.get("shifts")}
    elif case == "step":
        cfg = _scenario("tractor-step", seed, short)
        run = _cut_after(cfg, lambda r: r.steps[0][0], 25.0)
        ref_run = simulate(run.config.replace(gnss_steps=()))
        pr, ref = pipeline_run(run), pipeline_run(ref_run)
        t_s, d_s = run.steps[0]
        res = {"follow": _follow_time(pr.track, ref.track, ref.track.t, t_s, d_s),
               "follow_truth": _follow_time(pr.track, run.truth.at(pr.track.t), pr.track.t, t_s, d_s),
               "shifts": pr.nav_stats.get("shifts"), "gnss_rate": run.world.gnss_rate}
    elif case == "paper":
        ev = evaluate("paper", [seed])       # always the full scenario: its reference is the full one
        res = {"xte": ev.runs[0].xte[ev.runs[0].gnss_mask], "heading": ev.runs[0].heading[ev.runs[0].gnss_mask]}
    else:
        raise ValueError(f"unknown case {case!r}; known: {', '.join(CASES)}")
    res["cpu_s"] = time.process_time() - t0
    return case, seed, res


# ----------------------------------------------------------------------------- pooling
def _pool(results, key):
    parts = [np.asarray(r[key], dtype=float).ravel() for r in results]
    return np.concatenate(parts) if parts else np.empty(0)


def _per_seed(results, seeds, fn, fmt="{:.3g}"):
    return "per seed " + " ".join(f"{s}:" + fmt.format(fn(r)) for s, r in zip(seeds, results))


def _cons_checks(case, results) -> list[Check]:
    ne = np.concatenate([r["cons"]["nees"] for r in results]) if results else np.empty(0)
    na = np.concatenate([r["cons"]["nees_above"] for r in results]) if results else np.empty(0)
    nis = np.concatenate([r["cons"]["nis_per_dof"] for r in results]) if results else np.empty(0)
    nia = np.concatenate([r["cons"]["nis_above"] for r in results]) if results else np.empty(0)
    out = [Check(case, "horizontal NEES (2 dof): share above the chi2 97.5 % bound",
                 float(np.mean(na)) if na.size else math.nan, "<=", NEES_ABOVE_MAX, "",
                 f"mean {np.mean(ne):.3g} (2 expected)" if ne.size else ""),
           Check(case, "position NIS: share above the chi2 97.5 % bound",
                 float(np.mean(nia)) if nia.size else math.nan, "<=", NEES_ABOVE_MAX, "",
                 f"mean NIS/dof of the fixes taken {np.mean(nis):.3g} (1 expected)" if nis.size else "")]
    return out


def figures(by_case: dict[str, list], seeds_of: dict[str, list]) -> list[Check]:
    out: list[Check] = []
    R = by_case.get("tractor")
    if R:
        s = seeds_of["tractor"]
        xb = M.error_stats(_pool(R, "xte_beyond"))
        xr = M.error_stats(_pool(R, "xte_raw"))
        ab = M.error_stats(_pool(R, "along_beyond"))
        hd = M.error_stats(_pool(R, "heading")).scaled(DEG)
        c = "tractor"
        roll = "roll mount handed over" if R[0]["roll_handed"] else "roll mount NOT handed over (no vehicle.imu_rotation)"
        out += [Check(c, "cross-track beyond GNSS lateral error, std", xb.std * 100, "<=", 1.5, "cm",
                      _per_seed(R, s, lambda r: 100 * np.std(r["xte_beyond"]))),
                Check(c, "cross-track beyond GNSS lateral error, p95 |e|", xb.p95 * 100, "<=", 3.0, "cm"),
                Check(c, "cross-track beyond GNSS lateral error, |mean|", abs(xb.mean) * 100, "<=", 0.5, "cm",
                      _per_seed(R, s, lambda r: 100 * np.mean(r["xte_beyond"]), "{:+.2f}")),
                Check(c, "cross-track estimation error (raw), std", xr.std * 100, "info", None, "cm",
                      f"mean {xr.mean * 100:+.2f} cm"),
                Check(c, "heading error std", hd.std, "<=", 0.15, "deg",
                      _per_seed(R, s, lambda r: DEG * np.nanstd(r["heading"]))),
                Check(c, "along-track beyond GNSS along error, |mean|", abs(ab.mean) * 100, "<=", 1.0, "cm",
                      _per_seed(R, s, lambda r: 100 * np.mean(r["along_beyond"]), "{:+.1f}")),
                Check(c, "position inside 3 sigma (PositionStd)", 100 * float(np.nanmin([r["inside_pos"] for r in R])),
                      ">=", 95.0, "%", "worst seed; " + _per_seed(R, s, lambda r: 100 * r["inside_pos"], "{:.0f}")),
                Check(c, "heading inside 3 sigma (HeadingStd)",
                      100 * float(np.nanmin([r["inside_heading"] for r in R])), ">=", 95.0, "%",
                      "worst seed; " + _per_seed(R, s, lambda r: 100 * r["inside_heading"], "{:.0f}")),
                Check(c, "GNSS rate per seed [Hz]", None, "info", None, "", _per_seed(R, s, lambda r: r["gnss_rate"], "{:g}")
                      + "; " + roll)]
        out += _cons_checks(c, R)
        # latency estimate after 2 minutes
        est = [r["latency_est"] for r in R]
        if all(v is None for v in est):
            out.append(Check("latency", "latency estimate error after 2 min (largest)", None, "<=", 5.0, "ms",
                             "n/a: no latency estimate exposed (Navigator.gnss_latency)"))
        else:
            errs = [abs(r["latency_error"]) * 1000 if r.get("latency_error") is not None else math.inf for r in R]
            note = (_per_seed(R, s, lambda r: 1000 * r["latency_true"], "{:.0f}") + " ms true (mean); "
                    + "error " + " ".join(f"{x:.1f}" for x in errs) + " ms, reported sigma "
                    + " ".join("-" if r.get("latency_std") is None else f"{1000 * r['latency_std']:.1f}" for r in R)
                    + " ms, bound on any estimator's sigma (canav.eval.latency_bound) "
                    + " ".join(f"{1000 * r['latency_bound']:.1f}" for r in R) + " ms")
            out.append(Check("latency", "latency estimate error after 2 min (largest)", max(errs), "<=", 5.0, "ms",
                             note))
    R = by_case.get("road")
    if R:
        s = seeds_of["road"]
        gaps = _pool(R, "gap_max")
        rtk = _pool(R, "rtk")
        runs = [x for r in R for x in r["reject_runs"]]
        c = "road"
        out += [Check(c, "median over gaps of the largest error in the gap", float(np.nanmedian(gaps)) if gaps.size
                      else math.nan, "<=", 2.0, "m", f"{gaps.size} gaps, largest {np.nanmax(gaps):.3g} m" if gaps.size else ""),
                Check(c, "mean horizontal error with RTK available", float(np.nanmean(rtk)) * 100, "<=", 5.0, "cm",
                      _per_seed(R, s, lambda r: 100 * np.nanmean(r["rtk"]))),
                Check(c, "longest run of good fixes rejected", max(runs) if runs else 0.0, "<=", 1.0, "s",
                      f"{len(runs)} runs; fixes rejected " + _per_seed(R, s, lambda r: r["rejected"], "{}")),
                Check(c, "position inside 3 sigma (PositionStd)", 100 * float(np.nanmin([r["inside_pos"] for r in R])),
                      ">=", 95.0, "%", "worst seed; " + _per_seed(R, s, lambda r: 100 * r["inside_pos"], "{:.0f}")),
                Check(c, "heading inside 3 sigma (HeadingStd)",
                      100 * float(np.nanmin([r["inside_heading"] for r in R])), ">=", 95.0, "%",
                      "worst seed; " + _per_seed(R, s, lambda r: 100 * r["inside_heading"], "{:.0f}"))]
        out += _cons_checks(c, R)
    R = by_case.get("burst")
    if R:
        s = seeds_of["burst"]
        out.append(Check("burst", "control-point move from the 2 s burst of 0.5 m outliers (largest)",
                         float(np.nanmax([r["move"] for r in R])) * 100, "<", 5.0, "cm",
                         _per_seed(R, s, lambda r: 100 * r["move"], "{:.1f}") + "; shifts accepted "
                         + " ".join(str(r["shifts"]) for r in R)))
    R = by_case.get("step")
    if R:
        s = seeds_of["step"]
        out.append(Check("step", "time to follow a genuine 0.3 m step (largest)",
                         float(np.max([r["follow"] for r in R])), "<=", 2.0, "s",
                         _per_seed(R, s, lambda r: r["follow"], "{:.2f}") + " (inf: not within 5 cm in 20 s); GNSS "
                         + " ".join(f"{r['gnss_rate']:g}" for r in R) + " Hz"))
        out.append(Check("step", "time to be within 5 cm of the true control point plus the step (largest)",
                         float(np.max([r["follow_truth"] for r in R])), "info", None, "s",
                         _per_seed(R, s, lambda r: r["follow_truth"], "{:.2f}")
                         + " (the navigation's own error in this world included)"))
    for c in ("imu-payload", "foreign-id"):
        R = by_case.get(c)
        if not R:
            continue
        s = seeds_of[c]
        h = M.error_stats(_pool(R, "horizontal"))
        what = "1 % random IMU payloads" if c == "imu-payload" else "1 % frames with another sensor's identifier"
        h0 = M.error_stats(_pool(R, "horizontal_clean")) if all("horizontal_clean" in r for r in R) else None
        out += [Check(c, f"{what}: horizontal error p95 with RTK", h.p95 * 100, "<=", FAULT_P95 * 100, "cm",
                      f"mean {h.mean * 100:.3g} cm, max {h.max_abs * 100:.4g} cm; per seed "
                      + " ".join(f"{si}:{np.percentile(r['horizontal'], 95) * 100:.3g}" for si, r in zip(s, R)))]
        if all("within_bound" in r for r in R):
            wb = _pool(R, "within_bound")
            out += [Check(c, f"share of these epochs within {FAULT_P95 * 100:g} cm: any estimator's expectation <=",
                          100 * float(np.mean(wb)), "info", None, "%",
                          "canav.eval.latency_bound (the latency unknown before the first turn); the p95 target "
                          f"needs 95 %; canav's share {100 * float(np.mean(_pool(R, 'horizontal') <= FAULT_P95)):.1f}"
                          " %; per seed " + " ".join(f"{si}:{100 * float(np.mean(r['within_bound'])):.1f}"
                                                     for si, r in zip(s, R)))]
        if h0 is not None:
            a0 = M.error_stats(_pool(R, "along_clean"))
            out += [Check(c, "the same runs without the faults: horizontal error p95 with RTK", h0.p95 * 100,
                          "info", None, "cm", f"mean {h0.mean * 100:.3g} cm, max {h0.max_abs * 100:.4g} cm; "
                          f"along-track mean {a0.mean * 100:.3g} cm; per seed "
                          + " ".join(f"{si}:{np.percentile(r['horizontal_clean'], 95) * 100:.3g}"
                                     for si, r in zip(s, R)))]
        out += [Check(c, "output signals out of range", float(sum(r["problems"] for r in R)), "<=", 0.0, ""),
                Check(c, "status frames flagging input/IMU faults (share)",
                      100 * float(np.nanmin([r["status_share"] for r in R])), ">", 0.0, "%",
                      "worst seed; faults injected " + " ".join(str(r["n_faults"]) for r in R)
                      + "; decode errors " + " ".join(str(r["decode_errors"]) for r in R)
                      + "; foreign " + " ".join(str(r["foreign"]) for r in R)
                      + "; imu_bad " + " ".join(str(r["imu_bad"]) for r in R))]
        out += _cons_checks(c, R)
    R = by_case.get("paper")
    if R:
        xs = M.error_stats(_pool(R, "xte")).std * 100
        hs = M.error_stats(_pool(R, "heading")).scaled(DEG).std
        out += [Check("paper", "clean paper scenario: cross-track std", xs, "<=",
                      round(PAPER_REFERENCE["xtrack_std_cm"] * 1.1, 4), "cm", "today 0.89 cm + 10 %"),
                Check("paper", "clean paper scenario: heading std", hs, "<=",
                      round(PAPER_REFERENCE["heading_std_deg"] * 1.1, 4), "deg", "today 0.085 deg + 10 %")]
    return out


def _saved(save, case, seed, short):
    from pathlib import Path
    return Path(save) / f"{case}-seed{seed}{'-short' if short else ''}.pkl"


def run_all(seeds, cases=None, jobs: int = 1, short: bool = False, log=None, save=None,
            reuse: bool = False) -> list[Check]:
    """Every (case, seed) task (seed by seed), in `jobs` processes. With `save` (a
    directory) each task's result is pickled there as it completes, and with
    `reuse` a result already saved is read instead of run again (a long
    evaluation that was cut short resumes; figures from the saved seeds)."""
    import pickle
    cases = list(cases or CASES)
    tasks = [(c, int(s), short) for s in seeds for c in cases]
    results = []
    if save is not None:
        from pathlib import Path
        Path(save).mkdir(parents=True, exist_ok=True)
        if reuse:
            for t in list(tasks):
                p = _saved(save, *t)
                if p.exists():
                    results.append(pickle.loads(p.read_bytes()))
                    tasks.remove(t)

    def done(r):
        results.append(r)
        if save is not None:
            _saved(save, r[0], r[1], short).write_bytes(pickle.dumps(r))
        if log:
            print(f"[{r[0]} seed {r[1]}: {r[2]['cpu_s']:.0f} s CPU]", file=log, flush=True)

    if jobs > 1 and tasks:
        import multiprocessing as mp
        with mp.get_context("spawn").Pool(jobs) as pool:
            for r in pool.imap_unordered(task, tasks):
                done(r)
    else:
        for t in tasks:
            done(task(t))
    by_case: dict[str, list] = {}
    seeds_of: dict[str, list] = {}
    for c, s, r in sorted(results, key=lambda x: (x[0], x[1])):
        by_case.setdefault(c, []).append(r)
        seeds_of.setdefault(c, []).append(s)
    return figures(by_case, seeds_of)


def text(checks: list[Check], seeds, short: bool) -> str:
    lines = [f"canav real-world evaluation (issue 10), default configuration, seeds {list(seeds)}"
             + (" (short runs)" if short else ""), ""]
    case = None
    for ch in checks:
        if ch.case != case:
            case = ch.case
            lines.append(case)
        lines.append(ch.line())
    v = [c.passed for c in checks if c.passed is not None]
    na = sum(1 for c in checks if c.op != "info" and c.value is None)
    lines += ["", f"{sum(v)} of {len(v)} figures pass" + (f"; {na} n/a" if na else "")]
    return "\n".join(lines)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("evaluate-real", help="issue 10's acceptance evaluation in the mismatched world",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    _arguments(p)
    p.set_defaults(func=run)
    return p


def _arguments(p) -> None:
    p.add_argument("--seeds", default="1-10", help="seeds: 1-10 (default), or 1,3,5")
    p.add_argument("--jobs", type=int, default=1, help="processes (default 1)")
    p.add_argument("--only", help=f"comma-separated cases: {','.join(CASES)}")
    p.add_argument("--short", action="store_true", help="short runs (the CI-sized evaluation)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--save", metavar="DIR", help="keep each (case, seed) result in DIR as it completes")
    p.add_argument("--reuse", action="store_true", help="with --save: read results already in DIR instead of "
                                                       "running them (resume; or only print the figures)")


def run(args) -> int:
    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as exc:
        print(f"canav evaluate-real: bad --seeds: {exc}", file=sys.stderr)
        return 2
    cases = None
    if args.only:
        cases = [c.strip() for c in args.only.split(",") if c.strip()]
        bad = [c for c in cases if c not in CASES]
        if bad:
            print(f"canav evaluate-real: unknown case(s) {', '.join(bad)}; known: {', '.join(CASES)}",
                  file=sys.stderr)
            return 2
    if args.jobs < 1:
        print("canav evaluate-real: --jobs must be >= 1", file=sys.stderr)
        return 2
    checks = run_all(seeds, cases, args.jobs, args.short, log=sys.stderr, save=args.save, reuse=args.reuse)
    if args.json:
        print(json.dumps({"seeds": seeds, "short": args.short, "checks": [c.to_dict() for c in checks],
                          "passed": all(c.passed is not False for c in checks)}, indent=2))
    else:
        print(text(checks, seeds, args.short))
    return 0 if all(c.passed is not False for c in checks) else 1


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m canav.eval.realworld", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    _arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
