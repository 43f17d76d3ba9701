#!/usr/bin/env python3
"""The post-processing targets of issue 13 on the simulator (forward filter vs smoother).

    python tools/smoother_accuracy.py [--seeds 1-10] [--jobs 1] [--nav gnss_bias=true] [--white-rtk]

Two scenarios, the navigator at its defaults (canav.eval.evaluate.nav_config_for),
the forward pass and the Rauch-Tung-Striebel smoother of canav.post over it:

* "paper" (RTK, 10 Hz IMU, four passes): the cross-track estimation error of the
  control point, std (target <= 0.5 cm), beside the best any smoother could
  reach on the same world (canav.post.xte_bound, docs/derivations/smoother.md
  section 7) and, as a second figure, the error beyond the simulated GNSS's own
  Gauss-Markov lateral error; heading error std (<= 0.05 deg); the NEES of the
  smoothed horizontal position (2 dof) and heading (1 dof);
* "outage30" (a 30 s GNSS gap mid-pass, wheel speed): the largest horizontal
  error of the navigator position in the gap, forward and smoothed (target: the
  smoother's at least 3 times smaller), and the smoothed NEES in the gap.

Statistics are canav.eval's: while GNSS is available after convergence,
pooled over seeds. NEES verdict: the errors are correlated over tens of seconds
(the simulator's RTK error has a 30 s correlation time), so the NEES is taken at
checkpoints 30 s apart (in the gap: its middle and its end) and their mean is
tested against the chi-square interval of a mean of that many independent
values (95 %, two-sided).

`--nav KEY=VALUE` sets a NavConfig field (e.g. gnss_bias=true: the filter's
time-correlated RTK error state); `--white-rtk` removes the simulator's
correlated RTK error (what the smoother does when the GNSS noise is white, as
the default filter assumes).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from canav.eval import metrics as M  # noqa: E402
from canav.eval.evaluate import compare, nav_config_for, parse_seeds, track_from_solutions  # noqa: E402
from canav.eval.realworld import gnss_own_error  # noqa: E402
from canav.post.smoothing import navigate_and_smooth  # noqa: E402
from canav.post.xte_bound import bound_for  # noqa: E402
from canav.sim.scenario import scenario, simulate  # noqa: E402

DEG = 180.0 / math.pi
CHECK_EVERY = 30.0


def _value(text: str):
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(text)
    except ValueError:
        try:
            return float(text)
        except ValueError:
            return text


def _one(args):
    name, seed, nav_over, white = args
    cfg = scenario(name, seed=seed)
    if white:
        cfg = cfg.replace(gnss=dataclasses.replace(cfg.gnss, correlated_std=0.0))
    run = simulate(cfg)
    ncfg = nav_config_for(run, **nav_over)
    t0 = time.perf_counter()
    sols, st, _ = navigate_and_smooth(run.samples, ncfg)
    wall = time.perf_counter() - t0
    out = {"seed": seed, "wall": wall, "steps": st.n_steps, "unlinked": st.n_unlinked}
    if name == "paper":
        # the ideal smoother on this world's true error model (canav.post.xte_bound)
        sig, n, _ = bound_for(run)
        out["bound"] = (sig * sig * n, n)
    for lab, ss in (("fwd", sols), ("smooth", st.solutions)):
        tr = track_from_solutions(run, ss, ncfg)
        e = compare(run, tr)
        m = e.gnss_mask
        # heading NEES from the reported heading sigma
        ys = tr.euler_std[:, 2]
        nees_y = np.where(np.isfinite(e.heading) & (ys > 0), (e.heading / np.where(ys > 0, ys, 1.0)) ** 2, np.nan)
        # checkpoints CHECK_EVERY apart inside the mask
        cps, t_next = [], -math.inf
        for i in np.nonzero(m)[0]:
            if e.t[i] >= t_next:
                cps.append(i)
                t_next = e.t[i] + CHECK_EVERY
        lateral_gm, _ = gnss_own_error(run, e.t)
        r = {"xte": e.xte[m].tolist(), "heading": e.heading[m].tolist(),
             "xte_beyond": (e.xte - lateral_gm)[m].tolist(),
             "nees_h_cp": e.nees_h[cps].tolist(), "nees_y_cp": nees_y[cps].tolist(),
             "nees_h_all": float(np.nanmean(e.nees_h[m])) if m.any() else math.nan,
             "gap_max": [o.max_during for o in e.outages], "gap_nees_cp": []}
        for (t0g, d) in run.outages:
            for tc in (t0g + 0.5 * d, t0g + d - 0.2):
                i = int(np.searchsorted(e.t, tc))
                if i < len(e.t):
                    r["gap_nees_cp"].append(float(e.nees_h[i]))
        out[lab] = r
    return out


def _verdict(values, dof):
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, (math.nan, math.nan), v.size, "n/a"
    lo, hi = M.mean_chi2_interval(dof, int(v.size))
    m = float(np.mean(v))
    return m, (lo, hi), int(v.size), ("consistent" if lo <= m <= hi else ("optimistic" if m > hi else "pessimistic"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="1-10")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--nav", action="append", default=[], metavar="KEY=VALUE", help="NavConfig override")
    ap.add_argument("--white-rtk", action="store_true", help="simulate RTK without its correlated error")
    ap.add_argument("--scenarios", default="paper,outage30")
    ap.add_argument("--json", help="write the figures to this file")
    a = ap.parse_args(argv)
    seeds = parse_seeds(a.seeds)
    nav_over = {}
    for kv in a.nav:
        k, _, v = kv.partition("=")
        nav_over[k] = _value(v)
    names = a.scenarios.split(",")
    tasks = [(n, s, nav_over, a.white_rtk) for n in names for s in seeds]
    t0 = time.perf_counter()
    if a.jobs > 1:
        from multiprocessing import Pool
        with Pool(a.jobs) as pool:
            res = pool.map(_one, tasks)
    else:
        res = [_one(t) for t in tasks]
    by = {n: [r for (nn, _, _, _), r in zip(tasks, res) if nn == n] for n in names}
    lines = [f"smoother accuracy: seeds {a.seeds}, navigator defaults"
             + (f" + {nav_over}" if nav_over else "") + (", RTK without correlated error" if a.white_rtk else "")]
    checks = []
    figs = {}

    def check(label, value, op, target, unit=""):
        if op == "in":
            ok = target[0] <= value <= target[1]
        else:
            ok = value <= target if op == "<=" else value >= target
        checks.append(ok)
        tgt = f"[{target[0]:.2f}, {target[1]:.2f}]" if op == "in" else f"{op} {target:g}"
        lines.append(f"  {label:62s} {value:10.4f} {unit:4s} {tgt:16s} {'PASS' if ok else 'FAIL'}")
        figs[label] = value

    if "paper" in by:
        rs = by["paper"]
        lines.append(f"paper (RTK), {len(rs)} seeds, {sum(len(r['fwd']['xte']) for r in rs)} solutions each pass:")
        for lab in ("fwd", "smooth"):
            x = np.concatenate([r[lab]["xte"] for r in rs])
            y = np.concatenate([r[lab]["heading"] for r in rs])
            xs, ys = M.error_stats(x), M.error_stats(y).scaled(DEG)
            name = "forward filter" if lab == "fwd" else "smoother"
            lines.append(f"  {name:9s} cross-track std {100 * xs.std:.3f} cm (p95 {100 * xs.p95:.2f} cm), "
                         f"heading std {ys.std:.4f} deg, mean NEES_h (all samples) "
                         f"{np.nanmean([r[lab]['nees_h_all'] for r in rs]):.2f}")
            figs[f"{lab}_xte_std_cm"] = 100 * xs.std
            xb = M.error_stats(np.concatenate([r[lab]["xte_beyond"] for r in rs]))
            lines.append(f"  {'':9s} (second figure, not the target: cross-track beyond the simulated GNSS's own "
                         f"Gauss-Markov lateral error, std {100 * xb.std:.3f} cm, p95 {100 * xb.p95:.2f} cm)")
            figs[f"{lab}_xte_beyond_gm_std_cm"] = 100 * xb.std
            figs[f"{lab}_heading_std_deg"] = ys.std
        x = np.concatenate([r["smooth"]["xte"] for r in rs])
        y = np.concatenate([r["smooth"]["heading"] for r in rs])
        xs_std = 100 * M.error_stats(x).std
        check("smoothed cross-track estimation error std", xs_std, "<=", 0.5, "cm")
        bound = 100 * math.sqrt(sum(r["bound"][0] for r in rs) / sum(r["bound"][1] for r in rs))
        figs["xte_bound_cm"] = bound
        xs_rms = 100 * M.error_stats(x).rms
        figs["smooth_xte_rms_cm"] = xs_rms
        lines.append(f"  best achievable smoothed cross-track RMS on this world (ideal smoother, "
                     f"canav.post.xte_bound): {bound:.3f} cm; target (std) <= 0.5 cm; measured std {xs_std:.3f} cm, "
                     f"RMS {xs_rms:.3f} cm"
                     + (": the target is below the bound" if bound > 0.5 else ""))
        check("smoothed heading error std", M.error_stats(y).scaled(DEG).std, "<=", 0.05, "deg")
        for key, dof, what in (("nees_h_cp", 2, "horizontal position"), ("nees_y_cp", 1, "heading")):
            for lab in ("fwd", "smooth"):
                m, (lo, hi), n, v = _verdict(np.concatenate([r[lab][key] for r in rs]), dof)
                name = "forward" if lab == "fwd" else "smoothed"
                lines.append(f"  {name} NEES({dof}) {what}: mean {m:.2f} of {n} checkpoints "
                             f"{CHECK_EVERY:.0f} s apart, 95 % interval [{lo:.2f}, {hi:.2f}]: {v}")
                if lab == "smooth":
                    check(f"smoothed NEES({dof}) {what}, checkpoint mean", m, "in", (lo, hi))
    if "outage30" in by:
        rs = by["outage30"]
        f = np.array([max(r["fwd"]["gap_max"]) for r in rs])
        s = np.array([max(r["smooth"]["gap_max"]) for r in rs])
        lines.append(f"outage30 (30 s GNSS gap), {len(rs)} seeds: largest horizontal error in the gap")
        lines.append("  per seed, forward / smoothed [m]: "
                     + ", ".join(f"{r['seed']}: {a_:.3f}/{b_:.3f}" for r, a_, b_ in zip(rs, f, s)))
        check("forward largest error / smoothed largest error (over seeds)", float(f.max() / s.max()), ">=", 3.0)
        check("smallest per-seed ratio forward / smoothed", float(np.min(f / s)), ">=", 3.0)
        m, (lo, hi), n, v = _verdict(np.concatenate([r["smooth"]["gap_nees_cp"] for r in rs]), 2)
        lines.append(f"  smoothed NEES(2) in the gap (middle and end of each gap): mean {m:.2f} of {n}, "
                     f"[{lo:.2f}, {hi:.2f}]: {v}")
        figs["gap_fwd_max_m"], figs["gap_smooth_max_m"] = float(f.max()), float(s.max())
    lines.append(f"{sum(checks)} of {len(checks)} checks pass; {time.perf_counter() - t0:.0f} s "
                 f"(forward + smoother {sum(r['wall'] for r in res):.0f} s); "
                 f"steps unlinked: {sum(r['unlinked'] for r in res)}")
    print("\n".join(lines))
    if a.json:
        Path(a.json).write_text(json.dumps(figs, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
