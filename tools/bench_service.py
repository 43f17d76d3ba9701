"""The service's speed, two source trees side by side in one run (issue 11's figures).

    python tools/bench_service.py OLD_TREE NEW_TREE [--rounds 5] [--scenario short] [--rate 100]

Simulates the scenario once with OLD_TREE's simulator (`canav simulate
--candump`: the sensor frames as a candump -L log with its configuration),
then runs, alternating OLD, NEW, OLD, NEW, ... (both see the same machine
load), one process per tree and round that measures:

- navigator: CPU time per IMU sample of Navigator over the simulated samples,
  including its gnss()/speed() calls and settle() (as tools/bench_ab.py);
- replay: input frames per second of `canav replay` (canav.service.replay.replay:
  log reading, the daemon's Pipeline, candump writing), per CPU second and per
  wall second;
- daemon CPU: the CPU share of a core at the log's own rate (100 Hz IMU, 10 Hz
  GNSS), derived from the CPU time of the daemon's Pipeline in its split mode
  (process(msg, split=True), then finish(), as canav.service.daemon does) over the
  whole log, divided by the log's duration (no socket or asyncio cost: a lower
  bound of the daemon's own);
- latency: p99 and median of the wall time of Pipeline.process(msg, split=True)
  for the frames that complete an IMU epoch and carry a position frame out (the
  daemon sends those frames at the return, then calls finish()), measured in
  process around the pipeline's frame handler; also the p99 of that call's CPU
  time (thread time: on a shared machine the wall time includes the waits for
  a core).

Prints per figure the median over the rounds for each tree and NEW/OLD. The
replay outputs of both trees are compared byte for byte (sha256).
A benchmark, not a test: the figures depend on the machine and its load;
quote medians and ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

_SIM = r"""
import pickle, subprocess, sys
from canav.sim.scenario import scenario, simulate
name, seed, rate, pkl = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
run = simulate(scenario(name, seed=seed, imu_rate=rate))
pickle.dump((tuple(run.config.imu_lever), tuple(run.config.antenna_lever), list(run.samples)), open(pkl, "wb"))
"""

_RUN = r"""
import hashlib, json, math, pickle, sys, time
import numpy as np
pkl, log, yaml, out = sys.argv[1:5]
from canav.nav.config import NavConfig
from canav.nav.navigator import Navigator
from canav.service.config import load_config
from canav.service.pipeline import Pipeline
from canav.service.replay import read_log, replay
res = {}
# ---- navigator alone
li, la, samples = pickle.load(open(pkl, "rb"))
nav = Navigator(NavConfig.from_control_point_levers(li, la))
pt = time.process_time
n = 0
t0 = pt()
for s in samples:
    if nav.feed(s) is not None:
        n += 1
        if nav.unsettled:
            nav.settle()
res["nav_us"] = (pt() - t0) / n * 1e6
# ---- canav replay
cfg = load_config(yaml)
c0, w0 = pt(), time.perf_counter()
r = replay(log, cfg, out, show_progress=False)
c1, w1 = pt(), time.perf_counter()
res["replay_fps_cpu"] = r.frames_in / (c1 - c0)
res["replay_fps_wall"] = r.frames_in / (w1 - w0)
res["replay_sha"] = hashlib.sha256(open(out, "rb").read()).hexdigest()[:16]
# ---- the daemon's pipeline in split mode: CPU share and latency
frames = list(read_log(log)[0])
p = Pipeline(load_config(yaml))
lat, lat_cpu = [], []
perf, tt = time.perf_counter, time.thread_time
c0 = pt()
for m in frames:
    e0 = p.stats.imu_epochs
    a, ac = perf(), tt()
    o = p.process(m, split=True)
    b, bc = perf(), tt()
    if p.stats.imu_epochs != e0 and o:
        lat.append(b - a)
        lat_cpu.append(bc - ac)
    if p.unfinished:
        p.finish()
cpu = pt() - c0
span = frames[-1].timestamp - frames[0].timestamp
res["daemon_cpu_pct"] = 100.0 * cpu / span
def p99(v):
    v = sorted(v)
    return v[min(len(v) - 1, int(math.ceil(0.99 * len(v))) - 1)] * 1e3
res["p99_ms"] = p99(lat)
res["p99_cpu_ms"] = p99(lat_cpu)
res["p50_ms"] = sorted(lat)[len(lat) // 2] * 1e3
res["n_lat"] = len(lat)
res["n_imu"] = n
res["n_frames"] = len(frames)
res["span"] = span
print(json.dumps(res))
"""

_FIGURES = [("nav_us", "navigator, CPU us per IMU sample", "{:.1f}"),
            ("replay_fps_cpu", "canav replay, input frames per CPU second", "{:,.0f}"),
            ("replay_fps_wall", "canav replay, input frames per wall second", "{:,.0f}"),
            ("daemon_cpu_pct", "daemon CPU at the log's rate, % of a core", "{:.2f}"),
            ("p50_ms", "IMU frame in -> position frame out, median ms", "{:.3f}"),
            ("p99_ms", "IMU frame in -> position frame out, p99 ms", "{:.3f}"),
            ("p99_cpu_ms", "IMU frame in -> position frame out, p99 of its CPU time, ms", "{:.3f}")]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--scenario", default="short")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rate", type=float, default=100.0, help="IMU rate [Hz] (default 100)")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    trees = [str(Path(args.old).resolve()), str(Path(args.new).resolve())]
    for t in trees:
        if not (Path(t) / "canav").is_dir():
            print(f"bench_service: {t}: not a canav source tree", file=sys.stderr)
            return 2
    with tempfile.TemporaryDirectory() as tmp:
        pkl = os.path.join(tmp, "samples.pkl")
        log = os.path.join(tmp, "run.log")
        env = dict(os.environ, PYTHONPATH=trees[0])
        subprocess.run([sys.executable, "-c", _SIM, args.scenario, str(args.seed), str(args.rate), pkl],
                       check=True, env=env, cwd=tmp)
        subprocess.run([sys.executable, "-m", "canav.cli", "simulate", "--scenario", args.scenario, "--seed",
                        str(args.seed), "--imu-rate", str(args.rate), "--candump", log, "--no-progress"],
                       check=True, env=env, cwd=tmp, stdout=subprocess.DEVNULL)
        yaml = os.path.join(tmp, "run.yaml")
        res: dict[str, list[dict]] = {t: [] for t in trees}
        for r in range(args.rounds):
            for i, t in enumerate(trees):
                out = os.path.join(tmp, f"out{i}.log")
                if os.path.exists(out):
                    os.unlink(out)
                p = subprocess.run([sys.executable, "-c", _RUN, pkl, log, yaml, out], check=True,
                                   capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=t), cwd=tmp)
                res[t].append(json.loads(p.stdout.strip().splitlines()[-1]))
            print(f"round {r + 1}: " + "  ".join(
                f"{Path(t).name}: {res[t][-1]['nav_us']:.1f} us, {res[t][-1]['replay_fps_cpu']:,.0f} frames/s"
                for t in trees), flush=True)
    first = res[trees[0]][0]
    print(f"\n{args.scenario} seed {args.seed}, {args.rate:g} Hz IMU: {first['n_imu']} IMU samples, "
          f"{first['n_frames']} input frames over {first['span']:.1f} s; {first['n_lat']} latency samples; "
          f"{args.rounds} rounds alternating; medians (min..max)")
    w = max(len(t) for t in trees)
    for key, label, fmt in _FIGURES:
        print(f"{label}:")
        med = {}
        for t in trees:
            v = [x[key] for x in res[t]]
            med[t] = statistics.median(v)
            print(f"  {t:<{w}}  {fmt.format(med[t])}  ({fmt.format(min(v))}..{fmt.format(max(v))})")
        ratio = med[trees[1]] / med[trees[0]] if med[trees[0]] else float("nan")
        print(f"  NEW / OLD = {ratio:.3f}")
    shas = {t: {x["replay_sha"] for x in res[t]} for t in trees}
    same = shas[trees[0]] == shas[trees[1]] and len(shas[trees[0]]) == 1
    print(f"replay outputs: {'identical' if same else 'DIFFER'} ({', '.join(sorted(shas[trees[1]]))})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
