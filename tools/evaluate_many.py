#!/usr/bin/env python3
"""Run the navigation issue's "What must be shown" checks over many seeds and
print every figure beside its threshold (PASS/FAIL).

    python tools/evaluate_many.py                    # 10 seeds, all checks
    python tools/evaluate_many.py --seeds 1-3 --only paper,outage
    python tools/evaluate_many.py --robust           # also the robustness issue's checks
    python tools/evaluate_many.py --jobs 2 --json results.json

Checks (statistics while GNSS is available after convergence; outages and
the 10 s after them separately):
  paper        10 Hz IMU, NHC on: cross-track |mean| <= 0.5 cm, std <= 1.5 cm,
               p95 <= 3 cm; heading |mean| <= 0.1 deg, std <= 0.15 deg; roll and
               pitch std <= 0.1 deg; yaw-rate std <= 0.1 deg/s; gyro bias within
               0.02 deg/s at the end of the first pass
  outage       10 s outage mid-pass: horizontal error <= 0.3 m, back under 3 cm
               within 5 s of GNSS returning
  nonhc        NHC off (the paper's design): cross-track std <= 2.5 cm, heading
               std <= 0.3 deg
  100hz        the paper checks with a 100 Hz IMU, each figure at least as good
               as at 10 Hz
  --robust     outage30 (wheel speed) <= 0.2 m and heading <= 0.3 deg; outage30
               without wheel speed <= 1.0 m; outage60 NEES within chi-square
               bounds; a 1 m outlier moves the control point < 1 cm; RTK float
               spell: cross-track p95 < 10 cm; 50 ms latency: turn errors no
               worse than without latency
Exit status 0 when every check passes, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from canav.eval import metrics as M  # noqa: E402
from canav.eval.evaluate import (EvalOptions, evaluate_run, parse_seeds,  # noqa: E402
                                 summarise)
from canav.sim.scenario import scenario, simulate  # noqa: E402


def _one(job):
    """Simulate one seed and evaluate it (RunErrors carries the run's events)."""
    name, seed, nhc, overrides = job
    run = simulate(scenario(name, seed=seed, **overrides))
    return evaluate_run(run, EvalOptions(nhc=nhc))


def _evaluate(name, seeds, jobs, nhc=True, **overrides):
    work = [(name, s, nhc, overrides) for s in seeds]
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as ex:
            errs = list(ex.map(_one, work))
    else:
        errs = [_one(w) for w in work]
    return errs, summarise(errs)


class Checks:
    def __init__(self):
        self.rows = []

    def add(self, group, label, value, op, limit, unit):
        ok = bool(np.isfinite(value)) and (value <= limit if op == "<=" else value < limit)
        self.rows.append(dict(group=group, label=label, value=float(value), op=op,
                              limit=float(limit), unit=unit, ok=ok))
        print(f"  {label:58s} {value:10.4f} {op} {limit:<8g} {unit:6s} {'PASS' if ok else 'FAIL'}",
              flush=True)

    @property
    def all_ok(self):
        return all(r["ok"] for r in self.rows)


def paper_checks(c: Checks, group: str, s: dict):
    x, h = s["xtrack_m"], s["heading_deg"]
    c.add(group, "cross-track estimation error |mean|", abs(x["mean"]) * 100, "<=", 0.5, "cm")
    c.add(group, "cross-track estimation error std", x["std"] * 100, "<=", 1.5, "cm")
    c.add(group, "cross-track estimation error p95 |e|", x["p95"] * 100, "<=", 3.0, "cm")
    c.add(group, "heading error |mean|", abs(h["mean"]), "<=", 0.1, "deg")
    c.add(group, "heading error std", h["std"], "<=", 0.15, "deg")
    c.add(group, "roll error std", s["roll_deg"]["std"], "<=", 0.1, "deg")
    c.add(group, "pitch error std", s["pitch_deg"]["std"], "<=", 0.1, "deg")
    c.add(group, "yaw-rate error std", s["yaw_rate_dps"]["std"], "<=", 0.1, "deg/s")
    c.add(group, "gyro bias error at end of first pass (max |e|)", s["gyro_bias_error_dps"]["max_abs"],
          "<=", 0.02, "deg/s")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="1-10")
    ap.add_argument("--jobs", type=int, default=1, help="parallel processes")
    ap.add_argument("--only", help="comma-separated groups: paper,outage,nonhc,100hz")
    ap.add_argument("--robust", action="store_true", help="also the robustness checks")
    ap.add_argument("--json", help="write all figures and summaries to this file")
    a = ap.parse_args(argv)
    seeds = parse_seeds(a.seeds)
    groups = a.only.split(",") if a.only else ["paper", "outage", "nonhc", "100hz"]
    if a.robust and not a.only:
        groups += ["outage30", "outage30-nows", "outage60", "outlier", "float", "latency"]
    c = Checks()
    summaries = {}
    t_start = time.time()
    need_paper = any(g in groups for g in ("paper", "100hz", "outlier", "latency"))
    paper_errs = None
    if need_paper:
        paper_errs, s10 = _evaluate("paper", seeds, a.jobs)
        summaries["paper"] = s10
        if "paper" in groups:
            print(f"paper: 10 Hz IMU, NHC on, seeds {a.seeds} ({s10['samples']} solutions)")
            paper_checks(c, "paper", s10)
    if "outage" in groups:
        _, s = _evaluate("outage", seeds, a.jobs)
        summaries["outage"] = s
        print("outage: 10 s GNSS outage mid-pass")
        c.add("outage", "largest horizontal error during/after the outage",
              max(s["outage_max_during_m"], s["outage_max_after_m"]), "<=", 0.3, "m")
        c.add("outage", "time to get back under 3 cm after GNSS returns", s["outage_recovery_s"],
              "<=", 5.0, "s")
        print(f"  (information: cross-track estimation error during the outages: max "
              f"{s['outage_xtrack_m']['max_abs'] * 100:.1f} cm; along-track max {s['outage_along_m']['max_abs']:.2f} m; "
              "per seed: " + ", ".join(f"{o['seed']}: {o['max_during']:.2f} m" for o in s["outages"]) + ")")
    if "nonhc" in groups:
        _, s = _evaluate("paper", seeds, a.jobs, nhc=False)
        summaries["nonhc"] = s
        print("nonhc: the paper's design as published (no non-holonomic constraint)")
        c.add("nonhc", "cross-track estimation error std", s["xtrack_m"]["std"] * 100, "<=", 2.5, "cm")
        c.add("nonhc", "heading error std", s["heading_deg"]["std"], "<=", 0.3, "deg")
    if "100hz" in groups:
        _, s = _evaluate("paper-100hz", seeds, a.jobs)
        summaries["paper-100hz"] = s
        print("100hz: 100 Hz IMU (thresholds, and at least as good as 10 Hz)")
        paper_checks(c, "100hz", s)
        s10 = summaries["paper"]
        for key, label, k in (("xtrack_m", "cross-track std vs 10 Hz", 100.0),
                              ("heading_deg", "heading std vs 10 Hz", 1.0),
                              ("roll_deg", "roll std vs 10 Hz", 1.0),
                              ("pitch_deg", "pitch std vs 10 Hz", 1.0),
                              ("yaw_rate_dps", "yaw-rate std vs 10 Hz", 1.0)):
            c.add("100hz", label, s[key]["std"] * k, "<=", s10[key]["std"] * k, "")
    if "outage30" in groups:
        _, s = _evaluate("outage30", seeds, a.jobs)
        summaries["outage30"] = s
        print("outage30: 30 s outage at 3 m/s with wheel speed")
        c.add("outage30", "largest horizontal error during the outage", s["outage_max_during_m"], "<=", 0.2, "m")
        c.add("outage30", "largest heading error during the outage", s["outage_heading_deg"]["max_abs"],
              "<=", 0.3, "deg")
    if "outage30-nows" in groups:
        _, s = _evaluate("outage30-nows", seeds, a.jobs)
        summaries["outage30-nows"] = s
        print("outage30-nows: 30 s outage, non-holonomic constraint only")
        c.add("outage30-nows", "largest horizontal error during the outage", s["outage_max_during_m"],
              "<=", 1.0, "m")
    if "outage60" in groups:
        errs, s = _evaluate("outage60", seeds, a.jobs)
        summaries["outage60"] = s
        print("outage60: 60 s outage, reported sigma covers the error")
        # the mean NEES of the outage samples inside the chi-square(2) 95 % interval of a
        # mean of (independent outages x 2 dof): errors within an outage are correlated,
        # so the number of outages is the number of independent draws
        lo, hi = M.mean_chi2_interval(2, len(s["outages"]))
        c.add("outage60", "mean horizontal NEES during the outage (upper bound)", s["outage_nees_h"]["mean"],
              "<=", hi, "")
        c.add("outage60", "share of outage samples with NEES above chi2(2) 99.9 %",
              float(np.mean(np.concatenate([e.nees_h[_in_outage(e)] for e in errs]) > 13.8)), "<=", 0.05, "")
    if "outlier" in groups:
        print("outlier: a single 1 m GNSS outlier moves the control point by less than 1 cm")
        errs, _ = _evaluate("outlier", seeds, a.jobs)
        worst = 0.0
        for e_out in errs:
            # the same seed without the outlier: identical samples but that one fix
            e_ref = next(e for e in paper_errs if e.seed == e_out.seed)
            (t0, _), = e_out.events["outliers"]
            m = (e_out.t >= t0 - 1.0) & (e_out.t <= t0 + 10.0)
            d = np.hypot(e_out.est_north[m] - e_ref.est_north[m], e_out.est_east[m] - e_ref.est_east[m])
            worst = max(worst, float(np.nanmax(d)))
        summaries["outlier"] = {"max_control_point_displacement_m": worst}
        c.add("outlier", "largest control-point displacement by the outlier", worst * 100, "<", 1.0, "cm")
    if "float" in groups:
        errs, _ = _evaluate("float", seeds, a.jobs)
        print("float: 60 s RTK float spell (15 cm noise)")
        parts = []
        for e in errs:
            (t0, d), = e.events["float_spells"]
            parts.append(e.xte[(e.t >= t0) & (e.t < t0 + d) & e.valid])
        st = M.error_stats(np.concatenate(parts))
        summaries["float"] = {"xtrack_in_spell_m": st.to_dict()}
        c.add("float", "cross-track estimation error p95 during the float spell", st.p95 * 100, "<", 10.0, "cm")
    if "latency" in groups:
        _, s = _evaluate("latency", seeds, a.jobs)
        summaries["latency"] = s
        s0 = summaries["paper"]
        print("latency: 50 ms GNSS latency compensated, errors in headland turns")
        c.add("latency", "cross-track std in turns vs zero latency [cm]", s["xtrack_turns_m"]["std"] * 100,
              "<=", s0["xtrack_turns_m"]["std"] * 100, "cm")
        c.add("latency", "along-track std in turns vs zero latency [cm]", s["along_turns_m"]["std"] * 100,
              "<=", s0["along_turns_m"]["std"] * 100, "cm")
    print(f"\n{sum(r['ok'] for r in c.rows)}/{len(c.rows)} checks passed in {time.time() - t_start:.0f} s")
    if a.json:
        Path(a.json).write_text(json.dumps({"checks": c.rows, "summaries": summaries}, indent=2,
                                           default=lambda o: None))
    return 0 if c.all_ok else 1


def _in_outage(e):
    m = np.zeros(len(e.t), dtype=bool)
    for o in e.outages:
        m |= (e.t >= o.t_start) & (e.t < o.t_start + o.duration)
    return m


if __name__ == "__main__":
    sys.exit(main())
