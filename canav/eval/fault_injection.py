"""Sensor faults injected into a simulated run's CAN frames, through the daemon's
pipeline (exactly what `canav replay` runs), scored against the simulator's truth
(issue 10 items 3, 6 and 7).

    python -m canav.eval.fault_injection                       # every case, scenario "short", seed 1
    python -m canav.eval.fault_injection --scenario paper --seeds 1-3 --case imu-payload
    python -m canav.eval.fault_injection --imu-rate 100 --case silence

Cases (the run's sensor frames from canav.demo.sensor_frames, the
faults made here; the navigator never sees the truth):
  imu-payload  1 % of the IMU's own ARI/ACCS frames get a random 8-byte payload
  id-swap      1 % of the sensor frames (ARI, ACCS, GNSS, speed) carry another
               sensor's identifier, payload unchanged
  burst        a 2 s burst of 0.5 m GNSS outliers, each in its own random
               horizontal direction: the largest move of the control point
               against the same run without the burst
  step         a genuine 0.3 m step of every fix (a re-fix to another solution):
               the time until the control point follows it within 5 cm
  silence      0.5 s of IMU silence mid-pass: the output frames' rates during it
  bus-silence  0.5 s without any frame (IMU and GNSS): the outputs from the
               pipeline's ticks alone (the daemon's timer; replay's log-time ticks)
  wrong-heading  the filter is wrong, the fixes good: the navigator's heading
               turned by 8 deg mid-pass without telling its covariance (the real
               drive's lock-out): heading error and sigma afterwards
Figures: horizontal position error of the navigator (IMU point) while RTK is
used (after the first 40 s), output fields out of their range (every output
frame decoded by the DBC codecs), the faults the pipeline and the navigator
counted, the status frame's fault bits.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from canav.bus import j1939 as J
from canav.bus.dbc import default_index
from canav.nav import earth
from canav.nav.lever_arm import point_position
from canav.nav.solution import NavFlag
from canav.samples import GnssFix
from canav.demo import config_for_run, sensor_frames
from canav.eval.output_check import out_of_range
from canav.service.pipeline import Pipeline
from canav.service.replay import run_frames
from canav.sim.scenario import scenario, simulate

T0 = 1.7e9                  # receive-clock origin of the frames
SETTLE = 40.0               # s of the run not scored (alignment, first heading)
CASES = ("imu-payload", "id-swap", "burst", "step", "silence", "bus-silence", "wrong-heading")
_IDX = default_index()


@dataclass
class Result:
    sols: list                       # NavSolution of every IMU epoch (the navigator's)
    out: list                        # every frame the pipeline sent
    pipeline: Pipeline
    notes: dict = field(default_factory=dict)


def _zero_latency(run, config: dict) -> dict:
    """The run's receiver has no latency floor (the clean scenarios): its GNSS
    configured as such, `latency: offset`, not the service default `auto`. What is
    injected here are frame faults, not latency. Under auto the short run's one slow
    headland turn (0.7 m/s) leaves the latency estimate at -18.6 ms (sigma 13.3 ms)
    for the true 0, and the along-track position pays it: id-swap seed 1 p95 5.8 cm
    against 1.7 cm (measured with the consider update's conditioned gain, which made
    auto equal to offset on straight starts; docs/derivations/noise-latency-mount.md)."""
    if run.config.gnss_latency != 0.0 or "sensors" in config:
        return config
    from canav.sim.runconfig import GNSS_SOURCE, IMU_SOURCE, SPEED_SOURCE
    return dict(config, sensors={"imu": {"sources": [IMU_SOURCE]}, "speed": {"sources": [SPEED_SOURCE]},
                                 "gnss": {"sources": [GNSS_SOURCE], "latency": "offset"}})


def run_pipeline(run, frames, knock=None, **config) -> Result:
    """The frames through a fresh Pipeline configured for the run (replay's loop).
    knock = (t, deg): the navigator's heading turned by deg at run time t."""
    pipe = Pipeline(config_for_run(run, **_zero_latency(run, config)))
    nav = pipe.navigator
    sols = []
    imu = nav.imu
    pending = [knock] if knock else []

    def recording(s):
        if pending and s.t - T0 >= pending[0][0] and nav.ins is not None:
            from canav.nav import attitude
            r_, p_, y_ = nav.ins.euler()
            nav.ins.set_state(q_bn=attitude.euler_to_quat(r_, p_, y_ + math.radians(pending.pop()[1])))
        sol = imu(s)
        sols.append(sol)
        return sol

    nav.imu = recording
    predicted = []
    pred = getattr(nav, "predict", lambda t: None)      # (a navigator without it: the "before" figures)

    def recording_prediction(t):
        sol = pred(t)
        if sol is not None:
            predicted.append(sol)
        return sol

    nav.predict = recording_prediction
    out = list(run_frames(pipe, frames))
    return Result(sols, out, pipe, {"predicted": predicted})


def horizontal_errors(run, sols, t_from: float = SETTLE) -> np.ndarray:
    """Horizontal error [m] of every valid solution after t_from (run time)."""
    sel = [s for s in sols if s.valid and s.t - T0 >= t_from]
    if not sel:
        return np.array([math.inf])
    T = run.truth.at(np.array([s.t - T0 for s in sel]))
    return np.array([math.hypot(*earth.geodetic_difference_ned(s.lat, s.lon, s.height, float(T.lat[i]),
                                                               float(T.lon[i]), float(T.h[i]))[:2])
                     for i, s in enumerate(sel)])


def status_fault_bits(out) -> Counter:
    """How many status frames (65482) carried each FaultBits bit."""
    c = Counter()
    codec = _IDX.codec(J.PGN_CANAV_STATUS)
    for m in out:
        if J.pgn_of(m.arbitration_id) == J.PGN_CANAV_STATUS:
            v = dict(zip((s.name for s in codec.signals), codec.values(bytes(m.data))))
            bits = int(v.get("FaultBits") or 0)
            for b in range(12):
                if bits & (1 << b):
                    c[b] += 1
    return c


def sensor_ids(frames) -> tuple[set, set]:
    """(ids of the IMU's ARI/ACCS frames, ids of every sensor frame)."""
    imu, every = set(), set()
    for m in frames:
        pgn = J.pgn_of(m.arbitration_id)
        every.add(m.arbitration_id)
        if pgn in (J.PGN_ARI, J.PGN_ACCS):
            imu.add(m.arbitration_id)
    return imu, every


def _copy_frame(m, arbitration_id=None, data=None):
    import can
    return can.Message(timestamp=m.timestamp, arbitration_id=m.arbitration_id if arbitration_id is None
                       else arbitration_id, data=bytearray(m.data if data is None else data),
                       is_extended_id=m.is_extended_id, channel=m.channel)


def random_payloads(frames, ids, fraction: float, rng) -> tuple[list, int]:
    """Frames with `fraction` of those whose identifier is in `ids` given a random
    8-byte payload (a glitching sensor or a bus fault: well-formed frames from the
    right source). Returns (frames, number corrupted). (Branch sim's
    canav.sim.faults.random_imu_payloads makes the same fault.)"""
    ids = frozenset(ids)
    out, n = [], 0
    for m in frames:
        if m.arbitration_id in ids and rng.random() < fraction:
            m = _copy_frame(m, data=bytes(rng.integers(0, 256, 8, dtype=np.uint8)))
            n += 1
        out.append(m)
    return out, n


def swapped_identifiers(frames, ids, fraction: float, rng) -> tuple[list, int]:
    """Frames with `fraction` of those whose identifier is in `ids` sent under
    another of those identifiers, payload unchanged (an ACCS payload on the ARI
    identifier, a position payload on the ACCS one...). Returns (frames, number
    swapped). (Branch sim's canav.sim.faults.foreign_identifiers: the same fault.)"""
    ids = sorted(set(ids))
    out, n = [], 0
    for m in frames:
        if m.arbitration_id in ids and len(ids) > 1 and rng.random() < fraction:
            others = [i for i in ids if i != m.arbitration_id]
            m = _copy_frame(m, arbitration_id=int(others[int(rng.integers(len(others)))]))
            n += 1
        out.append(m)
    return out, n


def _shifted_fixes(run, fn):
    """The run's samples with every GnssFix passed through fn(fix) -> fix."""
    return [fn(s) if isinstance(s, GnssFix) else s for s in run.samples]


def _moved(fix, d_ne):
    lat, lon, h = earth.offset_geodetic(fix.lat, fix.lon, fix.height, np.array([d_ne[0], d_ne[1], 0.0]))
    import dataclasses
    return dataclasses.replace(fix, lat=lat, lon=lon, height=h)


def _frames(run, samples=None):
    if samples is None:
        return sensor_frames(run, t0=T0)
    import copy
    r = copy.copy(run)
    r.samples = samples
    return sensor_frames(r, t0=T0)


def _control_points(run, sols):
    lever = -np.asarray(run.config.imu_lever, dtype=float)
    return {round(s.t, 4): point_position(s, lever) for s in sols if s.valid}


def _event_time(run) -> float:
    """Mid pass 1's straight (run time)."""
    a, b = run.pass_times[min(1, len(run.pass_times) - 1)]
    return 0.5 * (a + b)


def evaluate(case: str, name: str = "short", seed: int = 1, imu_rate: float | None = None,
             duration: float | None = None, gnss_rate: float | None = None) -> dict:
    """The figures of one case on one simulated run."""
    kw = {"seed": seed}
    if imu_rate is not None:
        kw["imu_rate"] = imu_rate
    if gnss_rate is not None:
        kw["gnss_rate"] = gnss_rate
    if duration is not None:
        kw["duration"] = duration
    run = simulate(scenario(name, **kw))
    rng = np.random.default_rng(1000 + seed)
    frames = _frames(run)
    f: dict = {}
    if case in ("imu-payload", "id-swap"):
        imu_ids, all_ids = sensor_ids(frames)
        if case == "imu-payload":
            bad, n = random_payloads(frames, imu_ids, 0.01, rng)
        else:
            bad, n = swapped_identifiers(frames, all_ids, 0.01, rng)
        r = run_pipeline(run, bad)
        e = horizontal_errors(run, r.sols)
        st = r.pipeline.navigator.stats
        f["frames corrupted"] = n
        f["position error with RTK, mean [m]"] = float(np.mean(e))
        f["position error with RTK, p95 [m]"] = float(np.percentile(e, 95))
        f["position error with RTK, max [m]"] = float(np.max(e))
        f["valid solutions after 40 s [%]"] = 100.0 * np.mean([s.valid for s in r.sols if s.t - T0 >= SETTLE])
        f["output fields out of range"] = len(out_of_range(r.out))
        f["IMU spikes counted (navigator)"] = st.get("imu_spikes", 0)
        f["IMU samples not used (navigator)"] = st["imu_bad"]
        f["decode errors (pipeline)"] = sum(r.pipeline.stats.decode_errors.values())
        bits = status_fault_bits(r.out)
        f["status frames with IMU_FAULT"] = bits[3]
        f["status frames with IMU_DEGRADED"] = bits[2]
        f["status frames with INPUT_ERRORS"] = bits[11]
        f["status frames"] = sum(1 for m in r.out if J.pgn_of(m.arbitration_id) == J.PGN_CANAV_STATUS)
    elif case == "burst":
        t_b = _event_time(run)
        ang = np.random.default_rng(2000 + seed)

        def burst(fx):
            if t_b <= fx.t_meas < t_b + 2.0:
                a = ang.uniform(0.0, 2.0 * math.pi)
                return _moved(fx, 0.5 * np.array([math.cos(a), math.sin(a)]))
            return fx

        clean = run_pipeline(run, frames)
        r = run_pipeline(run, _frames(run, _shifted_fixes(run, burst)))
        p0, p1 = _control_points(run, clean.sols), _control_points(run, r.sols)
        d = [math.hypot(*earth.geodetic_difference_ned(*p1[k], *p0[k])[:2]) for k in p1 if k in p0
             and k - T0 >= SETTLE]
        f["largest control-point move [m]"] = float(max(d))
        f["fixes rejected"] = r.pipeline.navigator.stats["gnss_rejected"]
        f["shifts accepted"] = r.pipeline.navigator.stats["shifts"]
    elif case == "step":
        t_s = _event_time(run)
        step = np.array([0.3 * math.cos(0.7), 0.3 * math.sin(0.7)])
        r = run_pipeline(run, _frames(run, _shifted_fixes(run, lambda fx: _moved(fx, step) if fx.t_meas >= t_s
                                                         else fx)))
        sel = [s for s in r.sols if s.valid and s.t - T0 >= t_s]
        T = run.truth.at(np.array([s.t - T0 for s in sel]))
        resid = []
        for i, s in enumerate(sel):
            d = earth.geodetic_difference_ned(s.lat, s.lon, s.height, float(T.lat[i]), float(T.lon[i]),
                                              float(T.h[i]))[:2]
            resid.append(math.hypot(d[0] - step[0], d[1] - step[1]))
        resid = np.array(resid)
        ts = np.array([s.t - T0 for s in sel])
        off = np.nonzero(resid > 0.05)[0]
        f["time to follow the 0.3 m step within 5 cm [s]"] = float(ts[off[-1]] - t_s) if len(off) else 0.0
        f["largest residual 2 s after the step [m]"] = float(np.max(resid[ts >= t_s + 2.0]))
        w = (ts >= t_s + 5.0) & (ts <= t_s + 20.0)
        f["largest residual 5-20 s after the step [m]"] = float(np.max(resid[w])) if w.any() else math.nan
        f["shifts accepted"] = r.pipeline.navigator.stats["shifts"]
        rej = [s.t - T0 for s in r.sols if s.flags & NavFlag.GNSS_OUTLIER and s.t - T0 >= t_s]
        f["last GNSS_OUTLIER after the step [s]"] = float(max(rej) - t_s) if rej else 0.0
    elif case in ("silence", "bus-silence"):
        t_q = _event_time(run)
        quiet = (J.PGN_ARI, J.PGN_ACCS) if case == "silence" else None
        drop = [m for m in frames if not ((quiet is None or J.pgn_of(m.arbitration_id) in quiet)
                                          and t_q <= m.timestamp - T0 < t_q + 0.5)]
        r = run_pipeline(run, drop)
        rates = config_for_run(run).outputs.rates
        for pgn, nm in ((J.PGN_POSITION_RAPID, "position_rapid"), (J.PGN_VESSEL_HEADING, "heading"),
                        (J.PGN_CANAV_STATUS, "status")):
            n_in = sum(1 for m in r.out if J.pgn_of(m.arbitration_id) == pgn and t_q <= m.timestamp - T0 < t_q + 0.5)
            f[f"{nm} frames in the 0.5 s silence / configured"] = f"{n_in} / {getattr(rates, nm) * 0.5:g}"
        pr = r.notes["predicted"]
        f["predicted solutions (all IMU_DEGRADED and valid)"] = (
            f"{len(pr)} ({all(s.valid and s.flags & NavFlag.IMU_DEGRADED for s in pr)})")
        e = horizontal_errors(run, pr, t_from=t_q)
        f["predicted solutions' position error, max [m]"] = float(np.max(e)) if len(pr) else math.nan
        e = horizontal_errors(run, r.sols, t_from=t_q + 2.0)
        f["position error 2 s after the silence, max [m]"] = float(np.max(e))
    elif case == "wrong-heading":
        t_k = _event_time(run)
        r = run_pipeline(run, frames, knock=(t_k, 8.0))
        sel = [s for s in r.sols if s.valid and s.t - T0 >= t_k]
        ts = np.array([s.t - T0 for s in sel])
        T = run.truth.at(ts)
        ye = np.degrees([abs(math.remainder(s.yaw - y, 2 * math.pi)) for s, y in zip(sel, T.yaw)])
        for dt in (1.0, 2.0, 10.0):
            k = int(np.argmin(abs(ts - (t_k + dt))))
            f[f"heading error {dt:g} s after [deg] (sigma)"] = f"{ye[k]:.2f} ({math.degrees(sel[k].euler_std[2]):.3f})"
        e = horizontal_errors(run, [s for s in r.sols if s.t - T0 <= t_k + 12.0], t_from=t_k + 2.0)
        f["position error 2-12 s after, max [m]"] = float(np.max(e))
        f["shifts accepted"] = r.pipeline.navigator.stats["shifts"]
    else:
        raise ValueError(f"unknown case {case!r}")
    return f


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="short")
    ap.add_argument("--seeds", default="1")
    ap.add_argument("--imu-rate", type=float, default=None)
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--gnss-rate", type=float, default=None)
    ap.add_argument("--case", action="append", choices=CASES)
    a = ap.parse_args(argv)
    lo, _, hi = a.seeds.partition("-")
    seeds = range(int(lo), int(hi or lo) + 1)
    for case in a.case or CASES:
        for seed in seeds:
            figs = evaluate(case, a.scenario, seed, a.imu_rate, a.duration, a.gnss_rate)
            print(f"{case}  scenario {a.scenario}  seed {seed}" + (f"  IMU {a.imu_rate:g} Hz" if a.imu_rate else ""))
            for k, v in figs.items():
                print(f"  {k:<55} {v:.4g}" if isinstance(v, float) else f"  {k:<55} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
